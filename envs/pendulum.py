"""Pendulum-v1 as a `brax.envs.Env`.

A port of gymnasium 1.x ``gymnasium/envs/classic_control/pendulum.py`` (``PendulumEnv``,
registered as ``Pendulum-v1``): the same constants, clipping order and explicit Euler
step, in float32. The 200-step time limit that gymnasium's ``TimeLimit`` adds is brax's
``EpisodeWrapper`` here (see ``envs.make``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State
from flax import struct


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
        action = jnp.asarray(action)
        if action.shape != (1,):
            raise ValueError(
                f"Pendulum-v1 expects an action of shape (1,) (a torque), got shape "
                f"{action.shape}; batch with VmapWrapper/envs.make(batch_size=...)."
            )
        if not jnp.issubdtype(action.dtype, jnp.floating):
            raise TypeError(
                f"Pendulum-v1 expects a float action, got dtype {action.dtype}."
            )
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
