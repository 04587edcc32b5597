"""How good a learned reward is: agreement with the true reward, and policies' returns.

Host-side glue around pure functions: Pearson correlation of the learned and the true
state reward on expert states and on a uniform grid, and the EPIC distance
(``jaxirl.epic``) on the demonstrations' transitions together with a random policy's
(``envs.reference.random_transitions``: the expert alone never visits the states where
seals/CartPole-v0's true reward differs); returns of JAX policies in the
gymnasium originals come from ``envs.gymnasium_adapter``.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

import envs.reference as ref
from jaxirl.epic import epic_distance, pearson
from jaxirl.reward import RewardParams, reward


def _finite_or_none(x) -> float | None:
    x = float(x)
    return None if math.isnan(x) else x


def reward_agreement(
    env_name: str,
    params: RewardParams,
    expert_obs: np.ndarray,
    transitions: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    gamma: float = 0.99,
    seed: int = 0,
    max_transitions: int = 2000,
) -> dict[str, float | None]:
    """Correlations and EPIC distance between the learned and the true reward.

    Args:
      env_name: environment name.
      params: learned reward parameters (a state-only reward ``R(s)``).
      expert_obs: ``[N, d]`` expert states.
      transitions: ``(obs [M, d], actions [M, ...], next_obs [M, d])`` from the
        demonstrations for EPIC, which runs on them and on as many random-policy
        transitions (also its state coverage); None skips EPIC.
      gamma: EPIC's discount.
      seed: seed of the subsamples and of the coverage actions.
      max_transitions: subsample size for EPIC (its cost is quadratic).

    Returns:
      ``corr_expert``, ``corr_grid`` (Pearson correlations with the true state reward,
      None where the true reward is constant on those states, as in CartPole-v1) and
      ``epic`` (None where undefined, same reason, or skipped).
    """
    rng = np.random.default_rng(seed)
    grid = jnp.asarray(ref.obs_grid(env_name))
    x = jnp.asarray(expert_obs)
    out = {
        "corr_expert": _finite_or_none(_correlation(env_name, params, x)),
        "corr_grid": _finite_or_none(_correlation(env_name, params, grid)),
        "epic": None,
    }
    if transitions is not None:
        half = max_transitions // 2
        rand = ref.random_transitions(env_name, 16, -(-half // 16), seed=seed)
        parts = []
        for t in (transitions, rand):
            idx = rng.choice(len(t[0]), min(len(t[0]), half), replace=False)
            parts.append([np.asarray(a)[idx] for a in t])
        obs, act, nxt = (jnp.asarray(np.concatenate(z)) for z in zip(*parts))
        cov = obs[rng.choice(len(obs), 512)]
        cov_a = jnp.asarray(ref.sample_actions(env_name, rng, 512))
        d = _epic(env_name, float(gamma), params, obs, act, nxt, cov, cov_a)
        out["epic"] = _finite_or_none(d)
    return out


# Module-level jits with the reward parameters as arguments: a sweep that evaluates many
# rewards of one shape compiles each once.
@functools.partial(jax.jit, static_argnums=0)
def _correlation(env_name, params, obs):
    return pearson(reward(params, obs), ref.state_reward(env_name, obs))


@functools.partial(jax.jit, static_argnums=(0, 1))
def _epic(env_name, gamma, params, obs, act, nxt, cov, cov_a):
    def learned(s, a, s2):
        return reward(params, s)

    def true(s, a, s2):
        return ref.true_reward(env_name, s, a, s2)

    return epic_distance(learned, true, obs, act, nxt, cov, cov_a, gamma=gamma)


def summarise_returns(returns: np.ndarray) -> dict[str, float]:
    return {"mean": float(np.mean(returns)), "std": float(np.std(returns))}
