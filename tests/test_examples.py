"""The examples run, at a small size."""

import importlib.util
import os
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _load(name):
    spec = importlib.util.spec_from_file_location(name, os.path.join(ROOT, "examples",
                                                                     f"{name}.py"))
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # dataclasses (a Flax module) look their module up there
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_custom_env_example_learns_a_reward_that_trains_a_fresh_policy(tmp_path):
    # An environment defined in the example file (no registry entry, no gymnasium
    # original), scripted demonstrations, IRL, a fresh PPO policy evaluated in JAX.
    mod = _load("custom_env")
    row = mod.main(["--out", str(tmp_path / "run"), "--cache-dir", str(tmp_path / "c"),
                    "--epochs", "2", "--ppo-updates", "10", "--eval-episodes", "20"])
    r, random = row["returns"], row["random_return"]
    expert, fresh = r["expert"]["mean"], r["learned_reward_policy"]["mean"]
    assert (fresh - random) / (expert - random) >= 0.8  # normalised return
    assert fresh > r["bias_control"]["mean"] and fresh > r["random_control"]["mean"]
    assert fresh > r["still_policy"]["mean"]  # the point mass's action 0
    assert row["corr_expert"] is not None and row["epic"] is not None
    assert os.path.exists(tmp_path / "run" / "expert_vs_learned.png")


def test_reward_in_jax_example_runs(capsys):
    # the reward as a pure function and as a Flax module, isotropic kernels included
    _load("reward_in_jax").main()
    assert "learned RBF weights" in capsys.readouterr().out
