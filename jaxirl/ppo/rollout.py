"""Stepping the policy in the environments: one step function for every rollout.

``make_env_step`` is the body of every scan over time here: the training rollout of
``make_ppo`` (``collect``) and the evaluation rollouts (``rollout``,
``make_rollout``) both call it and keep the fields they need.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
from brax.envs.base import Env
from brax.envs.base import State as EnvState

import envs
from envs.spec import EnvSpec, is_discrete
from jaxirl.ppo.config import PPOConfig
from jaxirl.ppo.networks import (
    _act,
    as_policy_params,
    log_prob,
    make_network,
)
from jaxirl.ppo.state import PolicyParams, PPOState
from jaxirl.types import PRNGKey, Transition


class Step(NamedTuple):
    """One vectorised env step, everything any caller keeps (``[B, ...]`` fields).

    Attributes:
      obs: ``[B, d]`` raw ``s_t``.
      obs_in: ``[B, d]`` the network input for ``s_t``.
      action: ``[B]`` int32 or ``[B, a]`` float32.
      logp: ``[B]`` log-probability of ``action``.
      value: ``[B]`` V(s_t).
      true_reward: ``[B]`` the environment's reward.
      terminated: ``[B]`` 0/1, the episode terminated (truncation excluded).
      truncation: ``[B]`` 0/1, the time limit cut the episode.
      episode_done: ``[B]`` 0/1, terminated or truncated.
      final_obs: ``[B, d]`` ``s_{t+1}`` before any reset.
      episode_return: ``[B]`` true return so far (complete where ``episode_done``).
    """

    obs: jax.Array
    obs_in: jax.Array
    action: jax.Array
    logp: jax.Array
    value: jax.Array
    true_reward: jax.Array
    terminated: jax.Array
    truncation: jax.Array
    episode_done: jax.Array
    final_obs: jax.Array
    episode_return: jax.Array


def make_env_step(
    env: Env,
    apply_fn: Callable,
    config: PPOConfig,
    discrete: bool,
    deterministic: bool = False,
) -> Callable[[PolicyParams, EnvState, PRNGKey], tuple[EnvState, Step]]:
    """``step(policy_params, env_state, key) -> (env_state, Step)``.

    Args:
      env: a batched, auto-resetting env (``envs.make_training_env``).
      apply_fn: the network's ``apply``.
      config: the policy's ``PPOConfig`` (observation normalisation).
      discrete: categorical (True) or Gaussian (False) actions.
      deterministic: greedy actions (``key`` unused); else sampled with ``key``.
    """

    def step(pp: PolicyParams, env_state: EnvState, key: PRNGKey):
        obs = env_state.obs
        obs_in, pi, value, action = _act(
            apply_fn, config, discrete, deterministic, pp, obs, key
        )
        nxt = env.step(env_state, action)
        trunc = nxt.info["truncation"]
        return nxt, Step(
            obs=obs,
            obs_in=obs_in,
            action=action,
            logp=log_prob(discrete, pi, action),
            value=value,
            true_reward=nxt.reward,
            terminated=nxt.done * (1.0 - trunc),
            truncation=trunc,
            episode_done=nxt.done,
            final_obs=nxt.info["final_obs"],
            episode_return=nxt.info["episode_metrics"]["sum_reward"],
        )

    return step


def collect(
    step: Callable[[PolicyParams, EnvState, PRNGKey], tuple[EnvState, Step]],
    pp: PolicyParams,
    env_state: EnvState,
    key: PRNGKey,
    num_steps: int,
) -> tuple[EnvState, Step]:
    """``num_steps`` steps from ``env_state`` (the training rollout).

    Returns:
      ``(env_state, steps)``: the envs after the last step and ``[T, B, ...]`` steps.
    """

    def body(carry, _):  # one vectorised env step under the current policy
        env_state, key = carry
        key, k_act = jax.random.split(key)
        env_state, out = step(pp, env_state, k_act)
        return (env_state, key), out

    (env_state, _), traj = jax.lax.scan(body, (env_state, key), None, num_steps)
    return env_state, traj


def as_transition(s: Step) -> Transition:
    """The ``Transition`` fields of a ``Step`` (any leading shape)."""
    return Transition(
        obs=s.obs,
        action=s.action,
        reward=s.true_reward,
        done=s.terminated,
        truncation=s.truncation,
        next_obs=s.final_obs,
    )


def rollout(
    env: str | EnvSpec,
    config: PPOConfig,
    ppo_state: PPOState | PolicyParams,
    key: PRNGKey,
    num_envs: int,
    num_steps: int,
    deterministic: bool = False,
) -> Transition:
    """Runs the policy from fresh resets of ``num_envs`` auto-resetting envs.

    Pure and jittable with ``env``, ``config``, ``num_envs``, ``num_steps`` and
    ``deterministic`` static (e.g. ``jax.jit(partial(rollout, name, cfg,
    num_envs=64, num_steps=200))``); ``make_rollout`` does that binding.

    Args:
      env: environment name or ``EnvSpec`` (its time limit, random auto-reset).
      config: the policy's ``PPOConfig``.
      ppo_state: a ``PPOState`` or ``PolicyParams``.
      key: PRNG key (resets and action sampling).
      num_envs: parallel environments ``B``.
      num_steps: steps ``T``.
      deterministic: greedy actions.

    Returns:
      A ``Transition`` with ``[T, B, ...]`` fields.
    """
    pp = as_policy_params(ppo_state)
    network, base = make_network(env, config)
    train_env = envs.make_training_env(env, num_envs)
    step = make_env_step(
        train_env, network.apply, config, is_discrete(base), deterministic
    )
    k_reset, k_act = jax.random.split(key)

    def body(env_state, k):  # one vectorised env step
        env_state, out = step(pp, env_state, k)
        return env_state, as_transition(out)

    keys = jax.random.split(k_act, num_steps)
    _, traj = jax.lax.scan(body, train_env.reset(k_reset), keys)
    return traj


def make_rollout(
    env: str | EnvSpec,
    config: PPOConfig,
    num_envs: int,
    num_steps: int,
    deterministic: bool = False,
) -> Callable[[PPOState | PolicyParams, PRNGKey], Transition]:
    """``rollout`` with its static arguments bound: ``fn(ppo_state, key)``."""

    def fn(ppo_state: PPOState | PolicyParams, key: PRNGKey) -> Transition:
        return rollout(env, config, ppo_state, key, num_envs, num_steps, deterministic)

    return fn


def first_episode_weights(traj) -> jax.Array:
    """``[T, B]`` 1 up to and including each env's first episode end, 0 after."""
    ended = jnp.maximum(traj.done, traj.truncation)
    before = jnp.cumsum(ended, axis=0) - ended  # episode ends strictly before t
    return (before == 0).astype(jnp.float32)


def first_episodes_return(traj: Transition, weights: jax.Array | None = None):
    """``[]`` the mean true return of a fresh-reset rollout's first episodes (capped
    at its ``T`` steps): every method's ``rollout_return``.

    Args:
      traj: a ``rollout``'s ``[T, B]`` transitions.
      weights: ``first_episode_weights(traj)``, where the caller has it already.
    """
    weights = first_episode_weights(traj) if weights is None else weights
    return (traj.reward * weights).sum() / jnp.maximum(weights[0].size, 1)
