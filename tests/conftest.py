"""Shared fixtures: small CartPole demonstrations made without training an expert;
the modules with the most long cases first."""

import collections

import jax
import pytest

from envs.cartpole import state_feedback
from envs.gymnasium_adapter import run_episodes
from jaxirl import demos


@pytest.fixture(scope="session")
def demo_file(tmp_path_factory):
    """6 CartPole-v1 episodes of 100 steps from the scripted controller (no expert
    training), saved as ``.npz``."""
    eps = run_episodes("CartPole-v1", state_feedback, 6, seed=0, max_steps=100)
    d = demos.from_episodes(
        eps,
        {"environment": "CartPole-v1", "seed": 0, "expert_mean_return": 100.0,
         "expert_std_return": 0.0},
    )
    path = tmp_path_factory.mktemp("demos") / "cartpole.npz"
    demos.save_demos(path, d)
    return str(path)


@pytest.fixture
def x64():
    """Run a test in float64; the flag is restored afterwards."""
    # jax.enable_x64 is jax >= 0.8's name; pyproject.toml allows jax 0.6
    enable_x64 = (jax.enable_x64 if hasattr(jax, "enable_x64")
                  else jax.experimental.enable_x64)
    with enable_x64(True):
        yield


def pytest_collection_modifyitems(items):
    """The modules with the most ``slow`` cases run first, each module's tests in
    their order: the two workers (``--dist loadscope``, a module to a worker) then end
    on short modules together, not one of them on a long one."""
    slow = collections.Counter(i.module.__name__ for i in items
                               if i.get_closest_marker("slow"))
    items.sort(key=lambda i: -slow[i.module.__name__])
