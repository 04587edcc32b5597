"""The configuration of a run: what the user sets, resolved against the environment.

``RunConfig`` is what ``python -m jaxirl.train`` parses into and what a run directory's
``config.json`` holds; ``None`` fields take the environment spec's defaults
(``envs.IRLDefaults``) in ``resolved()``, which returns a copy (the caller's config is
never written to). ``run_keys`` and ``eval_seed`` are the one place where a seed becomes
the keys and gymnasium seeds of a run's parts, so a sweep's configuration and a single
run with the same seed give the same numbers.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any, NamedTuple

import jax
import numpy as np

import envs
from jaxirl import checks, widths
from jaxirl.errors import UserError
from jaxirl.types import PRNGKey

DEFAULT_ENV = "CartPole-v1"
# Default epochs of a method as a multiple of the environment's: the adversarial
# methods' discriminator needs the policy to keep training (see jaxirl.methods).
METHOD_EPOCH_SCALE = {"gail": 2, "airl": 2}


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """Everything a run needs; None fields take the environment's defaults.

    ``env`` is a registered name, or (from Python) an ``envs.EnvSpec`` or a
    ``brax.envs.Env`` object; ``config.json`` records its name.
    """

    env: Any = DEFAULT_ENV
    demos: str | None = None
    demonstrator: str = "ppo"
    expert_episodes: int | None = None
    expert_steps: int | None = None
    k: int | None = None
    k_candidates: tuple[int, ...] | None = None
    bandit_trials: int | None = None
    width_method: str = "learned"
    coverage: float = 0.5
    scale_floor: float | None = None  # default: the environment's (IRLDefaults)
    epochs: int | None = None
    ppo_updates: int | None = None
    rollout_envs: int = 32
    lr: float = 1.0
    lr_decay: float = 1.0
    l2: float = 0.0
    width_lr: float = 0.05
    width_reg: float = 0.1
    learn_centres: bool = False
    absorbing: bool | None = None  # default: whether the environment's episodes terminate
    seed: int = 0
    eval_episodes: int = 100
    controls: bool = True
    baseline: bool = True
    out: str | None = None
    cache_dir: str | None = None
    method: str = "rbf"  # rbf | poly | gail | airl | bc (jaxirl.methods)

    @property
    def spec(self) -> envs.EnvSpec:
        return envs.get_spec(self.env)

    def resolved(self) -> RunConfig:
        """A copy with every default filled in (from the environment's spec)."""
        d = self.spec.irl
        fill = {
            "expert_episodes": d.demo_episodes,
            "expert_steps": min(d.demo_steps, self.spec.time_limit),
            "k_candidates": d.k_candidates,
            "bandit_trials": d.bandit_trials,
            "epochs": d.epochs * METHOD_EPOCH_SCALE.get(self.method, 1),
            "ppo_updates": d.ppo_updates,
            "scale_floor": d.scale_floor,
            "absorbing": self.spec.terminates,
        }
        cfg = dataclasses.replace(
            self, **{k: v for k, v in fill.items() if getattr(self, k) is None}
        )
        if cfg.out is None:
            tag = cfg.width_method if cfg.method == "rbf" else cfg.method
            name = f"{cfg.spec.slug}-{tag}-s{cfg.seed}"
            cfg = dataclasses.replace(cfg, out=os.path.join("runs", name))
        if cfg.cache_dir is None:
            cfg = dataclasses.replace(cfg, cache_dir=envs.cache_root())
        return cfg

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(dataclasses.replace(self, env=self.spec.name))
        if d["k_candidates"] is not None:
            d["k_candidates"] = list(d["k_candidates"])
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunConfig:
        d = dict(d)
        if d.get("k_candidates") is not None:
            d["k_candidates"] = tuple(d["k_candidates"])
        return cls(**d)


def validate(cfg: RunConfig, expert_obs: np.ndarray, ks=None, methods=None) -> None:
    """Checks a resolved config against the demonstrations; raises ``UserError``.

    Args:
      cfg: the resolved config.
      expert_obs: ``[N, d]`` expert states.
      ks: the K values to run (default: ``cfg.k``, else the bandit's candidates).
      methods: the width methods to run (default: ``cfg.width_method``).
    """
    for m in methods or (cfg.width_method,):
        if m not in widths.WIDTH_METHODS:
            raise UserError(
                f"unknown width method {m!r}; valid methods: "
                f"{', '.join(widths.WIDTH_METHODS)}"
            )
    n = checks.n_distinct_rows(expert_obs)
    if ks is None and cfg.k is not None:
        checks.check_k(cfg.k, n)
    else:
        for k in checks.check_candidates(cfg.k_candidates if ks is None else ks):
            checks.check_k(k, n)
    if not 0.0 <= cfg.coverage < float("inf"):
        raise UserError(f"--coverage must be a finite number >= 0, got {cfg.coverage}")
    if not 0.0 <= cfg.scale_floor < float("inf"):
        raise UserError(
            f"--scale-floor must be a finite number >= 0, got {cfg.scale_floor}"
        )
    for name in ("epochs", "ppo_updates", "eval_episodes", "bandit_trials",
                 "rollout_envs"):
        if int(getattr(cfg, name)) < 1:
            raise UserError(f"--{name.replace('_', '-')} must be >= 1")


class RunKeys(NamedTuple):
    """The keys of a run's parts, all from its seed."""

    irl: PRNGKey  # the IRL state (policy initialisation, rollouts)
    fresh: PRNGKey  # fresh policies on a final reward (and the baseline's)
    random_weights: PRNGKey  # the random-reward control's weights
    control: PRNGKey  # the controls' fresh policies


def run_keys(seed: int) -> RunKeys:
    """``RunKeys`` of ``seed``."""
    fresh, random_weights, control, _ = jax.random.split(jax.random.key(seed + 1), 4)
    return RunKeys(jax.random.key(seed), fresh, random_weights, control)


_EVAL_SEEDS = {
    "irl_policy": 10_001, "fresh": 10_002, "control": 10_003, "random": 10_004,
}


def eval_seed(role: str) -> int:
    """Base seed of the evaluation episodes of a policy in ``role`` (``irl_policy``,
    ``fresh``, ``control``, ``random``): the same episodes for a run and a sweep."""
    return _EVAL_SEEDS[role]
