"""Whole episodes of a policy, where they count: the gymnasium original when the
environment has one (``EnvSpec.gym_id``), else the JAX environment itself.

A policy here is a host callable ``obs [N, d] (numpy) -> actions [N, ...]``, called once
per time step on the whole batch of episodes (finished episodes' rows are ignored);
``envs.gymnasium_adapter.as_numpy_policy`` makes one from a pure JAX policy. Both
paths return the same ``Episodes``, so demonstrations and evaluations read alike.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from envs import gymnasium_adapter
from envs.gymnasium_adapter import Episodes
from envs.registry import get_spec
from envs.spec import EnvSpec

Policy = Callable[[np.ndarray], np.ndarray]


def run_episodes(
    env: str | EnvSpec,
    policy: Policy,
    episodes: int,
    seed: int = 0,
    max_steps: int | None = None,
) -> Episodes:
    """``episodes`` episodes of ``policy``, at most ``max_steps`` (default: the time
    limit) steps each, in the original (gymnasium seeds ``seed + i``) or in JAX (keys
    from ``seed``)."""
    spec = get_spec(env)
    if spec.gym_id is not None:
        return gymnasium_adapter.run_episodes(spec, policy, episodes, seed, max_steps)
    return run_jax_episodes(spec, policy, episodes, seed, max_steps)


def evaluate_policy(
    env: str | EnvSpec, policy: Policy, episodes: int = 100, seed: int = 0
) -> np.ndarray:
    """``[episodes]`` true returns of ``policy`` (see ``run_episodes``)."""
    return run_episodes(env, policy, episodes, seed).returns


@functools.lru_cache(maxsize=32)
def _batched(spec: EnvSpec) -> tuple[Callable, Callable]:
    """The jitted batched ``reset`` and ``step`` of ``spec``'s environment: one pair a
    spec (specs hash by identity), so a process's evaluations compile them once a batch
    size, not once a call."""
    base = spec.make()
    return jax.jit(jax.vmap(base.reset)), jax.jit(jax.vmap(base.step))


def run_jax_episodes(
    env: str | EnvSpec,
    policy: Policy,
    episodes: int,
    seed: int = 0,
    max_steps: int | None = None,
) -> Episodes:
    """``run_episodes`` in the JAX environment: one batch of ``episodes`` envs, one
    jitted step per time step, each env's episode recorded up to its end."""
    spec = get_spec(env)
    limit = max_steps or spec.time_limit
    reset, step = _batched(spec)
    state = reset(jax.random.split(jax.random.key(seed), episodes))
    obs = [np.asarray(state.obs)]
    acts, rews, terms = [], [], []
    active = np.ones(episodes, bool)
    length = np.full(episodes, limit)
    for t in range(limit):
        a = np.asarray(policy(obs[-1].astype(np.float32)))
        state = step(state, jnp.asarray(a))
        done = np.asarray(state.done) > 0
        obs.append(np.asarray(state.obs))
        acts.append(a)
        rews.append(np.asarray(state.reward, np.float64))
        terms.append(done)
        length[active & done] = t + 1
        active &= ~done
        if not active.any():
            break
    obs, acts, rews, terms = (np.stack(x) for x in (obs, acts, rews, terms))
    out = Episodes([], [], [], [], [])
    for i, n in enumerate(length):
        term = terms[:n, i].copy()
        out.observations.append(obs[: n + 1, i].astype(np.float32))
        out.actions.append(acts[:n, i])
        out.rewards.append(rews[:n, i])
        out.terminations.append(term)
        trunc = np.zeros(n, bool)
        trunc[-1] = not term[-1]
        out.truncations.append(trunc)
    return out
