"""Shared type aliases and the trajectory container used across ``jaxirl``."""

from __future__ import annotations

from typing import Any, NamedTuple

import jax

PRNGKey = jax.Array  # a typed key from ``jax.random.key``
PyTree = Any


class Transition(NamedTuple):
    """A batch of environment transitions, time-major.

    Shapes below are for ``T`` steps of ``B`` environments; ``d`` is the observation
    size. Actions are ``[T, B]`` int32 for discrete environments and ``[T, B, 1]``
    float32 for Pendulum.

    Attributes:
      obs: ``[T, B, d]`` raw (unnormalised) pre-step observations ``s_t``.
      action: ``[T, B]`` or ``[T, B, a]`` actions ``a_t`` (unclipped; the env clips).
      reward: ``[T, B]`` the environment's true reward ``r_t``.
      done: ``[T, B]`` float 0/1, the episode *terminated* at this step (gymnasium's
        ``terminated``; truncation excluded).
      truncation: ``[T, B]`` float 0/1, the episode was cut by the time limit at this
        step. After a ``done`` or ``truncation`` step, ``obs[t + 1]`` is the first
        observation of a fresh episode.
      next_obs: ``[T, B, d]`` the observation reached by the step, before any reset
        (``s_{t+1}`` of the same episode).
    """

    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    done: jax.Array
    truncation: jax.Array
    next_obs: jax.Array


__all__ = ["PRNGKey", "PyTree", "Transition"]
