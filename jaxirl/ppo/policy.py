"""A trained PPO policy as a numpy callable for the gymnasium originals.

The host-side wrapper (its key stream is the only mutable state) is
``envs.gymnasium_adapter.as_numpy_policy``; this binds it to PPO's policy network.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import numpy as np

from envs import gymnasium_adapter
from envs.spec import EnvSpec
from jaxirl.ppo.config import PPOConfig
from jaxirl.ppo.networks import _as_policy_params, make_policy
from jaxirl.ppo.state import PolicyParams, PPOState


def as_numpy_policy(
    env: str | EnvSpec,
    config: PPOConfig,
    state_or_params: PPOState | PolicyParams,
    deterministic: bool = True,
    seed: int = 0,
) -> Callable[[np.ndarray], np.ndarray]:
    """``np [N, d] -> np actions`` of a PPO policy (greedy, or sampled from a key
    stream seeded by ``seed``), for ``envs.gymnasium_adapter``."""
    return gymnasium_adapter.as_numpy_policy(
        jax.jit(make_policy(env, config, deterministic)),
        _as_policy_params(state_or_params),
        None if deterministic else jax.random.key(seed),
    )
