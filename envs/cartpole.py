"""CartPole-v1 and seals/CartPole-v0 as `brax.envs.Env`.

A port of gymnasium 1.x ``gymnasium/envs/classic_control/cartpole.py`` (``CartPoleEnv``,
registered as ``CartPole-v1``): the same constants and the ``"euler"`` integrator, in
float32. Action 0 pushes left, 1 pushes right. The 500-step time limit is brax's
``EpisodeWrapper`` (see ``envs.make``).

``fixed_horizon=True`` gives ``seals/CartPole-v0`` (``seals.classic_control.
FixedHorizonCartPole``), the variant that IRL research uses to remove CartPole's survival
bias: the same physics, never terminated, reward 1.0 while the pole is upright and the cart
in bounds (CartPole-v1's thresholds) and 0.0 otherwise, 500 steps.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State
from flax import struct


@struct.dataclass
class CartPoleParams:
    """Physical constants, named and valued as in gymnasium's ``CartPoleEnv``."""

    gravity: float = 9.8
    masscart: float = 1.0
    masspole: float = 0.1
    length: float = 0.5  # half the pole's length
    force_mag: float = 10.0
    tau: float = 0.02
    theta_threshold_radians: float = 12 * 2 * math.pi / 360
    x_threshold: float = 2.4

    @property
    def total_mass(self) -> float:
        return self.masspole + self.masscart

    @property
    def polemass_length(self) -> float:
        return self.masspole * self.length


def out_of_bounds(params: CartPoleParams, state: jax.Array) -> jax.Array:
    """gymnasium's ``terminated`` condition for ``state = [x, x_dot, theta, theta_dot]``."""
    x, theta = state[..., 0], state[..., 2]
    return (
        (x < -params.x_threshold)
        | (x > params.x_threshold)
        | (theta < -params.theta_threshold_radians)
        | (theta > params.theta_threshold_radians)
    )


def _dynamics(params: CartPoleParams, state: jax.Array, action: jax.Array) -> jax.Array:
    """One explicit-Euler CartPole step.

    Args:
      params: physical constants.
      state: ``[4]`` physical state ``[x, x_dot, theta, theta_dot]``.
      action: integer ``[]``, 1 pushes right, anything else left.

    Returns:
      ``[4]`` next state.
    """
    x, x_dot, theta, theta_dot = state[0], state[1], state[2], state[3]
    force = jnp.where(action == 1, params.force_mag, -params.force_mag)
    costheta = jnp.cos(theta)
    sintheta = jnp.sin(theta)
    temp = (
        force + params.polemass_length * jnp.square(theta_dot) * sintheta
    ) / params.total_mass
    thetaacc = (params.gravity * sintheta - costheta * temp) / (
        params.length
        * (4.0 / 3.0 - params.masspole * jnp.square(costheta) / params.total_mass)
    )
    xacc = temp - params.polemass_length * thetaacc * costheta / params.total_mass
    x = x + params.tau * x_dot
    x_dot = x_dot + params.tau * xacc
    theta = theta + params.tau * theta_dot
    theta_dot = theta_dot + params.tau * thetaacc
    return jnp.stack([x, x_dot, theta, theta_dot])


class CartPole(Env):
    """CartPole-v1 (or seals/CartPole-v0 with ``fixed_horizon=True``).

    ``pipeline_state`` and ``obs`` are ``[x, x_dot, theta, theta_dot]`` (float32); an
    action is an integer scalar in {0, 1}; ``action_size`` is the number of discrete
    actions (2), the number of logits a policy outputs. ``done`` is gymnasium's
    ``terminated`` (never set in the fixed-horizon variant).
    """

    discrete_actions = True
    max_episode_steps = 500

    def __init__(self, params: CartPoleParams | None = None, fixed_horizon: bool = False):
        self.params = CartPoleParams() if params is None else params
        self.fixed_horizon = fixed_horizon
        self.name = "seals/CartPole-v0" if fixed_horizon else "CartPole-v1"

    def reset(self, rng: jax.Array) -> State:
        state = jax.random.uniform(rng, (4,), jnp.float32, -0.05, 0.05)
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=state, obs=state, reward=zero, done=zero)

    def step(self, state: State, action: jax.Array) -> State:
        action = jnp.asarray(action)
        if action.shape != ():
            raise ValueError(
                f"{self.name} expects a scalar integer action (shape ()), got shape "
                f"{action.shape}; batch with VmapWrapper/envs.make(batch_size=...)."
            )
        if not jnp.issubdtype(action.dtype, jnp.integer):
            raise TypeError(
                f"{self.name} expects an integer action in {{0, 1}}, got dtype "
                f"{action.dtype}."
            )
        new = _dynamics(self.params, state.pipeline_state, action)
        oob = out_of_bounds(self.params, new)
        if self.fixed_horizon:
            reward = jnp.where(oob, 0.0, 1.0)
            done = jnp.zeros((), jnp.float32)
        else:
            # 1 per step, the terminating step included (stepping past termination is
            # undefined in gymnasium; the auto-reset wrappers never do it).
            reward = jnp.ones((), jnp.float32)
            done = oob.astype(jnp.float32)
        return state.replace(
            pipeline_state=new, obs=new, reward=reward.astype(jnp.float32), done=done
        )

    @property
    def observation_size(self) -> int:
        return 4

    @property
    def action_size(self) -> int:
        return 2

    @property
    def backend(self) -> str:
        return "jax"
