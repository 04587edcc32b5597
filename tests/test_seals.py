"""seals' fixed-horizon variants, step by step against the seals package itself.

seals 0.2.1 (``seals/classic_control.py``, ``seals/util.py``):

- ``seals/CartPole-v0`` is ``FixedHorizonCartPole``, gymnasium's ``CartPoleEnv`` in a
  ``TimeLimit`` of 500: never terminated, reward 1.0 while ``|x| < 2.4`` and
  ``|theta| < 12`` degrees, else 0.0 (so 0 after a fall, and it keeps stepping), float32
  observations; and after every step it wraps ``theta`` into ``[-pi, pi)`` in its state,
  so in the observation and in the reward.
- ``seals/MountainCar-v0`` is ``gym.make("MountainCar-v0")`` in
  ``ObsCastWrapper(float32)`` and ``AbsorbAfterDoneWrapper``, in a ``TimeLimit`` of 200:
  -1 per step up to and including the step that reaches the goal, then the last
  observation repeats, the action is ignored and the reward is 0; never terminated.

Each is checked twice: the JAX port (``envs.make`` with the time limit), the port's
float32 state copied into seals' ``env.unwrapped.state`` (float64) before every step as
tests/test_envs.py and tests/test_mountain_car.py do with gymnasium; and the evaluation
original (``envs.gymnasium_adapter.make_gymnasium``: gymnasium's env in
``envs/gymnasium_wrappers.py``), free-running beside seals from the same seeds.

The fallen pole of CartPole's random episodes swings round, past hanging straight down
(where seals wraps the angle) and through upright again (where seals pays 1 again):
the port and the evaluation wrapper do both as seals does.
"""

from __future__ import annotations

import functools

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs import mountain_car
from envs.gymnasium_adapter import make_gymnasium

seals = pytest.importorskip(
    "seals",
    reason="seals is in jaxirl's test extra: "
    "pip install -c requirements/constraints.txt -e '.[test]'",
)

CARTPOLE, MOUNTAIN_CAR = "seals/CartPole-v0", "seals/MountainCar-v0"
ATOL = 1e-4  # float32 port against float64 seals, per step, relative above 1
SEEDS = (0, 1, 2)  # CartPole: three 500-step episodes of random actions
# seals' CartPole builds its observation space from float64 bounds.
pytestmark = pytest.mark.filterwarnings("ignore:.*precision lowered:UserWarning")


class Run:
    """One side's and seals' steps, ``[E, T, ...]`` numpy arrays: obs, reward,
    terminated, truncated."""

    def __init__(self, rows):
        for key in rows[0][0][0]:
            for side, i in (("mine", 0), ("seals", 1)):
                setattr(self, f"{side}_{key}",
                        np.array([[step[i][key] for step in ep] for ep in rows]))


def _row(obs, reward, terminated, truncated):
    return {"obs": np.asarray(obs), "reward": float(reward),
            "terminated": bool(terminated), "truncated": bool(truncated)}


def _port_vs_seals(name, seeds, policy):
    """The port from its resets (``jax.random.key(seed)``), ``policy(rng, obs)``
    choosing each action; before each step seals gets the port's state."""
    spec = envs.get_spec(name)
    env = envs.make(name, episode_length=spec.time_limit)
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    real = gym.make(name)
    rng = np.random.default_rng(0)
    rows = []
    for seed in seeds:
        state = reset(jax.random.key(seed))
        real.reset(seed=seed)
        ep = []
        for _ in range(spec.time_limit):
            a = int(policy(rng, np.asarray(state.obs)))
            real.unwrapped.state = np.asarray(state.pipeline_state, np.float64)
            theirs = _row(*real.step(a)[:4])
            assert theirs["obs"].dtype == np.float32
            state = step(state, jnp.int32(a))
            trunc = bool(state.info["truncation"])
            assert state.obs.dtype == jnp.float32
            mine = _row(state.obs, state.reward, bool(state.done) and not trunc, trunc)
            ep.append((mine, theirs))
        rows.append(ep)
    real.close()
    return Run(rows)


def _original_vs_seals(name, seeds, policy):
    """The evaluation original and seals, each from ``reset(seed=seed)``, stepping on
    their own on the same actions (``policy`` reads seals' observation)."""
    rng = np.random.default_rng(0)
    rows = []
    for seed in seeds:
        real, mine = gym.make(name), make_gymnasium(name)
        o_real, _ = real.reset(seed=seed)
        o_mine, _ = mine.reset(seed=seed)
        np.testing.assert_array_equal(o_real, o_mine)
        assert o_real.dtype == o_mine.dtype == np.float32
        ep = []
        for _ in range(envs.get_spec(name).time_limit):
            a = int(policy(rng, o_real))
            out_real, out_mine = real.step(a), mine.step(a)
            o_real = out_real[0]
            assert o_real.dtype == out_mine[0].dtype == np.float32
            ep.append((_row(*out_mine[:4]), _row(*out_real[:4])))
        rows.append(ep)
        real.close()
        mine.close()
    return Run(rows)


def _random_cartpole(rng, obs):
    return rng.integers(2)


@functools.cache
def _cartpole(side):
    if side == "port":
        return _port_vs_seals(CARTPOLE, SEEDS, _random_cartpole)
    return _original_vs_seals(CARTPOLE, SEEDS, _random_cartpole)


def _wrap(theta):
    """seals' wrap: into ``[-pi, pi)``."""
    return (theta + np.pi) % (2 * np.pi) - np.pi


def _last_step(flags):
    """True on each episode's last step only (the time limit), ``flags``' shape."""
    steps = flags.shape[-1]
    return np.broadcast_to(np.arange(steps) == steps - 1, flags.shape)


SIDES = ["port", "original"]


def test_the_registrations_match_the_specs():
    for name in (CARTPOLE, MOUNTAIN_CAR):
        assert gym.spec(name).max_episode_steps == envs.get_spec(name).time_limit
    assert envs.get_spec(CARTPOLE).time_limit == 500
    assert envs.get_spec(MOUNTAIN_CAR).time_limit == 200


@pytest.mark.parametrize("name, lo, hi", [
    (CARTPOLE, [-0.05] * 4, [0.05] * 4),
    (MOUNTAIN_CAR, [-0.6, 0.0], [-0.4, 0.0]),
])
def test_resets_draw_from_the_same_box(name, lo, hi):
    real = gym.make(name)
    theirs = np.array([real.reset(seed=s)[0] for s in range(200)])
    env = envs.make(name)
    ours = np.asarray(jax.jit(jax.vmap(env.reset))(
        jax.random.split(jax.random.key(0), 200)).obs)
    for obs in (theirs, ours):
        assert obs.dtype == np.float32
        assert (obs >= np.float32(lo)).all() and (obs <= np.float32(hi)).all()
        spread = obs.max(0) - obs.min(0)  # the whole box is drawn from
        assert (spread >= 0.9 * np.subtract(hi, lo)).all(), spread


@pytest.mark.parametrize("side", SIDES)
def test_cartpole_matches_seals_step_by_step(side):
    # Every step of three random 500-step episodes: the pole falls in each, then the
    # cart drifts and the pole swings round (past hanging down, where seals wraps the
    # angle into [-pi, pi), and through upright again, where it pays 1 again): obs,
    # wrapped theta included, and reward agree on every step; never terminated,
    # truncated at 500.
    r = _cartpole(side)
    scale = np.maximum(1.0, np.abs(r.seals_obs.astype(np.float64)))
    diff = np.abs(r.mine_obs.astype(np.float64) - r.seals_obs)
    near_pi = np.abs(np.abs(r.seals_obs[..., 2]) - np.pi) < 1e-3  # -pi and pi alike
    diff[..., 2] = np.where(near_pi, np.abs(_wrap(diff[..., 2])), diff[..., 2])
    assert (diff <= ATOL * scale).all(), diff.max()
    np.testing.assert_array_equal(r.mine_reward, r.seals_reward)
    assert (r.seals_reward == 0).any(1).all()  # every episode fell and stepped on
    assert (r.seals_reward[:, 0] == 1).all()
    assert (np.abs(r.mine_obs[..., 2]) <= np.pi).all()
    for flags in (r.mine_terminated, r.seals_terminated):
        assert not flags.any()
    for flags in (r.mine_truncated, r.seals_truncated):
        np.testing.assert_array_equal(flags, _last_step(flags))


def test_the_random_episodes_swing_the_pole_round():
    # what makes the test above see the wrap: the fallen pole passes hanging down
    # (|theta| near pi) in every episode
    r = _cartpole("port")
    assert (np.abs(r.seals_obs[..., 2]) > 3.0).any(1).all()


def _mountain_car_policy(rng, obs):
    """Episodes 0, 1, 3, 4: mostly energy_policy's rule (the goal is reached and seals
    absorbs); a random action one step in five."""
    if rng.random() < 0.2:
        return rng.integers(3)
    return mountain_car.energy_policy(np.asarray(obs)[None])[0]


def _random_mountain_car(rng, obs):
    return rng.integers(3)


@functools.cache
def _mountain_car(side):
    fn = _port_vs_seals if side == "port" else _original_vs_seals
    driven = fn(MOUNTAIN_CAR, (0, 1, 3, 4), _mountain_car_policy)
    random = fn(MOUNTAIN_CAR, (2, 5), _random_mountain_car)
    return driven, random


@pytest.mark.parametrize("side", SIDES)
def test_mountain_car_matches_seals_step_by_step(side):
    # Four episodes driven to the goal (then 29-75 absorbing steps each) and two of
    # random actions, 200 steps each: every field of every step agrees (the original
    # exactly: it is seals' float64 physics).
    atol = ATOL if side == "port" else 0.0
    for r in _mountain_car(side):
        np.testing.assert_allclose(r.mine_obs, r.seals_obs, atol=atol, rtol=0)
        np.testing.assert_array_equal(r.mine_reward, r.seals_reward)
        for flags in (r.mine_terminated, r.seals_terminated):
            assert not flags.any()
        for flags in (r.mine_truncated, r.seals_truncated):
            np.testing.assert_array_equal(flags, _last_step(flags))
    driven, random = _mountain_car(side)
    assert (random.seals_reward == -1).all()
    # Driven: -1 up to and including the step that reaches the goal, then 0 with the
    # goal observation repeated.
    for obs, reward in zip(driven.seals_obs, driven.seals_reward):
        t_goal = int(np.argmax(reward == 0)) - 1
        assert 100 < t_goal < 190, t_goal
        np.testing.assert_array_equal(reward[: t_goal + 1], -1.0)
        np.testing.assert_array_equal(reward[t_goal + 1:], 0.0)
        assert obs[t_goal, 0] >= 0.5 and obs[t_goal, 1] >= 0.0
        np.testing.assert_array_equal(obs[t_goal:] - obs[t_goal], 0.0)
