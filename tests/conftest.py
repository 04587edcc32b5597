"""Shared fixtures: small CartPole demonstrations made without training an expert."""

import numpy as np
import pytest

from envs.gymnasium_adapter import run_episodes
from jaxirl import demos


def pd_policy(obs):
    # A hand-made CartPole controller (push toward where the pole is falling): keeps the
    # pole up for 200+ steps, and makes test demonstrations without training an expert.
    return (obs[:, 2] + 0.5 * obs[:, 3] + 0.01 * obs[:, 1] > 0).astype(np.int32)


@pytest.fixture(scope="session")
def demo_file(tmp_path_factory):
    """6 CartPole-v1 episodes of 100 steps from ``pd_policy``, saved as ``.npz``."""
    eps = run_episodes("CartPole-v1", pd_policy, 6, seed=0, max_steps=100)
    d = demos.from_episodes(
        eps,
        {"environment": "CartPole-v1", "seed": 0, "expert_mean_return": 100.0,
         "expert_std_return": 0.0},
    )
    path = tmp_path_factory.mktemp("demos") / "cartpole.npz"
    demos.save_demos(path, d)
    return str(path)
