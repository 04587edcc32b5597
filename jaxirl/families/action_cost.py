"""A state reward plus a learned quadratic cost of the action: ``R(s, a)``.

``R(s, a) = R_base(s) + v * mean_j (clip(a_j) / bound_j)^2``, with ``R_base`` any family
of states (RBF, polynomial features) and ``v`` one weight, trained with the base's
weights by the same feature matching: the features are the base's followed by the
action's mean square ``e(a)``, so ``v`` moves by ``lr (E_E[e] - E_pi[e])`` and a policy
that acts harder than the expert is charged for it. A state reward cannot express a
task's control cost (brax's reacher pays ``-|a|^2`` every step, as MuJoCo's tasks charge
``c |a|^2``); this is the smallest family that can, and ``v`` is 0 (the base reward)
where the expert and the policy act alike. One weight for all coordinates, as those
tasks charge them, keeps the cost one feature among the base's whatever the action's
dimension (one weight a coordinate made the cost dominate a 32-D action's reward:
``CHANGELOG.md``).

The reward's input is one array, the raw state followed by the action as the policy
emits it (``inputs(obs, action) = [s, a]``, ``[..., d + m]``); actions are clipped to
the environment's bounds (held in the parameters) before they are squared, as the
environment clips them. ``jaxirl.reward.reward(params, inputs)`` is the reward of such
rows, ``on_states(params)`` its state part.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from jaxirl.families.base import RewardFamily
from jaxirl.families.registry import family_of, get_family


class ActionCostParams(NamedTuple):
    """A base state reward and its action cost (a pytree).

    Attributes:
        base: the state reward's parameters (``RBFParams``, ``PolyParams``, ...).
        weights: ``[1]`` the action cost's weight (negative: a cost).
        low, high: ``[m]`` the action's bounds (fixed).
    """

    base: Any
    weights: jax.Array
    low: jax.Array
    high: jax.Array


def with_action_cost(base: Any, low, high) -> ActionCostParams:
    """``base`` with an action cost of weight 0 (the same reward) for actions of
    ``m`` coordinates bounded by ``low`` and ``high`` (scalars or ``[m]``; ``m`` from
    whichever is an array, else 1)."""
    low, high = jnp.broadcast_arrays(jnp.asarray(low, jnp.float32),
                                     jnp.asarray(high, jnp.float32))
    low, high = jnp.atleast_1d(low), jnp.atleast_1d(high)
    return ActionCostParams(base, jnp.zeros((1,), jnp.float32), low, high)


def _state_dim(params: ActionCostParams) -> int:
    return int(jnp.shape(params.base.standardiser.mean)[-1])


def inputs(obs: jax.Array, action: jax.Array) -> jax.Array:
    """``[..., d + m]``: raw states and continuous actions, side by side.

    Raises:
      ValueError: without actions (a reward of states and actions needs them).
    """
    if action is None:
        raise ValueError("a reward of states and actions needs the actions: call it "
                         "on inputs(obs, actions) (jaxirl.load_reward: "
                         "reward_fn(obs, actions))")
    action = jnp.asarray(action, jnp.float32)
    return jnp.concatenate([obs, action.reshape(obs.shape[:-1] + (-1,))], -1)


def _split(params: ActionCostParams, x: jax.Array) -> tuple[jax.Array, jax.Array]:
    d, m = _state_dim(params), int(jnp.shape(params.low)[-1])
    if jnp.ndim(x) == 0 or jnp.shape(x)[-1] != d + m:
        raise ValueError(
            f"an action-cost reward takes [..., d + m] = [..., {d + m}] inputs (the "
            f"state, then the action: jaxirl.families.action_cost.inputs); got shape "
            f"{jnp.shape(x)}"
        )
    return x[..., :d], x[..., d:]


def action_features(params: ActionCostParams, actions: jax.Array) -> jax.Array:
    """``[..., 1]`` the action's mean square ``mean_j (clip(a_j) / bound_j)^2``, with
    ``bound_j`` the larger of ``|low_j|``, ``|high_j|`` (in ``[0, 1]``)."""
    bound = jnp.maximum(jnp.maximum(jnp.abs(params.low), jnp.abs(params.high)), 1e-8)
    e = (jnp.clip(actions, params.low, params.high) / bound) ** 2
    return e.mean(-1, keepdims=True)


def features(params: ActionCostParams, x: jax.Array) -> jax.Array:
    """``[..., F + 1]``: the base's features of the state, then the action's."""
    s, a = _split(params, x)
    phi = family_of(params.base).features(params.base, s)
    return jnp.concatenate([phi, action_features(params, a)], -1)


def reward(params: ActionCostParams, x: jax.Array) -> jax.Array:
    """``[...]`` ``R_base(s) + v e(a)`` of ``[..., d + m]`` inputs."""
    s, a = _split(params, x)
    return (family_of(params.base).reward(params.base, s)
            + action_features(params, a) @ params.weights)


def on_states(params: Any) -> Any:
    """The state part of a reward: ``params.base`` of an action-cost reward, else
    ``params`` itself (a reward of states already)."""
    return params.base if isinstance(params, ActionCostParams) else params


def _labels(params: ActionCostParams) -> ActionCostParams:
    return ActionCostParams(family_of(params.base).labels(params.base), "weights",
                            "frozen", "frozen")


def _mask_grads(grads: ActionCostParams, hp) -> ActionCostParams:
    return grads._replace(base=family_of(grads.base).mask_grads(grads.base, hp))


def _penalties(params: ActionCostParams, init: ActionCostParams, hp):
    """The base's penalties and ``l2 v^2``."""
    base = family_of(params.base).penalties(params.base, init.base, hp)
    return (*base, hp.l2 * jnp.sum(params.weights**2))


def _project(params: ActionCostParams, init: ActionCostParams, hp) -> ActionCostParams:
    return params._replace(base=family_of(params.base).project(params.base, init.base, hp))


def _report(params: ActionCostParams) -> dict:
    return {**family_of(params.base).report(params.base), "action_weight": params.weights[0]}


def _meta(params: ActionCostParams) -> dict:
    base = family_of(params.base)
    return {**base.meta(params.base), "base": base.name,
            "action_dim": int(jnp.shape(params.low)[-1])}


def _template(meta: dict) -> ActionCostParams:
    zeros = jnp.zeros((int(meta["action_dim"]),), jnp.float32)
    return ActionCostParams(get_family(meta["base"]).template(meta),
                            jnp.zeros((1,), jnp.float32), zeros, zeros)


ACTION_COST = RewardFamily(
    name="action_cost",
    params_type=ActionCostParams,
    reward=reward,
    features=features,
    labels=_labels,
    mask_grads=_mask_grads,
    penalties=_penalties,
    project=_project,
    report=_report,
    meta=_meta,
    template=_template,
    inputs=inputs,
    offset=lambda p: family_of(p.base).offset(p.base),
)
