"""PPO's losses and advantage estimates: pure functions of arrays.

``compute_ppo_loss`` is the clipped-surrogate objective of one minibatch (PPO2 /
PureJaxRL, with the clipped value loss); ``compute_gae`` and ``discounted_returns``
are the backward and forward recursions over a ``[T, B]`` rollout.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from jaxirl.ppo.config import PPOConfig
from jaxirl.ppo.networks import entropy as policy_entropy
from jaxirl.ppo.networks import log_prob
from jaxirl.types import PyTree


class PPOBatch(NamedTuple):
    """Flat training samples ``[N, ...]`` of one rollout (or one minibatch of it).

    Attributes:
      obs_in: ``[N, d]`` network inputs (normalised observations) at collection.
      action: ``[N]`` int32 or ``[N, a]`` float32 actions taken.
      logp: ``[N]`` their log-probabilities under the collecting policy.
      value: ``[N]`` the collecting critic's values.
      advantage: ``[N]`` GAE advantages.
      target: ``[N]`` value targets (``advantage + value``).
    """

    obs_in: jax.Array
    action: jax.Array
    logp: jax.Array
    value: jax.Array
    advantage: jax.Array
    target: jax.Array


def compute_ppo_loss(
    apply_fn: Callable[[PyTree, jax.Array], tuple[Any, jax.Array]],
    params: PyTree,
    mb: PPOBatch,
    config: PPOConfig,
    discrete: bool,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """The PPO loss of one minibatch (differentiate w.r.t. ``params``).

    ``actor_loss = -mean(min(ratio * A, clip(ratio, 1 -+ clip_eps) * A))`` with the
    advantages ``A`` normalised over the minibatch; the value loss is
    ``0.5 * mean(max((V - target)^2, (V_clipped - target)^2))`` (unclipped without
    ``clip_value``); ``total = actor + vf_coef * value - ent_coef * entropy``.

    Args:
      apply_fn: ``apply_fn(params, obs_in [N, d]) -> (pi, value [N])``, e.g.
        ``ActorCritic.apply``.
      params: the network parameters being optimised.
      mb: the minibatch (``[N, ...]`` fields).
      config: ``clip_eps``, ``clip_value``, ``vf_coef`` and ``ent_coef`` are read.
      discrete: categorical (True) or Gaussian (False) policy head.

    Returns:
      ``(total [], aux)``; ``aux`` holds ``total_loss``, ``actor_loss``,
      ``value_loss``, ``entropy``, ``approx_kl`` (``mean(ratio - 1 - log ratio)``)
      and ``clip_frac`` (fraction of ``|ratio - 1| > clip_eps``), all ``[]``.
    """
    pi, value = apply_fn(params, mb.obs_in)
    logp = log_prob(discrete, pi, mb.action)
    log_ratio = logp - mb.logp
    ratio = jnp.exp(log_ratio)
    adv = (mb.advantage - mb.advantage.mean()) / (mb.advantage.std() + 1e-8)
    clipped = jnp.clip(ratio, 1.0 - config.clip_eps, 1.0 + config.clip_eps)
    actor_loss = -jnp.mean(jnp.minimum(ratio * adv, clipped * adv))
    v_err = jnp.square(value - mb.target)
    if config.clip_value:
        v_clip = mb.value + jnp.clip(
            value - mb.value, -config.clip_eps, config.clip_eps
        )
        v_err = jnp.maximum(v_err, jnp.square(v_clip - mb.target))
    value_loss = 0.5 * jnp.mean(v_err)
    ent = jnp.mean(policy_entropy(discrete, pi))
    total = actor_loss + config.vf_coef * value_loss - config.ent_coef * ent
    aux = {
        "total_loss": total,
        "actor_loss": actor_loss,
        "value_loss": value_loss,
        "entropy": ent,
        "approx_kl": jnp.mean((ratio - 1.0) - log_ratio),
        "clip_frac": jnp.mean(jnp.abs(ratio - 1.0) > config.clip_eps),
    }
    return total, aux


def compute_gae(
    rewards: jax.Array,
    values: jax.Array,
    next_values: jax.Array,
    terminated: jax.Array,
    episode_done: jax.Array,
    gamma: float,
    gae_lambda: float,
) -> tuple[jax.Array, jax.Array]:
    """GAE with truncation bootstrapping.

    ``next_values[t]`` is the value of the state the step reached *before* any reset,
    so a truncated step bootstraps from it and a terminated one from zero; the
    recursion stops at every episode end.

    Args:
      rewards: ``[T, B]``.
      values: ``[T, B]`` V(s_t).
      next_values: ``[T, B]`` V(s_{t+1}) of the same episode.
      terminated: ``[T, B]`` 0/1.
      episode_done: ``[T, B]`` 0/1, terminated or truncated.
      gamma: discount.
      gae_lambda: GAE lambda.

    Returns:
      ``(advantages [T, B], value_targets [T, B])``.
    """
    deltas = rewards + gamma * next_values * (1.0 - terminated) - values

    def body(adv_next, x):  # one step of the backward GAE recursion
        delta, done = x
        adv = delta + gamma * gae_lambda * (1.0 - done) * adv_next
        return adv, adv

    _, adv = jax.lax.scan(
        body, jnp.zeros_like(deltas[0]), (deltas, episode_done), reverse=True
    )
    return adv, adv + values


def discounted_returns(
    running: jax.Array, rewards: jax.Array, episode_done: jax.Array, gamma: float
) -> tuple[jax.Array, jax.Array]:
    """Running discounted returns, as SB3's ``VecNormalize`` accumulates them.

    Args:
      running: ``[B]`` discounted return of each env's episode before this rollout.
      rewards: ``[T, B]``.
      episode_done: ``[T, B]`` 0/1; the accumulator restarts after an episode end.
      gamma: discount.

    Returns:
      ``(running [B] after the rollout, returns [T, B])``.
    """

    def body(ret, x):  # accumulate one step, restart after episode ends
        r, done = x
        ret = ret * gamma + r
        return ret * (1.0 - done), ret

    return jax.lax.scan(body, running, (rewards, episode_done))
