"""``RewardFamily``: a reward model as one small value of pure functions.

A family is chosen once, when the IRL step is built (``jaxirl.irl.make_irl(cfg,
family)``); ``irl.py`` and ``losses.py`` call only these functions and never name a
family. The idea is optax's ``GradientTransformation(init, update)``: behaviour is data.
RBF (``families/rbf.py``) and polynomial features (``families/poly.py``) are the two
built in; another (a small MLP, say) is another value of this type and needs no change
to the IRL step (``tests/test_irl.py`` defines a toy one).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from jaxirl.features import standardise

Params = Any  # the family's parameter pytree
Hparams = Any  # jaxirl.config.Hparams


def states_only(obs: jax.Array, action: Any = None) -> jax.Array:
    """A reward of states reads a transition's pre-step state alone."""
    return obs


class RewardFamily(NamedTuple):
    """The pure functions that define a reward family.

    Attributes:
      name: short name, stored with a saved reward (``"rbf"``, ``"poly"``).
      params_type: the type of the family's parameter pytree (for ``family_of``).
      reward: ``(params, states [..., d]) -> [...]`` reward of raw states.
      features: ``(params, states [..., d]) -> [..., F]`` the features whose
        expectations the IRL loop matches (``gap = ||mu_E - mu_R||``).
      labels: ``params -> pytree of str`` shaped like ``params``: which optimiser moves
        each leaf: ``"weights"`` (Algorithm 1's SGD), ``"shape"`` (Adam, e.g. widths),
        ``"frozen"``.
      mask_grads: ``(grads, hparams) -> grads``: gate gradients (e.g. widths move only
        for the ``learned`` width method).
      penalties: ``(params, init_params, hparams) -> sequence of scalars``, added to the
        feature-matching loss one after another (L2 on weights, width regulariser).
      project: ``(params, init_params, hparams) -> params``: constraints applied after
        each update (e.g. log widths bounded around their initial values).
      report: ``params -> dict of arrays`` for the per-epoch metrics (derived values
        for people, e.g. effective widths; the parameters themselves are always in the
        metrics as ``reward_params``).
      meta: ``params -> dict`` of plain numbers that ``template`` needs (saved beside a
        reward).
      template: ``meta -> params`` of zeros with the saved shapes (to restore into).
      inputs: ``(obs [..., d], action [..., ...]) -> [..., D]``, what ``reward`` and
        ``features`` read of a transition: the state (the default) or, for a reward of
        states and actions, both (``families.action_cost``). The IRL step and PPO's
        reward call it on the expert's and the policy's transitions.
      offset: ``params -> []`` the reward's constant, what living is worth against an
        absorbing state (``jaxirl.losses``; RBF and polynomial: ``bias``; default 0).
    """

    name: str
    params_type: type
    reward: Callable[[Params, jax.Array], jax.Array]
    features: Callable[[Params, jax.Array], jax.Array]
    labels: Callable[[Params], Params]
    mask_grads: Callable[[Params, Hparams], Params]
    penalties: Callable[[Params, Params, Hparams], Sequence[jax.Array]]
    project: Callable[[Params, Params, Hparams], Params]
    report: Callable[[Params], dict]
    meta: Callable[[Params], dict]
    template: Callable[[dict], Params]
    inputs: Callable[[jax.Array, Any], jax.Array] = states_only
    offset: Callable[[Params], jax.Array] = lambda params: 0.0


def standardised_rows(standardiser, states: jax.Array) -> tuple[jax.Array, tuple]:
    """``(z [M, d], lead shape)``: raw states ``[d]`` or ``[..., d]`` standardised, rows
    flattened; a helper for families that standardise with the expert statistics.

    Raises:
      ValueError: if ``states`` is a scalar or its last dimension is not ``d``.
    """
    d = int(jnp.shape(standardiser.mean)[-1])
    if jnp.ndim(states) == 0:
        raise ValueError(f"states must have shape [d] or [..., d] with d={d}; got []")
    if jnp.shape(states)[-1] != d:
        raise ValueError(
            f"state dimension mismatch: params expect d={d} but states have shape "
            f"{jnp.shape(states)} (last dim {jnp.shape(states)[-1]})"
        )
    states = jnp.asarray(states)
    z = standardise(standardiser, states.reshape((-1, states.shape[-1])))
    return z, states.shape[:-1]
