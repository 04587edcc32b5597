"""Tests of envs/reach.py: the goal-reaching family whose dimension is a parameter."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs.reach import Reach, reach_spec


@pytest.mark.parametrize("name, d, r", [("reach/d4", 4, 4), ("reach/d16-r2", 16, 2),
                                        ("reach/d3-r3", 3, 3)])
def test_names(name, d, r) -> None:
    spec = envs.get_spec(name)
    env = spec.make()
    assert (env.observation_size, env.action_size) == (d, r)
    assert spec.name == (f"reach/d{d}" if r == d else name)
    assert envs.get_spec(name) is spec  # one spec a member: compiled programs shared
    assert not spec.terminates and spec.scripted_policy is not None


@pytest.mark.parametrize("name, scale", [("reach/d16", 1), ("reach/d64-r16", 1),
                                         ("reach/d17", 2), ("reach/d32", 2),
                                         ("reach/d64-r33", 3), ("reach/d64", 4)])
def test_the_demonstrators_budget_grows_with_the_controlled_coordinates(name, scale
                                                                        ) -> None:
    spec = envs.get_spec(name)
    assert spec.expert_ppo["num_updates"] == 300 * scale


@pytest.mark.parametrize("name", ["reach/d", "reach/d4-r5", "reach/d0", "reach/d4-r0",
                                  "reach/d2000", "reach/x4"])
def test_bad_names(name) -> None:
    with pytest.raises(ValueError, match="reach"):
        envs.get_spec(name)


def test_step_moves_the_controlled_coordinates_only() -> None:
    env = Reach(6, 2)
    state = env.reset(jax.random.key(0))
    x0 = np.asarray(state.obs)
    assert np.all(np.abs(x0) <= 1.0)
    state = env.step(state, jnp.array([3.0, -0.5]))  # clipped to [1, -0.5]
    x1 = np.asarray(state.obs)
    np.testing.assert_allclose(x1[:2], np.clip(x0[:2] + [0.1, -0.05], -2, 2), atol=1e-6)
    np.testing.assert_array_equal(x1[2:], x0[2:])  # distractors stay put
    np.testing.assert_allclose(state.reward, -np.linalg.norm(x1[:2] - 0.5), rtol=1e-6)
    spec = reach_spec("reach/d6-r2")
    np.testing.assert_allclose(spec.transition_reward(x0, None, x1), state.reward,
                               rtol=1e-6)
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        env.step(state, jnp.zeros(3))


def _episode_return(env, policy, key, steps=50) -> float:
    state, total = env.reset(key), 0.0
    for _ in range(steps):
        state = env.step(state, jnp.asarray(policy(np.asarray(state.obs)[None])[0]))
        total += float(state.reward)
    return total


@pytest.mark.parametrize("d, r", [(8, 8), (12, 3)])
def test_the_scripted_expert_reaches_the_goal(d, r) -> None:
    """The expert is at the goal within ``1.5 / speed`` steps and holds it; random
    actions do far worse."""
    env = Reach(d, r)
    state = env.reset(jax.random.key(1))
    for _ in range(16):
        state = env.step(state, jnp.asarray(env.expert(np.asarray(state.obs)[None])[0]))
    np.testing.assert_allclose(np.asarray(state.obs)[:r], 0.5, atol=1e-5)
    rng = np.random.default_rng(0)
    keys = jax.random.split(jax.random.key(2), 3)
    expert = np.mean([_episode_return(env, env.expert, k) for k in keys])
    rand = np.mean([_episode_return(
        env, lambda o: rng.uniform(-1, 1, (1, r)).astype(np.float32), k) for k in keys])
    assert expert > 0.5 * rand  # returns are negative: the expert's is far above
