"""IRL run configuration: static settings (shapes, loop lengths) and traced hparams.

``StaticConfig`` is frozen and hashable: whatever fixes shapes or loop lengths, closed
over by ``make_irl`` (beside the reward family, chosen there). ``Hparams`` is a pytree of scalars, carried in the IRL state, so a
sweep can vmap over it. Both round-trip through plain dicts for the run directory.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np

from jaxirl import ppo


@dataclasses.dataclass(frozen=True)
class StaticConfig:
    """What fixes shapes and loop lengths of one compiled ``irl_step``.

    Attributes:
      env_name: a registered environment name (``envs.env_names()``).
      ppo: PPO settings of one IRL epoch (warm-started each epoch).
      rollout_envs: environments ``B`` of each epoch's evaluation rollout.
      rollout_steps: steps ``T`` of that rollout, from fresh resets; only each env's
        first episode counts (matching demonstrations, which start at reset).
      hold_ends: an episode that terminates holds its last state for the rest of
        the horizon, as seals' ``AbsorbAfterDoneWrapper`` does: both sides' feature
        means count that state once a step left of the rollout's ``T``, and PPO's
        terminal value is the reward there, paid every step after
        (``jaxirl.losses``). False: an episode's end is its last state.
    """

    env_name: str
    ppo: ppo.PPOConfig
    rollout_envs: int = 32
    rollout_steps: int = 200
    hold_ends: bool = False

    def __post_init__(self):
        if self.rollout_envs < 1 or self.rollout_steps < 1:
            raise ValueError("rollout_envs and rollout_steps must be >= 1")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> StaticConfig:
        d = dict(d)
        d["ppo"] = ppo.PPOConfig(**d["ppo"])
        return cls(**d)


class Hparams(NamedTuple):
    """Traced hyperparameters of the reward update (scalars; stack them to sweep).

    Attributes:
      lr: step size of the weights, ``w <- w + lr * decay^t * (mu_E - mu_R)``.
      lr_decay: per-epoch decay of ``lr`` (feature4irl uses 0.97).
      l2: ``lambda`` of the ``lambda ||w||^2`` term.
      width_lr: Adam step size of the log widths (and centres) when they learn.
      width_reg: pull of the log widths toward their initial values,
        ``width_reg * ||log sigma - log sigma_0||^2``.
      log_width_range: log widths stay within ``log sigma_0 +- log_width_range``.
      width_mask: 1 lets the widths learn (the ``learned`` method), 0 freezes them.
      centre_mask: 1 lets the centres learn too.
      absorbing: 1 treats episode ends by termination as entering an absorbing state
        of reward 0 for the rest of the horizon (DAC, Kostrikov et al. 2019): the
        state weights still match means over each side's live states, and the
        reward's constant ``bias`` learns from the difference of the live fractions
        (``jaxirl.losses``). 0: plain means over the states, the bias fixed.
      outside: 1 lets an RBF reward's weight on being outside every kernel learn
        (``jaxirl.families.rbf``), 0 holds it at 0. With absorbing states the
        learned constant prices leaving the expert's states (by ending the episode),
        and a weight on being outside too paid the policy to end its episodes or
        never explore: off there by default.
    """

    lr: Any
    lr_decay: Any
    l2: Any
    width_lr: Any
    width_reg: Any
    log_width_range: Any
    width_mask: Any
    centre_mask: Any
    absorbing: Any
    outside: Any


def make_hparams(
    *,
    lr: float = 0.01,
    lr_decay: float = 1.0,
    l2: float = 0.0,
    width_lr: float = 0.05,
    width_reg: float = 0.1,
    log_width_range: float = float(np.log(4.0)),
    learn_widths: bool = False,
    learn_centres: bool = False,
    absorbing: bool = False,
    outside: bool | None = None,
) -> Hparams:
    """``Hparams`` as float32 scalars (the defaults are the report's settings;
    ``outside`` None: where there are no absorbing states)."""
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return Hparams(
        lr=f(lr),
        lr_decay=f(lr_decay),
        l2=f(l2),
        width_lr=f(width_lr),
        width_reg=f(width_reg),
        log_width_range=f(log_width_range),
        width_mask=f(float(learn_widths)),
        centre_mask=f(float(learn_centres)),
        absorbing=f(float(absorbing)),
        outside=f(float(not absorbing if outside is None else outside)),
    )


def hparams_to_dict(hp: Hparams) -> dict[str, float]:
    """``hp``'s fields as plain floats (for JSON)."""
    return {k: float(v) for k, v in hp._asdict().items()}
