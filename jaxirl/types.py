"""Shared type aliases and the data containers used across ``jaxirl``: a batch of
environment transitions, and demonstrations as stored on disk (``jaxirl.demos``)."""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import numpy as np

PRNGKey = jax.Array  # a typed key from ``jax.random.key``
PyTree = Any


class Transition(NamedTuple):
    """A batch of environment transitions, time-major.

    Shapes below are for ``T`` steps of ``B`` environments; ``d`` is the observation
    size. Actions are ``[T, B]`` int32 for discrete environments and ``[T, B, a]``
    float32 for continuous ones.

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


class Demonstrations(NamedTuple):
    """Concatenated expert episodes (the layout is in ``jaxirl.demos``).

    Attributes:
      observations: ``[N + E, d]`` float32, each episode's final observation included.
      actions: ``[N]`` int64 (discrete) or ``[N, a]`` float32.
      rewards: ``[N]`` float64 true rewards.
      terminations: ``[N]`` bool.
      truncations: ``[N]`` bool.
      episode_starts: ``[E]`` int64 offsets into ``observations``.
      episode_lengths: ``[E]`` int64 transitions per episode ``T_i``.
      metadata: JSON-serialisable dict; ``environment`` and ``format_version`` at
        least; ``from_episodes`` / the experts CLI add ``seed``,
        ``expert_mean_return``, ``expert_std_return``.
    """

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray
    episode_starts: np.ndarray
    episode_lengths: np.ndarray
    metadata: dict

    @property
    def num_episodes(self) -> int:
        return int(self.episode_lengths.shape[0])

    @property
    def num_transitions(self) -> int:
        return int(self.actions.shape[0])

    @property
    def returns(self) -> np.ndarray:
        """``[E]`` undiscounted return of each episode."""
        ends = np.cumsum(self.episode_lengths)
        sums = np.add.reduceat(self.rewards, ends - self.episode_lengths)
        return np.where(self.episode_lengths > 0, sums, 0.0)

    def episode(self, i: int) -> dict[str, np.ndarray]:
        """Episode ``i``: observations ``[T_i + 1, d]``, the other fields ``[T_i]``."""
        t0 = int(self.episode_starts[i]) - i
        n = int(self.episode_lengths[i])
        o0 = int(self.episode_starts[i])
        return {
            "observations": self.observations[o0 : o0 + n + 1],
            "actions": self.actions[t0 : t0 + n],
            "rewards": self.rewards[t0 : t0 + n],
            "terminations": self.terminations[t0 : t0 + n],
            "truncations": self.truncations[t0 : t0 + n],
        }


__all__ = ["Demonstrations", "PRNGKey", "PyTree", "Transition"]
