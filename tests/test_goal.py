"""Tests of envs/goal.py: a point and a target drawn anew every episode, observed."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs.episodes import run_episodes
from envs.goal import COST, SPEED, Goal


@pytest.mark.parametrize("name, n, obs, cost", [
    ("goal/d3", 3, 6, False), ("goal/d3-rel", 3, 9, False),
    ("goal/d10-cost", 10, 20, True), ("goal/d2-rel-cost", 2, 6, True)])
def test_names(name, n, obs, cost) -> None:
    spec = envs.get_spec(name)
    env = spec.make()
    assert (env.observation_size, env.action_size) == (obs, n)
    assert spec.name == name and envs.get_spec(name) is spec
    assert not spec.terminates and spec.time_limit == 50
    assert (spec.state_reward is None) == cost  # a reward of the state alone, or not


@pytest.mark.parametrize("name", ["goal/d", "goal/d0", "goal/d3-cost-rel", "goal/x3",
                                  "goal/d1000"])
def test_bad_names(name) -> None:
    with pytest.raises(ValueError, match="goal"):
        envs.get_spec(name)


def test_the_target_is_drawn_every_episode_and_held_within_it() -> None:
    env = Goal(3, relation=True)
    starts = [np.asarray(env.reset(k).obs) for k in jax.random.split(jax.random.key(0), 4)]
    targets = np.stack([s[3:6] for s in starts])
    assert np.all(np.abs(targets) <= 1.0) and np.ptp(targets, 0).min() > 0.1
    state = env.reset(jax.random.key(1))
    g = np.asarray(state.obs)[3:6]
    for a in ([3.0, -0.5, 0.0], [0.2, 0.2, -1.0]):
        x0 = np.asarray(state.obs)
        state = env.step(state, jnp.asarray(a))
        x1 = np.asarray(state.obs)
        np.testing.assert_allclose(x1[:3], x0[:3] + SPEED * np.clip(a, -1, 1), atol=1e-6)
        np.testing.assert_array_equal(x1[3:6], g)  # the target stays put
        np.testing.assert_allclose(x1[6:], g - x1[:3], atol=1e-6)  # the relation
        np.testing.assert_allclose(state.reward, -np.linalg.norm(g - x1[:3]), rtol=1e-5)
        assert float(state.done) == 0.0


def test_the_action_cost_and_the_spec_reward() -> None:
    spec = envs.get_spec("goal/d2-cost")
    env = spec.make()
    state = env.reset(jax.random.key(3))
    a = jnp.asarray([0.5, -2.0])  # clipped to [0.5, -1]
    nxt = env.step(state, a)
    x1 = np.asarray(nxt.obs)
    want = -np.linalg.norm(x1[2:] - x1[:2]) - COST * (0.25 + 1.0)
    np.testing.assert_allclose(nxt.reward, want, rtol=1e-5)
    np.testing.assert_allclose(spec.transition_reward(state.obs, a, nxt.obs), want,
                               rtol=1e-5)
    batch = jax.jit(jax.vmap(env.step))(jax.vmap(env.reset)(jax.random.split(
        jax.random.key(4), 5)), jnp.zeros((5, 2)))
    assert batch.obs.shape == (5, 4) and batch.reward.shape == (5,)


@pytest.mark.parametrize("name", ["goal/d2", "goal/d10-rel-cost"])
def test_the_demonstrator_reaches_each_target(name) -> None:
    """It ends every episode at its target, far above random actions and a policy
    that never moves."""
    spec = envs.get_spec(name)
    n = spec.action_size
    expert = run_episodes(spec, spec.scripted_policy, 8, seed=0)
    rng = np.random.default_rng(0)
    rand = run_episodes(spec, lambda o: rng.uniform(-1, 1, (len(o), n)).astype(
        np.float32), 8, seed=0)
    still = run_episodes(spec, lambda o: np.zeros((len(o), n), np.float32), 8, seed=0)
    e, r, s = (float(np.mean(x.returns)) for x in (expert, rand, still))
    assert e > r + 0.5 * abs(r) and e > s + 0.5 * abs(s), (e, r, s)
    last = np.stack([o[-1] for o in expert.observations])  # every final observation
    np.testing.assert_allclose(last[:, :n], last[:, n: 2 * n], atol=1e-4)
