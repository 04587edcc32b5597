"""The environment ports: gymnasium parity, wrappers, jit/vmap, bad input."""

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs

gym_adapter = pytest.importorskip("envs.gymnasium_adapter")

N_STATES = 1000


def _pendulum_states(rng, n):
    # Uniform angles over several turns and speeds up to and past the +-8 clip, plus
    # speeds just inside it, so the post-step clip is exercised both ways.
    th = rng.uniform(-3 * np.pi, 3 * np.pi, n)
    thdot = np.concatenate(
        [rng.uniform(-8, 8, n - n // 4), rng.choice([-1, 1], n // 4) * rng.uniform(7.5, 8, n // 4)]
    )
    return np.c_[th, thdot]


def _cartpole_states(rng, n):
    x_lim, th_lim = 2.4, 12 * 2 * np.pi / 360
    bulk = rng.uniform([-2.6, -3, -0.25, -3], [2.6, 3, 0.25, 3], (n // 2, 4))
    # States within a step of the thresholds (|x| ~ 2.4, |theta| ~ 12 degrees).
    near = rng.uniform([-0.02, -1, -0.004, -1], [0.02, 1, 0.004, 1], (n - n // 2, 4))
    near[:, 0] += rng.choice([-1, 1], len(near)) * x_lim
    near[::2, 0] = rng.uniform(-2, 2, len(near[::2]))
    near[::2, 2] += rng.choice([-1, 1], len(near[::2])) * th_lim
    return np.concatenate([bulk, near])


def _gym_spec(name):
    """The spec of ``name``; skips the test when it has no gymnasium original."""
    spec = envs.get_spec(name)
    if spec.gym_id is None:
        pytest.skip(f"{name} has no gymnasium original")
    return spec


def _random_play(name, n_envs=16, steps=128, seed=0):
    """Transitions of random play in the port (time limit, random auto-reset), as numpy
    ``(pipeline_state, obs, action, next_obs, reward)`` ``[steps * n_envs, ...]``;
    ``next_obs`` is the observation the step reached (before any reset)."""
    spec = envs.get_spec(name)
    env = envs.make_training_env(name, n_envs)
    acts = spec.random_actions(np.random.default_rng(seed), steps * n_envs)
    acts = acts.reshape((steps, n_envs) + acts.shape[1:])

    def body(state, a):  # one batched step, recording the transition
        nxt = env.step(state, a)
        row = (state.pipeline_state, state.obs, a, nxt.info["final_obs"], nxt.reward)
        return nxt, row

    play = jax.jit(lambda s, a: jax.lax.scan(body, s, a)[1])
    out = play(env.reset(jax.random.key(seed)), jnp.asarray(acts))
    return tuple(np.asarray(x).reshape((steps * n_envs,) + x.shape[2:]) for x in out)


@pytest.mark.parametrize("name", envs.env_names())
def test_one_step_parity_over_the_state_grid(name):
    # Uniform states over the spec's physical ranges, the spec's random actions.
    spec = _gym_spec(name)
    if spec.grid_ranges is None:
        pytest.skip(f"{name} has no grid_ranges")
    env = envs.make(name)
    n_phys = env.reset(jax.random.key(0)).pipeline_state.shape[-1]
    assert len(spec.grid_ranges) == n_phys  # grid coordinates = pipeline_state layout
    rng = np.random.default_rng(0)
    lo, hi = np.asarray(spec.grid_ranges, np.float64).T
    states = rng.uniform(lo, hi, (N_STATES, n_phys))
    p = gym_adapter.step_parity(name, states, spec.random_actions(rng, N_STATES))
    assert p.obs_rel.max() < 1e-4, p.obs_rel.max()
    assert p.reward_rel.max() < 1e-4, p.reward_rel.max()
    assert p.terminated_equal.all()


@pytest.mark.parametrize("name", envs.env_names())
def test_resynced_random_play_parity_with_gymnasium(name):
    # Random play in the port from its resets, at least three episodes with the time
    # limit; before every step gymnasium gets the port's state (float64), so this
    # compares every step of real trajectories without drift.
    spec = _gym_spec(name)
    steps = 2 * spec.time_limit + 10
    p = gym_adapter.resynced_parity(name, seed=0, steps=steps)
    assert len(p.obs_rel) == steps
    assert p.obs_rel.max() < 1e-4, p.obs_rel.max()
    assert p.reward_rel.max() < 1e-4, p.reward_rel.max()
    assert p.terminated_equal.all(), np.nonzero(~p.terminated_equal)[0]


def test_pendulum_one_step_parity_past_the_clips():
    rng = np.random.default_rng(0)
    states = _pendulum_states(rng, N_STATES)
    actions = rng.uniform(-3, 3, (N_STATES, 1)).astype(np.float32)  # past the clip
    p = gym_adapter.step_parity("Pendulum-v1", states, actions)
    assert p.obs_rel.max() < 1e-5, p.obs_rel.max()
    assert p.reward_rel.max() < 1e-5, p.reward_rel.max()
    assert p.terminated_equal.all()


@pytest.mark.parametrize("name", ["CartPole-v1", "seals/CartPole-v0"])
def test_cartpole_one_step_parity_at_the_thresholds(name):
    rng = np.random.default_rng(0)
    states = _cartpole_states(rng, N_STATES)
    actions = rng.integers(0, 2, N_STATES).astype(np.int32)
    p = gym_adapter.step_parity(name, states, actions)
    assert p.obs_rel.max() < 1e-5, p.obs_rel.max()
    assert p.reward_rel.max() < 1e-5, p.reward_rel.max()
    assert p.terminated_equal.all()
    if name == "CartPole-v1":
        # The sample really straddles the thresholds.
        assert 0.1 < p.gym_terminated.mean() < 0.9


def test_acrobot_one_step_parity_wrap_bound_and_goal():
    # Angles over several turns (gymnasium's wrap loops more than once), velocities up
    # to the bounds (bound clips after the RK4 step). float32 RK4 at the largest
    # velocities: relative errors up to ~5e-5 (4.4e-5 measured over the grid); past the
    # bounds up to ~3e-4 (see the float64 test below for exactness).
    rng = np.random.default_rng(0)
    vel = np.array([4 * np.pi, 9 * np.pi])
    states = np.c_[
        rng.uniform(-3 * np.pi, 3 * np.pi, (N_STATES, 2)),
        rng.uniform(-vel, vel, (N_STATES, 2)),
    ]
    actions = rng.integers(0, 3, N_STATES).astype(np.int32)
    p = gym_adapter.step_parity("Acrobot-v1", states, actions)
    assert p.obs_rel.max() < 1e-4, p.obs_rel.max()
    assert p.reward_rel.max() < 1e-5, p.reward_rel.max()
    assert p.terminated_equal.all()
    assert 0.1 < p.gym_terminated.mean() < 0.9  # the goal height is straddled
    assert np.any(np.isclose(np.abs(p.gym_obs[:, 4:]), vel, rtol=1e-6))  # bound hit


@pytest.mark.parametrize("book_or_nips", ["book", "nips"])
@pytest.mark.usefixtures("x64")
def test_acrobot_dynamics_in_float64_equal_gymnasium(book_or_nips):
    # In float64 the port's _dynamics is gymnasium's step to rounding (measured: 0.0):
    # the float32 differences above are precision, not a formula. Angles over several
    # turns and velocities past the bounds.
    import gymnasium as gym

    from envs import acrobot

    params = acrobot.AcrobotParams(book_or_nips=book_or_nips)
    gym_env = gym.make("Acrobot-v1", disable_env_checker=True)
    gym_env.reset(seed=0)
    gym_env.unwrapped.book_or_nips = book_or_nips
    rng = np.random.default_rng(2)
    vel = np.array([4 * np.pi, 9 * np.pi])
    states = np.c_[
        rng.uniform(-3 * np.pi, 3 * np.pi, (200, 2)),
        rng.uniform(-1.2 * vel, 1.2 * vel, (200, 2)),
    ]
    actions = rng.integers(0, 3, 200)
    want = []
    for s, a in zip(states, actions):
        gym_env.unwrapped.state = s.copy()
        gym_env.step(int(a))
        want.append(gym_env.unwrapped.state)
    dyn = jax.jit(jax.vmap(lambda s, a: acrobot._dynamics(params, s, a)))
    got = np.asarray(dyn(jnp.asarray(states), jnp.asarray(actions, jnp.int32)))
    assert got.dtype == np.float64
    np.testing.assert_allclose(got, np.asarray(want), rtol=1e-12, atol=1e-12)


def test_fixed_horizon_reward_rule_matches_cartpole_physics():
    # seals/CartPole-v0 = CartPole-v1 physics; reward 1 iff v1 would not terminate.
    rng = np.random.default_rng(1)
    states = _cartpole_states(rng, N_STATES)
    actions = rng.integers(0, 2, N_STATES).astype(np.int32)
    v1 = gym_adapter.step_parity("CartPole-v1", states, actions)
    env = envs.make("seals/CartPole-v0")
    s0 = env.reset(jax.random.key(0))
    out = jax.vmap(lambda s, a: env.step(s0.replace(pipeline_state=s), a))(
        jnp.asarray(states, jnp.float32), jnp.asarray(actions)
    )
    np.testing.assert_allclose(out.obs, v1.gym_obs, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(np.asarray(out.reward), np.where(v1.gym_terminated, 0.0, 1.0))
    assert not np.asarray(out.done).any()


@pytest.mark.parametrize("name", envs.env_names())
def test_episodes_track_gymnasium_until_float32_drift(name):
    # Synchronised once at the start, then each integrates alone (float32 vs float64).
    # Measured: Pendulum stays within 1e-4 for all 200 steps; CartPole (random actions)
    # until it falls or for 70+ steps; Acrobot (random play stays low) all 200 steps.
    _gym_spec(name)
    runs = [gym_adapter.episode_parity(name, seed, 200) for seed in range(3)]
    within, lengths = [w for w, _ in runs], [len(d) for _, d in runs]
    for w, n in zip(within, lengths):
        assert w >= min(n, 50), (within, lengths)


@pytest.mark.parametrize("name", envs.env_names())
def test_vmap_equals_single_steps(name):
    env = envs.make(name)
    n = 1024
    keys = jax.random.split(jax.random.key(3), n)
    states = jax.vmap(env.reset)(keys)
    rng = np.random.default_rng(4)
    actions = jnp.asarray(envs.get_spec(name).random_actions(rng, n))
    batched = jax.jit(jax.vmap(env.step))(states, actions)
    step = jax.jit(env.step)
    for i in range(0, n, 97):
        single = step(jax.tree.map(lambda x, i=i: x[i], states), actions[i])
        np.testing.assert_array_equal(batched.obs[i], single.obs)
        np.testing.assert_array_equal(batched.reward[i], single.reward)
        np.testing.assert_array_equal(batched.done[i], single.done)


@pytest.mark.parametrize("name", envs.env_names())
def test_spec_agrees_with_the_port(name):
    # The spec's rewards, coordinate maps, grid and scripted controller against the
    # port itself, on transitions of random play.
    spec, env = envs.get_spec(name), envs.make(name)
    assert spec.time_limit == getattr(env, "max_episode_steps", spec.time_limit)
    phys, obs, act, next_obs, reward = _random_play(name)
    assert obs.shape[1:] == (env.observation_size,) and obs.dtype == np.float32
    assert phys.dtype == np.float32
    if spec.transition_reward is not None:
        r = np.asarray(spec.transition_reward(obs, act, next_obs))
        np.testing.assert_allclose(r, reward, rtol=1e-4, atol=1e-4)
    if spec.state_reward is not None:
        assert np.asarray(spec.state_reward(obs)).shape == reward.shape
    np.testing.assert_allclose(spec.phys_to_obs(phys), obs, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(
        spec.phys_to_obs(spec.obs_to_phys(obs)), obs, rtol=1e-5, atol=1e-5
    )
    if spec.grid_ranges is not None:
        grid = spec.obs_grid(3)
        assert grid.shape == (3 ** len(spec.grid_ranges), env.observation_size)
    if spec.scripted_policy is not None:
        a = np.asarray(spec.scripted_policy(obs[:8]))
        s0 = env.reset(jax.random.key(0))
        assert a.shape == act[:8].shape and a.dtype.kind == act.dtype.kind
        if env.discrete_actions:
            assert a.min() >= 0 and a.max() < env.action_size
        jax.jit(jax.vmap(env.step, (None, 0))).lower(s0, jnp.asarray(a))  # accepted


@pytest.mark.parametrize("name", envs.env_names())
def test_wrong_action_shape_or_dtype_raises_at_trace_time(name):
    env = envs.make(name)
    state = env.reset(jax.random.key(0))
    a = np.asarray(envs.get_spec(name).random_actions(np.random.default_rng(0), 1)[0])
    with pytest.raises(ValueError, match="shape"):
        jax.jit(env.step).lower(state, jnp.asarray(np.stack([a, a])))
    wrong = a.astype(np.float32) if env.discrete_actions else a.astype(np.int32)
    with pytest.raises(TypeError, match="dtype"):
        jax.jit(env.step).lower(state, jnp.asarray(wrong))


def test_time_limit_and_random_auto_reset():
    env = envs.make_training_env("Pendulum-v1", batch_size=8)
    state = env.reset(jax.random.key(0))
    first = state.pipeline_state
    step = jax.jit(env.step)
    a = jnp.zeros((8, 1))
    for t in range(200):
        prev = state.obs
        state = step(state, a)
    # Step 200 truncates (not terminates) every env, and each restarts from a new state.
    np.testing.assert_array_equal(state.info["truncation"], np.ones(8))
    np.testing.assert_array_equal(state.done, np.ones(8))
    assert not np.allclose(state.pipeline_state, first)
    assert np.all(np.abs(state.pipeline_state[:, 1]) <= 1.0)  # fresh reset: |thdot| <= 1
    np.testing.assert_array_equal(state.info["final_obs"].shape, prev.shape)
    state = step(state, a)
    np.testing.assert_array_equal(state.info["steps"], np.ones(8))


def test_cartpole_terminates_and_resets():
    env = envs.make("CartPole-v1", episode_length=500, batch_size=4, auto_reset=True)
    state = env.reset(jax.random.key(1))
    step = jax.jit(env.step)
    dones = []
    for _ in range(40):  # always push right: falls in ~10 steps
        state = step(state, jnp.ones((4,), jnp.int32))
        dones.append(np.asarray(state.done))
        assert np.all(np.abs(state.obs[:, 2]) < 0.3)
    assert np.stack(dones).sum() >= 4
    assert not np.asarray(state.info["truncation"]).any()


def test_brax_first_state_reset_is_available():
    env = envs.make("CartPole-v1", episode_length=500, batch_size=2, auto_reset=True, reset="first")
    state = env.reset(jax.random.key(1))
    first = np.asarray(state.obs)
    for _ in range(40):
        state = env.step(state, jnp.ones((2,), jnp.int32))
        if np.asarray(state.done).all():
            np.testing.assert_array_equal(state.obs, first)


def test_registered_with_brax():
    from brax import envs as brax_envs

    for name in envs.env_names():
        env = brax_envs.get_environment(name)
        assert env.observation_size == envs.make(name).observation_size
        obs = env.reset(jax.random.key(0)).obs
        assert obs.shape == (env.observation_size,), name


def test_unknown_env_lists_known():
    known = ", ".join(envs.env_names())
    pattern = (f"known environments: {re.escape(known)}, brax's as brax/<name>"
               r".*, reach/d<d>\[-r<r>\], goal/d<n>\[-rel\]\[-cost\] and the held-out "
               "tasks random/<seed>")
    with pytest.raises(ValueError, match=pattern):
        envs.make("NoSuchEnv-v0")


@pytest.mark.parametrize(
    "name,action,err,msg",
    [
        ("Pendulum-v1", jnp.zeros(()), ValueError, r"shape \(1,\)"),
        ("Pendulum-v1", jnp.zeros((2,)), ValueError, r"shape \(1,\)"),
        ("Pendulum-v1", jnp.zeros((1,), jnp.int32), TypeError, "float"),
        ("CartPole-v1", jnp.zeros((1,), jnp.int32), ValueError, r"shape \(\)"),
        ("CartPole-v1", jnp.zeros(()), TypeError, "integer"),
    ],
)
def test_bad_actions_raise_at_trace_time(name, action, err, msg):
    env = envs.make(name)
    state = env.reset(jax.random.key(0))
    with pytest.raises(err, match=msg):
        jax.jit(env.step).lower(state, action)


def test_policy_evaluation_in_gymnasium():
    # Always-left CartPole falls in ~10 steps; in seals it keeps stepping to 500 but earns
    # only while upright. Pendulum with zero torque earns a negative return.
    left = lambda obs: np.zeros(len(obs), np.int32)  # noqa: E731
    r = gym_adapter.evaluate_policy("CartPole-v1", left, episodes=4)
    assert np.all((r > 5) & (r < 20))
    ep = gym_adapter.run_episodes("seals/CartPole-v0", left, episodes=2)
    assert all(len(a) == 500 for a in ep.actions) and np.all(ep.returns < 20)
    ep = gym_adapter.run_episodes(
        "Pendulum-v1", lambda o: np.zeros((len(o), 1), np.float32), 3, max_steps=50
    )
    assert all(o.shape == (51, 3) for o in ep.observations)
    assert all(t[-1] and not t[:-1].any() for t in ep.truncations)
    assert np.all(ep.returns < 0)


def test_recorded_episodes_start_at_the_reset_observation():
    # Each recorded episode starts where gymnasium's reset put it (a regression: the
    # first observation was a view into the batch buffer and ended up the last one).
    import gymnasium as gym

    left = lambda obs: np.zeros(len(obs), np.int32)  # noqa: E731
    ep = gym_adapter.run_episodes("CartPole-v1", left, episodes=3, seed=7)
    for i, o in enumerate(ep.observations):
        first = gym.make("CartPole-v1").reset(seed=7 + i)[0]
        np.testing.assert_array_equal(o[0], first)
        assert not np.array_equal(o[0], o[-1])


@pytest.mark.parametrize("n_done", [0, 1, 3, 4, 5, 64])
def test_random_reset_gives_each_done_env_its_own_fresh_state(n_done):
    # 64 envs: up to 4 (= 64 // 16) done envs take the small draw, more the full one.
    env = envs.make("CartPole-v1", episode_length=500, batch_size=64, auto_reset=True)
    state = env.reset(jax.random.key(0))
    done = np.zeros(64, np.float32)
    done[np.random.default_rng(n_done).permutation(64)[:n_done]] = 1
    # Envs to finish this step start out of bounds (x = 3); the rest at 0.07 everywhere.
    phys = np.full((64, 4), 0.07, np.float32)
    phys[done > 0, 0] = 3.0
    state = state.replace(pipeline_state=jnp.asarray(phys), obs=jnp.asarray(phys))
    out = jax.jit(env.step)(state, jnp.zeros(64, jnp.int32))
    reset = np.asarray(out.obs)[done > 0]
    assert np.all(np.abs(reset) <= 0.05)
    assert len(np.unique(reset[:, 0])) == n_done
    assert np.all(np.abs(np.asarray(out.obs)[done == 0]) > 0.05)  # stepped, not reset


def test_vmapped_ppo_does_not_hang():
    # This program deadlocked XLA:CPU (all workers parked on a futex) until
    # envs._process turned off the concurrency-optimised scheduler. Run it in a child
    # process with a timeout so a regression fails instead of hanging the suite.
    import subprocess
    import sys

    code = (
        "import jax, jaxirl\n"
        "from jaxirl import ppo\n"
        "cfg = ppo.default_config('CartPole-v1', num_updates=5)\n"
        "init, train = ppo.make_ppo('CartPole-v1', cfg)\n"
        "keys = jax.random.split(jax.random.key(0), 2)\n"
        "f = jax.jit(jax.vmap(lambda k: train(init(k), None)[1]['episode_return']))\n"
        "print(f(keys).block_until_ready().shape)\n"
    )
    env = {k: v for k, v in __import__("os").environ.items() if k != "XLA_FLAGS"}
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env
    )
    assert proc.returncode == 0, proc.stderr[-1000:]
    assert "(2, 5)" in proc.stdout


@pytest.mark.parametrize("name,still", [
    ("Pendulum-v1", np.zeros((3, 1), np.float32)),  # torque 0 lies within [-2, 2]
    ("MountainCarContinuous-v0", np.zeros((3, 1), np.float32)),
    ("Acrobot-v1", np.full(3, 1, np.int32)),  # torque 0 of {-1, 0, +1}
    ("MountainCar-v0", np.full(3, 1, np.int32)),  # no push
    ("seals/MountainCar-v0", np.full(3, 1, np.int32)),
    ("CartPole-v1", None),  # left or right: no action does nothing
    ("seals/CartPole-v0", None),
])
def test_the_still_policy_plays_the_action_that_does_nothing(name, still):
    got = envs.get_spec(name).still_actions(3)
    if still is None:
        assert got is None
    else:
        np.testing.assert_array_equal(got, still)
        assert got.dtype == still.dtype


def test_no_still_action_where_the_bounds_exclude_zero():
    import dataclasses

    spec = dataclasses.replace(envs.get_spec("Pendulum-v1"), action_bounds=(0.5, 2.0))
    assert spec.still_actions(2) is None


def test_the_still_policy_of_mountain_car_never_reaches_the_goal():
    from jaxirl import scoring
    from jaxirl.run_config import RunConfig

    cfg = RunConfig(env="MountainCar-v0")
    # -1 a step for all 200 steps: no push never climbs out of the valley
    np.testing.assert_array_equal(scoring.still_policy_returns(cfg, 3), -200.0)
    assert scoring.still_policy_returns(RunConfig(env="CartPole-v1"), 3) is None
