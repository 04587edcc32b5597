"""EPIC: the Equivalent-Policy Invariant Comparison pseudometric between rewards.

Gleave et al. 2020, "Quantifying differences in reward functions". A reward
``R(s, a, s')`` is first canonicalised, which removes potential shaping,

    C(R)(s, a, s') = R(s, a, s') + E[gamma R(s', A, S') - R(s, A, S') - gamma R(S, A, S')]

with ``S, S' ~ D_S`` and ``A ~ D_A`` independent coverage distributions; then
``D_EPIC(R_A, R_B) = sqrt((1 - rho) / 2)``, rho the Pearson correlation of the
canonicalised rewards over transitions ``(s, a, s') ~ D``. It is 0 for rewards that
differ only by potential shaping and positive scale, and at most 1.

Pure JAX: the expectations are sample means over ``coverage_states`` and
``coverage_actions``. With the same sample serving as both ``S`` and ``S'`` (as here) a
potential's expectations cancel exactly, so shaping drops out to float precision.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp

RewardFn = Callable[[jax.Array, jax.Array, jax.Array], jax.Array]


def canonicalise(
    reward_fn: RewardFn,
    obs: jax.Array,
    actions: jax.Array,
    next_obs: jax.Array,
    coverage_states: jax.Array,
    coverage_actions: jax.Array,
    gamma: float,
) -> jax.Array:
    """Canonically shaped rewards ``C(R)`` of transitions.

    Args:
      reward_fn: batched ``R(obs [..., d], actions [..., ...], next_obs [..., d]) ->
        [...]``.
      obs, actions, next_obs: ``[N, d]``, ``[N, ...]``, ``[N, d]`` transitions from D.
      coverage_states: ``[M, d]`` samples of D_S (serving as both S and S').
      coverage_actions: ``[M, ...]`` samples of D_A.
      gamma: discount factor.

    Returns:
      ``[N]`` canonicalised rewards.
    """
    m = coverage_states.shape[0]

    def mean_from(s):  # E_{A, S'}[R(s, A, S')] for one state s
        s_rep = jnp.broadcast_to(s, coverage_states.shape)
        return reward_fn(s_rep, coverage_actions, coverage_states).mean()

    # E[R(S, A, S')]: S paired with a shifted copy of the sample, so S and S' are
    # independent draws of D_S.
    shifted = jnp.roll(coverage_states, m // 2, axis=0)
    mean_all = reward_fn(coverage_states, coverage_actions, shifted).mean()
    r = reward_fn(obs, actions, next_obs)
    from_next = jax.vmap(mean_from)(next_obs)
    from_cur = jax.vmap(mean_from)(obs)
    return r + gamma * from_next - from_cur - gamma * mean_all


def pearson(x: jax.Array, y: jax.Array) -> jax.Array:
    """Pearson correlation of two ``[N]`` arrays.

    NaN when either is constant (up to float rounding: a spread below ``1e-6`` of its
    magnitude), where the correlation is undefined.
    """
    xc, yc = x - x.mean(), y - y.mean()
    sx, sy = jnp.sqrt((xc**2).mean()), jnp.sqrt((yc**2).mean())

    def varies(s, v):
        return s > 1e-6 * jnp.maximum(jnp.abs(v).max(), 1e-30)

    ok = varies(sx, x) & varies(sy, y)
    rho = (xc * yc).mean() / jnp.where(ok, sx * sy, 1.0)
    return jnp.where(ok, jnp.clip(rho, -1.0, 1.0), jnp.nan)


def pearson_distance(x: jax.Array, y: jax.Array) -> jax.Array:
    """``sqrt((1 - rho) / 2)``; NaN when either input is constant (rho undefined)."""
    return jnp.sqrt(jnp.clip((1 - pearson(x, y)) / 2, 0.0, 1.0))


def epic_distance(
    reward_a: RewardFn,
    reward_b: RewardFn,
    obs: jax.Array,
    actions: jax.Array,
    next_obs: jax.Array,
    coverage_states: jax.Array,
    coverage_actions: jax.Array,
    gamma: float = 0.99,
) -> jax.Array:
    """EPIC distance in [0, 1] between two rewards (NaN if one is constant on D).

    Args:
      reward_a, reward_b: batched ``R(obs, actions, next_obs) -> [N]``.
      obs, actions, next_obs: ``[N, ...]`` transitions from the evaluation distribution.
      coverage_states, coverage_actions: ``[M, ...]`` coverage samples.
      gamma: discount factor of the shaping the metric is invariant to.

    Returns:
      Scalar EPIC distance.
    """
    args = (obs, actions, next_obs, coverage_states, coverage_actions, gamma)
    return pearson_distance(
        canonicalise(reward_a, *args), canonicalise(reward_b, *args)
    )
