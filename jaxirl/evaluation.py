"""How good a learned reward is: agreement with the true reward, and policies' returns.

Host-side glue around pure functions: Pearson correlation of the learned and the true
state reward on expert states and on a uniform grid, and the EPIC distance
(``jaxirl.epic``) on the demonstrations' transitions together with a random policy's
(``random_transitions``: an expert alone may never visit the states where the true
reward differs, e.g. when it is 1 on every state the expert keeps to). The true reward,
the grid and the action sampler come from the environment's spec. A trained PPO policy
becomes a host callable for the episodes in the originals with ``as_numpy_policy``.
"""

from __future__ import annotations

import functools
import math
import threading
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

import envs
from envs import gymnasium_adapter
from envs.spec import EnvSpec
from jaxirl.epic import canonicalise, pearson, pearson_distance
from jaxirl.families import family_of
from jaxirl.ppo.config import PPOConfig
from jaxirl.ppo.networks import as_policy_params, make_policy
from jaxirl.ppo.state import PolicyParams, PPOState
from jaxirl.reward import RewardParams, on_states, reward


def _finite_or_none(x) -> float | None:
    x = float(x)
    return None if math.isnan(x) else x


def reward_agreement(
    env: str | envs.EnvSpec,
    params: RewardParams,
    expert_obs: np.ndarray,
    transitions: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    gamma: float = 0.99,
    seed: int = 0,
    max_transitions: int = 2000,
) -> dict[str, float | None]:
    """Correlations and EPIC distance between the learned and the true reward.

    Args:
      env: the environment (a name or its spec).
      params: learned reward parameters, a reward of states ``R(s)`` or of states
        and actions (the correlations with the state reward read its state part).
      expert_obs: ``[N, d]`` expert states.
      transitions: ``(obs [M, d], actions [M, ...], next_obs [M, d])`` from the
        demonstrations for EPIC, which runs on them and on as many random-policy
        transitions (also its state coverage); None skips EPIC.
      gamma: EPIC's discount.
      seed: seed of the subsamples and of the coverage actions.
      max_transitions: subsample size for EPIC (its cost is quadratic).

    Returns:
      ``corr_expert``, ``corr_grid`` (Pearson correlations with the true state reward,
      None where the true reward is constant on those states or the spec has no state
      reward or grid), ``epic`` (None where undefined, same reason, or skipped:
      no transitions or no ``transition_reward``) and ``epic_ci``, its 95% bootstrap
      interval over the evaluated transitions (``[low, high]``, or None).
    """
    spec = envs.get_spec(env)
    rng = np.random.default_rng(seed)
    out = {"corr_expert": None, "corr_grid": None, "epic": None, "epic_ci": None}
    if spec.state_reward is not None:
        # host arrays into the jitted functions: eager conversions and indexing would
        # compile a program each
        x = np.asarray(expert_obs)
        out["corr_expert"] = _finite_or_none(_correlation(spec, params, x))
        if spec.grid_ranges is not None:
            grid = spec.obs_grid()
            out["corr_grid"] = _finite_or_none(_correlation(spec, params, grid))
    if transitions is not None and spec.transition_reward is not None:
        sample = _epic_sample(spec, transitions, rng, seed, max_transitions)
        ca, cb = _canonical(spec, float(gamma), params, *sample)
        out["epic"], out["epic_ci"] = _distance_with_interval(ca, cb, seed)
    return out


def _epic_sample(spec, transitions, rng, seed: int, max_transitions: int):
    """EPIC's sample: up to ``max_transitions // 2`` of the demonstrations'
    transitions and as many of a random policy's, and 512 coverage states (from
    them) and actions."""
    half = max_transitions // 2
    rand = random_transitions(spec, 16, -(-half // 16), seed=seed)
    parts = []
    for t in (transitions, rand):
        idx = rng.choice(len(t[0]), min(len(t[0]), half), replace=False)
        parts.append([np.asarray(a)[idx] for a in t])
    obs, act, nxt = (np.concatenate(z) for z in zip(*parts))
    cov = obs[rng.choice(len(obs), 512)]
    return obs, act, nxt, cov, spec.random_actions(rng, 512)


def _distance_with_interval(ca, cb, seed: int, reps: int = 1000):
    """EPIC's distance of canonicalised rewards ``ca``, ``cb`` ``[N]`` and its 95%
    percentile bootstrap interval over the transitions: ``(d, [low, high])``, or
    ``(None, None)`` where undefined (a reward constant on the sample)."""
    ca, cb = np.asarray(ca, np.float64), np.asarray(cb, np.float64)
    d = _finite_or_none(pearson_distance(ca, cb))
    if d is None:
        return None, None
    idx = np.random.default_rng(seed).integers(0, len(ca), (reps, len(ca)))
    a, b = ca[idx], cb[idx]
    a, b = a - a.mean(1, keepdims=True), b - b.mean(1, keepdims=True)
    den = np.sqrt((a * a).sum(1) * (b * b).sum(1))
    rho = np.clip((a * b).sum(1) / np.where(den > 0, den, np.nan), -1, 1)
    ds = np.sqrt((1 - rho[np.isfinite(rho)]) / 2)
    if not len(ds):
        return d, None
    return d, [float(np.percentile(ds, 2.5)), float(np.percentile(ds, 97.5))]


def shaped_true_epic(
    env: str | envs.EnvSpec,
    transitions: tuple[np.ndarray, np.ndarray, np.ndarray],
    gamma: float = 0.99,
    seed: int = 0,
    max_transitions: int = 2000,
) -> dict[str, float | list | None]:
    """EPIC's zero, computed as every learned reward's distance is: the true reward
    scaled by a positive factor and shaped by a random potential (a random two-layer
    network of the state), against the true reward, on the same kind of sample. About
    0 where EPIC works; an uncorrelated reward sits at about 0.707 and an
    anti-correlated one at 1, so together with the random control's distance it puts
    a learned reward's distance on a scale.

    Returns:
      ``{"epic", "epic_ci"}`` (None without a ``transition_reward``).
    """
    spec = envs.get_spec(env)
    if spec.transition_reward is None:
        return {"epic": None, "epic_ci": None}
    rng = np.random.default_rng(seed)
    sample = _epic_sample(spec, transitions, rng, seed, max_transitions)
    d = sample[0].shape[-1]
    potential = (rng.normal(size=(d, 16)).astype(np.float32) / np.sqrt(d),
                 rng.normal(size=(16,)).astype(np.float32),
                 np.float32(rng.uniform(0.5, 2.0)))
    ca, cb = _canonical_shaped(spec, float(gamma), potential, *sample)
    epic, ci = _distance_with_interval(ca, cb, seed)
    return {"epic": epic, "epic_ci": ci}


# Module-level jits with the reward parameters as arguments: a sweep that evaluates many
# rewards of one shape compiles each once.
@functools.partial(jax.jit, static_argnums=0)
def _correlation(spec, params, obs):
    return pearson(reward(on_states(params), obs), spec.state_reward(obs))


@functools.partial(jax.jit, static_argnums=(0, 1))
def _canonical(spec, gamma, params, obs, act, nxt, cov, cov_a):
    """The canonicalised learned and true rewards of the sample (``[N]`` each)."""
    def learned(s, a, s2):
        return reward(params, family_of(params).inputs(s, a))

    args = (obs, act, nxt, cov, cov_a, gamma)
    return (canonicalise(learned, *args),
            canonicalise(spec.transition_reward, *args))


@functools.partial(jax.jit, static_argnums=(0, 1))
def _canonical_shaped(spec, gamma, potential, obs, act, nxt, cov, cov_a):
    """The canonicalised shaped true reward and true reward of the sample."""
    w1, w2, scale = potential

    def phi(s):
        return jnp.tanh(s @ w1) @ w2

    def shaped(s, a, s2):
        return scale * spec.transition_reward(s, a, s2) + gamma * phi(s2) - phi(s)

    args = (obs, act, nxt, cov, cov_a, gamma)
    return (canonicalise(shaped, *args),
            canonicalise(spec.transition_reward, *args))


_TRANSITIONS_LOCK = threading.Lock()


def random_transitions(
    env: str | envs.EnvSpec, num_envs: int = 16, num_steps: int = 128, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Transitions of a uniform random policy from fresh resets (EPIC's coverage).

    Expert transitions alone may not cover the states where rewards differ (a true
    reward that is 1 on every expert state); a random policy visits the states the
    expert avoids.

    Returns:
      ``(obs, actions, next_obs)`` numpy arrays of ``num_envs * num_steps`` rows
      (``next_obs`` is the true successor, before any auto-reset); cached, so a sweep
      that evaluates many rewards simulates (and compiles) this once, and a run
      whose baseline is scored on another thread at the same time waits for it.
    """
    with _TRANSITIONS_LOCK:
        return _random_transitions(env, num_envs, num_steps, seed)


@functools.lru_cache(maxsize=8)
def _random_transitions(env, num_envs: int, num_steps: int, seed: int):
    spec = envs.get_spec(env)
    rng = np.random.default_rng(seed)
    acts = spec.random_actions(rng, num_envs * num_steps)
    acts = acts.reshape((num_steps, num_envs) + acts.shape[1:])
    env = envs.make_training_env(spec, num_envs)

    def step(state, a):
        nxt = env.step(state, a)
        return nxt, (state.obs, nxt.info["final_obs"])

    @jax.jit
    def run(key, acts):
        return jax.lax.scan(step, env.reset(key), acts)[1]

    obs, nxt = run(jax.random.key(seed), acts)

    def flat(x):
        x = np.asarray(x).reshape((-1,) + x.shape[2:])
        x.setflags(write=False)  # shared by the cache
        return x

    return flat(obs), flat(acts), flat(nxt)


def summarise_returns(returns: np.ndarray) -> dict[str, float]:
    """``{"mean", "std"}`` of episode returns ``[E]`` (the population std)."""
    return {"mean": float(np.mean(returns)), "std": float(np.std(returns))}


def as_numpy_policy(
    env: str | EnvSpec,
    config: PPOConfig,
    state_or_params: PPOState | PolicyParams,
    deterministic: bool = True,
    seed: int = 0,
) -> Callable[[np.ndarray], np.ndarray]:
    """``np [N, d] -> np actions`` of a PPO policy (greedy, or sampled from a key
    stream seeded by ``seed``), for ``envs.episodes`` and ``envs.gymnasium_adapter``.

    Binds the host-side wrapper ``envs.gymnasium_adapter.as_numpy_policy`` (its key
    stream is the only mutable state) to PPO's policy network."""
    return gymnasium_adapter.as_numpy_policy(
        jax.jit(make_policy(env, config, deterministic)),
        as_policy_params(state_or_params),
        None if deterministic else jax.random.key(seed),
    )
