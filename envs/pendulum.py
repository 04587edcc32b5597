"""Pendulum-v1 as a `brax.envs.Env`.

A port of gymnasium 1.x ``gymnasium/envs/classic_control/pendulum.py`` (``PendulumEnv``,
registered as ``Pendulum-v1``): the same constants, clipping order and explicit Euler
step, in float32. The 200-step time limit that gymnasium's ``TimeLimit`` adds is brax's
``EpisodeWrapper`` here (see ``envs.make``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State
from flax import struct

from envs.actions import continuous_action
from envs.spec import EnvSpec


@struct.dataclass
class PendulumParams:
    """Physical constants, named and valued as in gymnasium's ``PendulumEnv``."""

    max_speed: float = 8.0
    max_torque: float = 2.0
    dt: float = 0.05
    g: float = 10.0
    m: float = 1.0
    l: float = 1.0  # noqa: E741 - gymnasium's name


def angle_normalize(x: jax.Array) -> jax.Array:
    """Wraps an angle to [-pi, pi), as gymnasium's ``angle_normalize``."""
    return ((x + jnp.pi) % (2 * jnp.pi)) - jnp.pi


def _dynamics(
    params: PendulumParams, state: jax.Array, u: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """One gymnasium Pendulum step.

    Args:
      params: physical constants.
      state: ``[2]`` physical state ``[th, thdot]``.
      u: ``[1]`` torque (clipped here to ``[-max_torque, max_torque]``).

    Returns:
      ``(next_state [2], reward [])``; the reward is that of the pre-step state and the
      clipped torque, as in gymnasium.
    """
    th, thdot = state[0], state[1]
    u = jnp.clip(u, -params.max_torque, params.max_torque)[0]
    costs = angle_normalize(th) ** 2 + 0.1 * thdot**2 + 0.001 * (u**2)
    newthdot = (
        thdot
        + (
            3 * params.g / (2 * params.l) * jnp.sin(th)
            + 3.0 / (params.m * params.l**2) * u
        )
        * params.dt
    )
    newthdot = jnp.clip(newthdot, -params.max_speed, params.max_speed)
    newth = th + newthdot * params.dt
    return jnp.stack([newth, newthdot]), -costs


def _obs(state: jax.Array) -> jax.Array:
    th, thdot = state[0], state[1]
    return jnp.stack([jnp.cos(th), jnp.sin(th), thdot])


class Pendulum(Env):
    """Pendulum-v1: swing a pendulum up and hold it (continuous torque in ``[-2, 2]``).

    ``pipeline_state`` is ``[th, thdot]`` (float32), ``obs`` is
    ``[cos th, sin th, thdot]``, an action is a float array of shape ``(1,)``; ``done`` is
    gymnasium's ``terminated`` and is always 0 (the episode ends by truncation only).
    """

    name = "Pendulum-v1"
    discrete_actions = False
    max_episode_steps = 200

    def __init__(self, params: PendulumParams | None = None):
        self.params = PendulumParams() if params is None else params

    def reset(self, rng: jax.Array) -> State:
        high = jnp.array([jnp.pi, 1.0], dtype=jnp.float32)
        state = jax.random.uniform(rng, (2,), jnp.float32, -high, high)
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=state, obs=_obs(state), reward=zero, done=zero)

    def step(self, state: State, action: jax.Array) -> State:
        action = continuous_action(self.name, action, "a torque")
        new, reward = _dynamics(
            self.params, state.pipeline_state, action.astype(jnp.float32)
        )
        return state.replace(
            pipeline_state=new,
            obs=_obs(new),
            reward=reward.astype(jnp.float32),
            done=jnp.zeros((), jnp.float32),
        )

    @property
    def observation_size(self) -> int:
        return 3

    @property
    def action_size(self) -> int:
        return 1

    @property
    def backend(self) -> str:
        return "jax"


# ------------------------------------------------------------------------------ spec
def state_reward(obs: jax.Array) -> jax.Array:
    """``-(th^2 + 0.1 thdot^2)`` of observations ``[..., 3]``: gymnasium's cost without
    the action term (at most 0.004)."""
    th = angle_normalize(jnp.arctan2(obs[..., 1], obs[..., 0]))
    return -(th**2 + 0.1 * obs[..., 2] ** 2)


def transition_reward(obs: jax.Array, action: jax.Array, next_obs: jax.Array) -> jax.Array:
    """gymnasium's reward of ``(obs [..., 3], torque [..., 1], next_obs)``."""
    u = jnp.clip(jnp.asarray(action, jnp.float32), -2.0, 2.0)[..., 0]
    th = angle_normalize(jnp.arctan2(obs[..., 1], obs[..., 0]))
    return -(th**2 + 0.1 * obs[..., 2] ** 2 + 0.001 * u**2)


def _phys_to_obs(phys: np.ndarray) -> np.ndarray:
    th, thdot = phys[..., 0], phys[..., 1]
    return np.stack([np.cos(th), np.sin(th), thdot], -1)


def _obs_to_phys(obs: np.ndarray) -> np.ndarray:
    return np.stack([np.arctan2(obs[..., 1], obs[..., 0]), obs[..., 2]], -1)


def energy_swing_up(obs: np.ndarray) -> np.ndarray:
    """Energy-shaping swing-up, PD balance near the top (not PPO; about -149).

    Below ``cos th = 0.85`` full torque pumps the energy ``0.5 thdot^2 + 15 (cos th -
    1)`` (0 upright at rest; ``3g / 2l = 15``) toward 0; above it ``u = -(10 th + 2
    thdot)``. Observations ``[N, 3]`` (numpy) to torques ``[N, 1]``.
    """
    c, s, w = obs[:, 0], obs[:, 1], obs[:, 2]
    th = np.arctan2(s, c)
    pump = -w * (0.5 * w**2 + 15.0 * (c - 1.0))
    u = np.where(c > 0.85, -(10.0 * th + 2.0 * w), np.where(pump >= 0, 2.0, -2.0))
    return np.clip(u, -2.0, 2.0).astype(np.float32)[:, None]


SPEC = EnvSpec(
    terminates=False,
    name="Pendulum-v1",
    make=Pendulum,
    time_limit=Pendulum.max_episode_steps,
    gym_id="Pendulum-v1",
    action_bounds=(-2.0, 2.0),
    transition_reward=transition_reward,
    state_reward=state_reward,
    grid_ranges=((-np.pi, np.pi), (-8.0, 8.0)),
    grid_points=64,
    slice_axes=(0, 1),
    slice_labels=("theta", "theta_dot"),
    phys_to_obs=_phys_to_obs,
    obs_to_phys=_obs_to_phys,
    # 16 envs x 256 steps x 200 updates (8.2e5 steps), 10 epochs of 8 minibatches,
    # gamma 0.97 (rl-zoo: 0.9; longer horizons plan better swing-ups), lr 1e-3
    # annealed, entropy 0.01 (without it some seeds collapse their std in a -600
    # basin), reward x 0.1, observation normalisation: about -150 (value iteration
    # on a fine grid gives about -137 over random starts).
    expert_ppo=dict(
        num_envs=16, num_steps=256, num_updates=200, update_epochs=10,
        num_minibatches=8, gamma=0.97, gae_lambda=0.95, clip_eps=0.2, ent_coef=0.01,
        lr=1e-3, anneal_lr=True, normalize_obs=True, reward_scale=0.1,
    ),
    scripted_policy=energy_swing_up,
)
