"""Tests of envs/random_tasks.py: the held-out family ``random/<seed>``."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs.episodes import evaluate_policy
from envs.random_tasks import DYNAMICS, MAX_OBS, RandomTask, demonstrator, draw

EPISODES = 8
BENCHMARK_SEEDS = list(range(24))  # the held-out benchmark's tasks


def test_a_discrete_pendulums_goal_can_be_held():
    # One unit push a step in all: the steady push holding the goal takes fits in it
    # (random/12 drew stiffness 0.91 and a goal needing 1.82 pushes a step before the
    # generator capped it).
    from envs.random_tasks import HOLD_SHARE

    for s in range(200):
        t = draw(s)
        if t.discrete and t.dynamics == "pendulum":
            hold = t.stiffness * np.abs(np.sin(np.pi * t.goal)).sum()
            assert hold <= HOLD_SHARE + 1e-9, (s, hold)


def _mean_return(spec, policy, seed: int = 0) -> float:
    return float(np.mean(evaluate_policy(spec, policy, EPISODES, seed)))


@pytest.mark.parametrize("seed", BENCHMARK_SEEDS)
def test_every_benchmark_task_is_valid(seed) -> None:
    """The demonstrator beats uniform random actions by a margin and the still policy;
    the sizes are those the task's draws say."""
    task = draw(seed)
    spec = envs.get_spec(f"random/{seed}")
    env = spec.make()
    d = task.describe()["obs_dim"]
    assert 2 <= d <= MAX_OBS
    assert env.observation_size == spec.observation_size == d
    assert env.reset(jax.random.key(0)).obs.shape == (d,)
    assert spec.discrete == task.discrete
    assert env.action_size == spec.action_size == (2 * task.n + 1 if task.discrete
                                                   else task.n)
    assert spec.time_limit == task.horizon and spec.terminates == task.terminates

    rng = np.random.default_rng(seed)
    demo = _mean_return(spec, spec.scripted_policy)
    rand = _mean_return(spec, lambda obs: spec.random_actions(rng, len(obs)))
    assert demo - rand > 0.25 * abs(rand), (demo, rand)
    assert spec.still_actions(1) is not None  # discrete: noop 0; continuous: zeros
    still = _mean_return(spec, lambda obs: spec.still_actions(len(obs)))
    assert demo > still, (demo, still)


def test_the_generator_is_deterministic_in_its_seed() -> None:
    for s in (0, 3, 12, 117):
        a, b = draw(s), draw(s)
        assert a.describe() == b.describe()
        for field in ("goal", "rotation", "rates"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
        assert (a.speed, a.damping, a.stiffness, a.gains) == (
            b.speed, b.damping, b.stiffness, b.gains)
    a, b = draw(0), draw(1)
    assert {k: v for k, v in a.describe().items() if k != "seed"} != {
        k: v for k, v in b.describe().items() if k != "seed"}
    assert a.goal.shape != b.goal.shape or not np.allclose(a.goal, b.goal)
    spec = envs.get_spec("random/3")
    assert envs.get_spec("random/3") is spec  # one spec a member: programs shared
    assert envs.get_spec("random/03") is spec
    assert spec.name == "random/3"


def test_the_family_is_broad() -> None:
    """Over 200 seeds, every kind of draw the module documents occurs."""
    tasks = [draw(s) for s in range(200)]
    ds = [t.describe() for t in tasks]
    json.dumps(ds)  # the benchmark's record is JSON
    assert {d["dynamics"] for d in ds} == set(DYNAMICS)
    for key in ("discrete", "terminates", "rotated"):
        assert {d[key] for d in ds} == {True, False}, key
    assert {d["action_cost"] > 0 for d in ds} == {True, False}
    assert {d["distractors"] > 0 for d in ds} == {True, False}
    dims = [d["obs_dim"] for d in ds]
    assert min(dims) <= 4 and max(dims) >= 30
    assert all(2 <= x <= MAX_OBS for x in dims)
    for t in tasks:  # the draws are those the docstring promises
        assert t.rotation.shape == (t.physical, t.physical)
        np.testing.assert_allclose(t.rotation @ t.rotation.T, np.eye(t.physical),
                                   atol=1e-10)
        assert t.goal.shape == (t.n,) and np.all(np.abs(t.goal) <= 0.8)
        assert t.rates.shape == (t.distractors // 2,)
        assert not t.discrete or t.n <= 4
        assert t.horizon >= 50


def _random_action(task, rng):
    if task.discrete:
        return jnp.asarray(rng.integers(0, 2 * task.n + 1), jnp.int32)
    return jnp.asarray(rng.uniform(-1.5, 1.5, task.n), jnp.float32)  # some clipped


# continuous (rotated, cost), continuous (no cost), discrete (cost), discrete
# (rotated, no cost), integrator with distractors
@pytest.mark.parametrize("seed", [3, 23, 12, 17, 9, 6])
def test_the_specs_rewards_are_the_envs(seed) -> None:
    task = draw(seed)
    spec = envs.get_spec(f"random/{seed}")
    env = spec.make()
    rng = np.random.default_rng(seed)
    state = env.reset(jax.random.key(seed))
    for _ in range(6):
        action = _random_action(task, rng)
        nxt = env.step(state, action)
        np.testing.assert_allclose(
            spec.transition_reward(state.obs, action, nxt.obs), nxt.reward,
            rtol=1e-5, atol=1e-5)
        if spec.state_reward is not None:
            np.testing.assert_allclose(spec.state_reward(nxt.obs), nxt.reward,
                                       rtol=1e-5, atol=1e-5)
        state = nxt
    # batched, as the reward models call it
    obs = jnp.stack([env.reset(jax.random.key(i)).obs for i in range(3)])
    acts = jnp.stack([_random_action(task, rng) for _ in range(3)])
    assert spec.transition_reward(obs, acts, obs).shape == (3,)


def test_state_reward_exactly_where_there_is_no_action_cost() -> None:
    for s in range(40):
        spec, task = envs.get_spec(f"random/{s}"), draw(s)
        assert (spec.state_reward is None) == (task.action_cost > 0), s


def _distance(task, state) -> float:
    return float(np.linalg.norm(np.asarray(state.pipeline_state)[: task.n] - task.goal))


# integrator (continuous), pendulum (continuous, rotated), pendulum (discrete)
@pytest.mark.parametrize("seed", [9, 23, 13])
def test_a_terminating_episode_ends_at_the_goal(seed) -> None:
    task = draw(seed)
    assert task.terminates
    env, policy = RandomTask(task), demonstrator(task)
    step = jax.jit(env.step)
    state = env.reset(jax.random.key(5))
    for t in range(task.horizon):
        state = step(state, jnp.asarray(policy(np.asarray(state.obs)[None])[0]))
        if _distance(task, state) < task.radius:
            assert float(state.done) == 1.0
            break
        assert float(state.done) == 0.0, t
    else:
        pytest.fail(f"the demonstrator of random/{seed} never reached the goal")


@pytest.mark.parametrize("seed", [1, 11])  # pendulum (continuous), double (discrete)
def test_a_fixed_horizon_episode_never_ends(seed) -> None:
    task = draw(seed)
    assert not task.terminates
    env, policy = RandomTask(task), demonstrator(task)
    step = jax.jit(env.step)
    state, closest = env.reset(jax.random.key(5)), np.inf
    for _ in range(task.horizon):
        state = step(state, jnp.asarray(policy(np.asarray(state.obs)[None])[0]))
        closest = min(closest, _distance(task, state))
        assert float(state.done) == 0.0
    assert closest < task.radius  # it did reach the goal, and the episode went on


@pytest.mark.parametrize("name", ["random/x", "random/", "random/-1", "random/1.5",
                                  "random/3x"])
def test_bad_names(name) -> None:
    with pytest.raises(ValueError, match="random"):
        envs.get_spec(name)


@pytest.mark.parametrize("seed", [3, 12])  # continuous, discrete
def test_jit_and_vmap(seed) -> None:
    task = draw(seed)
    env = RandomTask(task)
    rng = np.random.default_rng(0)
    state = env.reset(jax.random.key(1))
    action = _random_action(task, rng)
    eager, jitted = env.step(state, action), jax.jit(env.step)(state, action)
    for a, b in zip(jax.tree_util.tree_leaves(eager), jax.tree_util.tree_leaves(jitted),
                    strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
    keys = jax.random.split(jax.random.key(2), 4)
    batch = jax.vmap(env.reset)(keys)
    assert batch.obs.shape == (4, task.physical)
    assert batch.reward.shape == batch.done.shape == (4,)
    assert len({tuple(np.asarray(o).round(6)) for o in batch.obs}) == 4
    np.testing.assert_allclose(batch.obs[2], env.reset(keys[2]).obs, rtol=1e-6,
                               atol=1e-6)
    actions = jnp.stack([_random_action(task, rng) for _ in range(4)])
    stepped = jax.jit(jax.vmap(env.step))(batch, actions)
    assert stepped.obs.shape == (4, task.physical)


def test_a_terminating_tasks_demonstrator_reaches_the_goal() -> None:
    # A terminating task is a reaching task: its demonstrator ends most episodes at
    # the goal within the horizon (else the task measures nothing the reward carries).
    from envs.episodes import run_episodes

    for seed in BENCHMARK_SEEDS:
        if not draw(seed).terminates:
            continue
        spec = envs.get_spec(f"random/{seed}")
        eps = run_episodes(spec, spec.scripted_policy, 16, 1)
        reached = sum(bool(np.any(t)) for t in eps.terminations)
        assert reached >= 12, (seed, reached)
