"""MountainCar-v0, MountainCarContinuous-v0 and seals/MountainCar-v0 against gymnasium.

Parity copies the port's float32 state into ``env.unwrapped.state`` (float64) before
every step and compares one step of each; seals/MountainCar-v0 is compared with
``FixedHorizonMountainCar`` (tests/test_seals.py compares both with seals itself).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs import mountain_car
from envs.gymnasium_adapter import make_gymnasium, run_episodes

NAMES = ("MountainCar-v0", "MountainCarContinuous-v0", "seals/MountainCar-v0")
ATOL = 1e-4


def _gym_step(gym_env, state, action):
    """One gymnasium step from ``state`` (the port's float32 layout)."""
    gym_env.unwrapped.state = np.asarray(state, np.float64)
    action = np.asarray(action)
    action = action.astype(np.float32).reshape(1) if action.ndim else int(action)
    obs, reward, terminated, _, _ = gym_env.step(action)
    return np.asarray(obs, np.float64), float(reward), bool(terminated)


def _assert_step_equal(port, gym_out, where):
    obs, reward, terminated = gym_out
    np.testing.assert_allclose(np.asarray(port.obs, np.float64), obs, atol=ATOL,
                               err_msg=where)
    assert abs(float(port.reward) - reward) <= ATOL * max(1.0, abs(reward)), where
    assert bool(port.done) == terminated, where


def _play_action(spec, rng, obs):
    """Mostly the scripted controller (so the goal and the far swings are reached),
    a random action otherwise."""
    if rng.random() < 0.3:
        return spec.random_actions(rng, 1)[0]
    return np.asarray(spec.scripted_policy(np.asarray(obs)[None]))[0]


@pytest.mark.parametrize("name", NAMES)
def test_resynced_play_parity_with_gymnasium(name):
    # Six episodes from the port's resets, resynchronised at every step; the
    # fixed-horizon variant plays on past the goal, through its absorbing state.
    spec, env = envs.get_spec(name), envs.make(name)
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    gym_env = make_gymnasium(name)
    gym_env.reset(seed=0)
    rng = np.random.default_rng(0)
    reached = 0
    for episode in range(6):
        state = reset(jax.random.key(episode))
        for t in range(spec.time_limit):
            a = _play_action(spec, rng, state.obs)
            gym_out = _gym_step(gym_env, state.pipeline_state, a)
            state = step(state, jnp.asarray(a))
            assert state.pipeline_state.dtype == jnp.float32
            _assert_step_equal(state, gym_out, f"{name} episode {episode} step {t}")
            if bool(state.done):
                break
        reached += bool(mountain_car.at_goal(env.params, state.pipeline_state))
    gym_env.close()
    assert reached >= 3  # the goal was part of what was compared


# Left wall (inelastic: at -1.2 with v < 0 the velocity is 0), the goals (0.5 / 0.45,
# v >= 0: the seals goal absorbs), the bounds, the valley floor at -pi/6.
_STATES = np.array(
    [
        [-1.2, 0.0], [-1.2, -0.07], [-1.19, -0.015], [-1.18, -0.07], [-1.2, 0.01],
        [-1.15, -0.03], [0.49, 0.01], [0.495, 0.0049], [0.5, 0.0], [0.5, -0.001],
        [0.52, 0.03], [0.45, 0.0], [0.449, 0.001], [0.44, 0.02], [0.45, -0.002],
        [0.6, 0.07], [0.59, 0.07], [-np.pi / 6, 0.0], [0.0, 0.07], [0.0, -0.07],
    ],
    np.float32,
)


@pytest.mark.parametrize("name", NAMES)
def test_one_step_parity_at_the_wall_and_the_goals(name):
    env = envs.make(name)
    if env.discrete_actions:
        actions = np.array([0, 1, 2], np.int32)
    else:  # past the clip too: the action cost uses the unclipped action
        actions = np.array([[-2.0], [-1.0], [-0.3], [0.0], [0.5], [1.0], [1.7]],
                           np.float32)
    states = np.repeat(_STATES, len(actions), 0)
    acts = np.tile(actions, (len(_STATES),) + (1,) * (actions.ndim - 1))
    s0 = env.reset(jax.random.key(0))
    port = jax.jit(jax.vmap(lambda s, a: env.step(s0.replace(pipeline_state=s), a)))(
        jnp.asarray(states), jnp.asarray(acts)
    )
    gym_env = make_gymnasium(name)
    gym_env.reset(seed=0)
    rows = [jax.tree.map(lambda x, i=i: x[i], port) for i in range(len(states))]
    for row, s, a in zip(rows, states, acts):
        _assert_step_equal(row, _gym_step(gym_env, s, a), f"{name} from {s} action {a}")
    gym_env.close()
    obs = np.asarray(port.obs)
    wall = (states[:, 0] == np.float32(-1.2)) & (states[:, 1] < 0)
    np.testing.assert_array_equal(obs[wall, 1], 0.0)  # the inelastic wall was hit


def _seals_episodes(name, n=20, seed=100):
    return run_episodes(name, envs.get_spec(name).scripted_policy, n, seed=seed)


def test_seals_absorbs_at_the_goal_in_gymnasium_and_the_port():
    # seals' AbsorbAfterDoneWrapper: -1 per step up to and including the step that
    # reaches the goal, then the goal observation repeats, reward 0, never terminated,
    # truncated at step 200 only. Same starts (seeds) as MountainCar-v0: same return.
    seals = _seals_episodes("seals/MountainCar-v0")
    v0 = _seals_episodes("MountainCar-v0")
    for i in range(len(seals.rewards)):
        r, o = seals.rewards[i], seals.observations[i]
        assert len(r) == 200 and not seals.terminations[i].any()
        assert seals.truncations[i][-1] and not seals.truncations[i][:-1].any()
        t_goal = len(v0.rewards[i])  # v0 terminates on the step that reaches the goal
        assert v0.terminations[i][-1] and t_goal < 200
        np.testing.assert_array_equal(r[:t_goal], -1.0)
        np.testing.assert_array_equal(r[t_goal:], 0.0)
        np.testing.assert_array_equal(o[t_goal:] - o[t_goal], 0.0)
        np.testing.assert_array_equal(o[: t_goal + 1], v0.observations[i])
    np.testing.assert_array_equal(seals.returns, v0.returns)

    # The port: the same, from its own resets.
    env = envs.make("seals/MountainCar-v0", batch_size=16)

    def body(state, _):  # one batched step of energy_policy's rule
        p, v = state.obs[:, 0], state.obs[:, 1]
        a = jnp.where((v > 0) | ((v == 0) & (p < -0.48)), 2, 0).astype(jnp.int32)
        nxt = env.step(state, a)
        return nxt, (state.obs, nxt.obs, nxt.reward, nxt.done)

    play = jax.jit(lambda key: jax.lax.scan(body, env.reset(key), None, 200)[1])
    obs, next_obs, reward, done = map(np.asarray, play(jax.random.key(0)))
    goal = np.asarray(mountain_car.at_goal(mountain_car.MountainCarParams(), next_obs))
    assert goal[-1].all() and not done.any()
    first = goal.argmax(0)  # [16] the step that reaches the goal
    t = np.arange(200)[:, None]
    np.testing.assert_array_equal(reward, np.where(t <= first, -1.0, 0.0))
    np.testing.assert_array_equal(goal, t >= first)  # the goal is never left
    after = t > first
    np.testing.assert_array_equal(next_obs[after], obs[after])  # frozen


@pytest.mark.parametrize("name", NAMES)
def test_training_env_scans_under_jit_and_truncates_at_the_time_limit(name):
    spec = envs.get_spec(name)
    env = envs.make_training_env(name, 8)
    steps = max(300, spec.time_limit + 50)
    continuous = not env.discrete_actions

    def body(state, key):  # one batched random step
        if continuous:
            a = jax.random.uniform(key, (8, 1), minval=-1.0, maxval=1.0)
        else:
            a = jax.random.randint(key, (8,), 0, 3)
        nxt = env.step(state, a)
        return nxt, (nxt.obs, nxt.done, nxt.info["truncation"])

    @jax.jit
    def run(key):
        k_reset, k_steps = jax.random.split(key)
        keys = jax.random.split(k_steps, steps)
        return jax.lax.scan(body, env.reset(k_reset), keys)[1]

    obs, done, trunc = map(np.asarray, run(jax.random.key(0)))
    assert obs.shape == (steps, 8, 2) and np.isfinite(obs).all()
    assert (obs[..., 0] >= -1.2 - 1e-6).all() and (obs[..., 0] <= 0.6 + 1e-6).all()
    assert (np.abs(obs[..., 1]) <= 0.07 + 1e-7).all()
    assert trunc.any() and (done[trunc > 0] > 0).all()
    for i in range(8):
        ends = np.nonzero(done[:, i])[0]
        lengths = np.diff(np.concatenate([[-1], ends]))
        assert (lengths <= spec.time_limit).all()
        # Truncated exactly when an episode reaches the time limit unterminated.
        np.testing.assert_array_equal(trunc[ends, i] > 0, lengths == spec.time_limit)
    if name.startswith("seals"):  # never terminated: every episode is 200 steps
        np.testing.assert_array_equal(np.nonzero(done[:, 0])[0], [199])


def _uniform_transitions(name, n=4096):
    """Random actions from states uniform over the state space (goals included)."""
    spec, env = envs.get_spec(name), envs.make(name)
    rng = np.random.default_rng(1)
    lo, hi = np.asarray(spec.grid_ranges, np.float32).T
    states = rng.uniform(lo, hi, (n, 2)).astype(np.float32)
    actions = spec.random_actions(rng, n)
    s0 = env.reset(jax.random.key(0))
    nxt = jax.jit(jax.vmap(lambda s, a: env.step(s0.replace(pipeline_state=s), a)))(
        jnp.asarray(states), jnp.asarray(actions)
    )
    return states, actions, np.asarray(nxt.obs), np.asarray(nxt.reward), nxt.done


@pytest.mark.parametrize("name", NAMES)
def test_spec_rewards_equal_the_env_reward(name):
    spec = envs.get_spec(name)
    obs, actions, next_obs, reward, done = _uniform_transitions(name)
    done = np.asarray(done) > 0
    r = np.asarray(jax.jit(spec.transition_reward)(obs, actions, next_obs))
    np.testing.assert_allclose(r, reward, rtol=1e-5, atol=1e-5)
    state_r = np.asarray(spec.state_reward(next_obs))
    if name == "MountainCar-v0":
        assert done.any()
        np.testing.assert_array_equal(state_r, np.where(done, 0.0, -1.0))
    elif name == "MountainCarContinuous-v0":
        assert done.any()
        np.testing.assert_array_equal(state_r, np.where(done, 100.0, 0.0))
    else:  # seals pays the state-only reward of the state a step leaves
        assert (reward == 0).any() and not done.any()
        np.testing.assert_array_equal(np.asarray(spec.state_reward(obs)), reward)


@pytest.mark.parametrize(
    "name, threshold",
    [("MountainCar-v0", -120.0), ("MountainCarContinuous-v0", 90.0),
     ("seals/MountainCar-v0", -120.0)],
)
def test_scripted_policy_reaches_the_goal_in_gymnasium(name, threshold):
    spec = envs.get_spec(name)
    eps = run_episodes(name, spec.scripted_policy, 100, seed=100_000)
    assert eps.returns.mean() >= threshold, eps.returns.mean()
    if spec.gym_wrapper is None:  # every episode ends at the goal
        assert all(t[-1] for t in eps.terminations)
    else:
        assert all((r == 0).any() for r in eps.rewards)  # absorbed at the goal


def test_bad_actions_raise():
    s = envs.make("MountainCar-v0").reset(jax.random.key(0))
    with pytest.raises(TypeError, match="integer"):
        envs.make("MountainCar-v0").step(s, jnp.float32(1.0))
    with pytest.raises(ValueError, match="shape"):
        envs.make("seals/MountainCar-v0").step(s, jnp.zeros((1,), jnp.int32))
    with pytest.raises(ValueError, match=r"shape \(1,\)"):
        envs.make("MountainCarContinuous-v0").step(s, jnp.float32(0.5))
    with pytest.raises(TypeError, match="float"):
        envs.make("MountainCarContinuous-v0").step(s, jnp.zeros((1,), jnp.int32))


@pytest.mark.slow
def test_absorbing_states_make_a_reward_that_reaches_the_goal(tmp_path):
    # MountainCarContinuous-v0 ends its episodes at the goal: plain feature matching
    # gives a reward a policy is paid to loiter for (-87 in 999 steps, README). With
    # absorbing states (--absorbing; the default holds the ends instead) the expert's
    # short episodes make the reward's constant negative, and the policy trained on
    # it drives to the flag.
    # (The fresh policy does too on seeds 1 and 2; on this seed, with four scripted
    # episodes, it finds a pocket of positive reward and loiters: CHANGELOG.)
    import json

    from jaxirl import train

    out = tmp_path / "run"
    rc = train.main(["--env", "MountainCarContinuous-v0", "--demonstrator", "scripted",
                     "--expert-episodes", "4", "--cache-dir", str(tmp_path / "cache"),
                     "--absorbing", "--no-controls", "--no-baseline", "--eval-episodes", "20",
                     "--out", str(out), "--quiet"])
    assert rc == 0
    row = json.load(open(out / "table_row.json"))
    live = [json.loads(line)["live"] for line in open(out / "metrics.jsonl")]
    bias = json.loads(open(out / "metrics.jsonl").readlines()[-1])["reward_params"]["bias"]
    assert bias < 0 and min(live) < 1.0
    assert row["returns"]["irl_policy"]["mean"] >= 85.0, row["returns"]
    # the still policy (action 0) never reaches the flag and pays nothing for acting
    assert row["returns"]["still_policy"] == {"mean": 0.0, "std": 0.0}
