"""What PPO carries: the training state and the part of it a policy needs."""

from __future__ import annotations

from typing import NamedTuple

import jax
import optax
from brax.envs.base import State as EnvState

from jaxirl.ppo.stats import RunningStats
from jaxirl.types import PRNGKey, PyTree


class PolicyParams(NamedTuple):
    """What a policy needs: network parameters and observation statistics."""

    params: PyTree
    obs_norm: RunningStats


class PPOState(NamedTuple):
    """Everything ``train`` carries; a pytree (stack it to vmap over seeds).

    Attributes:
      params: flax parameters of the actor-critic.
      opt_state: optax state (its step count drives the learning-rate schedule).
      env_state: brax ``State`` of the ``num_envs`` training environments.
      obs_norm: running observation statistics (``RunningStats``, ``[d]``).
      return_norm: running statistics of the discounted return (``[1]``), for
        ``normalize_reward``.
      discounted_return: ``[num_envs]`` discounted return of each env's current
        episode so far, for ``return_norm``.
      key: PRNG key for the next update.
      update_step: ``[]`` int32 number of PPO updates done so far.
    """

    params: PyTree
    opt_state: optax.OptState
    env_state: EnvState
    obs_norm: RunningStats
    return_norm: RunningStats
    discounted_return: jax.Array
    key: PRNGKey
    update_step: jax.Array

    @property
    def policy_params(self) -> PolicyParams:
        return PolicyParams(self.params, self.obs_norm)
