"""Running mean/variance statistics (observation and return normalisation)."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxirl.ppo.config import PPOConfig


class RunningStats(NamedTuple):
    """Running mean/variance of observations (parallel Welford merge).

    Attributes:
      mean: ``[d]``.
      var: ``[d]`` population variance.
      count: ``[]`` float32 number of samples seen (starts at a tiny epsilon).
    """

    mean: jax.Array
    var: jax.Array
    count: jax.Array


def init_stats(obs_size: int) -> RunningStats:
    """Empty statistics: mean 0, variance 1, count 1e-4 (SB3's ``RunningMeanStd``)."""
    return RunningStats(
        jnp.zeros((obs_size,), jnp.float32),
        jnp.ones((obs_size,), jnp.float32),
        jnp.asarray(1e-4, jnp.float32),
    )


def update_stats(stats: RunningStats, x: jax.Array) -> RunningStats:
    """Merges a batch ``x [N, d]`` into ``stats`` (Chan et al. parallel update)."""
    x = x.reshape(-1, stats.mean.shape[-1]).astype(jnp.float32)
    b_count = jnp.asarray(x.shape[0], jnp.float32)
    b_mean, b_var = x.mean(0), x.var(0)
    delta = b_mean - stats.mean
    total = stats.count + b_count
    mean = stats.mean + delta * b_count / total
    m2 = (
        stats.var * stats.count
        + b_var * b_count
        + delta**2 * stats.count * b_count / total
    )
    return RunningStats(mean, m2 / total, total)


def normalize_obs(config: PPOConfig, stats: RunningStats, obs: jax.Array) -> jax.Array:
    """Network input for raw ``obs [..., d]``: the fixed standardisation
    (``obs_shift``, ``obs_scale``) or the running statistics (``normalize_obs``);
    the identity with neither."""
    obs = obs.astype(jnp.float32)
    if config.obs_scale is not None:
        shift = jnp.asarray(config.obs_shift, jnp.float32)
        scale = jnp.asarray(config.obs_scale, jnp.float32)
        return jnp.clip((obs - shift) / scale, -config.obs_clip, config.obs_clip)
    if not config.normalize_obs:
        return obs
    z = (obs - stats.mean) / jnp.sqrt(stats.var + 1e-8)
    return jnp.clip(z, -config.obs_clip, config.obs_clip)
