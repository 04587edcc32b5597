"""CartPole-v1 and seals/CartPole-v0 as `brax.envs.Env`.

A port of gymnasium 1.x ``gymnasium/envs/classic_control/cartpole.py`` (``CartPoleEnv``,
registered as ``CartPole-v1``): the same constants and the ``"euler"`` integrator, in
float32. Action 0 pushes left, 1 pushes right. The 500-step time limit is brax's
``EpisodeWrapper`` (see ``envs.make``).

``fixed_horizon=True`` gives ``seals/CartPole-v0`` (seals 0.2.1,
``seals/classic_control.py``, ``FixedHorizonCartPole``), the variant that IRL research
uses to remove CartPole's survival bias: the same physics, never terminated, 500 steps;
after every step the pole's angle is wrapped into ``[-pi, pi)`` in the state (a fallen
pole that swings all the way round passes upright again), and the reward is 1.0 while
``|x| < 2.4`` and ``|theta| < 12`` degrees, else 0.0, as seals computes them.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State
from flax import struct

from envs.actions import discrete_action
from envs.spec import EnvSpec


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


def wrap_angle(theta: jax.Array) -> jax.Array:
    """``theta`` in ``[-pi, pi)``, as seals' ``FixedHorizonCartPole`` wraps it."""
    return (theta + jnp.pi) % (2 * jnp.pi) - jnp.pi


def upright(params: CartPoleParams, state: jax.Array) -> jax.Array:
    """seals/CartPole-v0's "ok" state: ``|x| < x_threshold`` and ``|theta| <
    theta_threshold_radians`` (strict, as seals compares)."""
    return ((jnp.abs(state[..., 0]) < params.x_threshold)
            & (jnp.abs(state[..., 2]) < params.theta_threshold_radians))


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
        action = discrete_action(self.name, action, 2)
        new = _dynamics(self.params, state.pipeline_state, action)
        if self.fixed_horizon:
            new = new.at[2].set(wrap_angle(new[2]))
            reward = jnp.where(upright(self.params, new), 1.0, 0.0)
            done = jnp.zeros((), jnp.float32)
        else:
            oob = out_of_bounds(self.params, new)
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


# ----------------------------------------------------------------------------- specs
def _fixed_horizon_original(env):
    """``SEALS_SPEC.gym_wrapper``: seals/CartPole-v0 from gymnasium's CartPole-v1
    (``envs.gymnasium_wrappers.FixedHorizonCartPole``, imported with gymnasium only when
    an original is made)."""
    from envs.gymnasium_wrappers import FixedHorizonCartPole

    return FixedHorizonCartPole(env)


def upright_reward(obs: jax.Array) -> jax.Array:
    """seals/CartPole-v0's reward of a state ``[..., 4]`` (its angle wrapped, as the
    variant's states are): 1 while upright and in bounds."""
    return upright(CartPoleParams(), obs).astype(jnp.float32)


def constant_reward(obs: jax.Array, *_) -> jax.Array:
    """CartPole-v1's reward: 1 on every step."""
    return jnp.ones(jnp.shape(obs)[:-1])


def state_feedback(obs: np.ndarray) -> np.ndarray:
    """A state-feedback controller (not PPO; 500 on both variants): push toward where
    the pole falls, ``theta + 0.5 theta_dot + 0.01 x_dot > 0``. ``[N, 4] -> [N]``."""
    return (obs[:, 2] + 0.5 * obs[:, 3] + 0.01 * obs[:, 1] > 0).astype(np.int32)


# 8 envs x 128 steps x 300 updates (3.1e5 steps), 4 epochs of 2 minibatches, lr
# 2.5e-3 annealed, entropy 0.01, raw observations: 500 (greedy) for every seed tried.
# Not normalised: after a fall seals' state drifts without bound and running
# statistics would squash the upright region (mean return 22 with, 500 without).
_PPO = dict(
    num_envs=8, num_steps=128, num_updates=300, update_epochs=4, num_minibatches=2,
    gamma=0.99, gae_lambda=0.95, clip_eps=0.2, ent_coef=0.01, lr=2.5e-3,
    anneal_lr=True,
)
_COMMON = dict(
    time_limit=CartPole.max_episode_steps,
    gym_id="CartPole-v1",
    sample_actions=lambda rng, n: rng.integers(0, 2, n).astype(np.int32),
    # (x, x_dot, theta, theta_dot) over the region where episodes live (theta a little
    # past the 12 degree threshold, so the seals reward's edge is inside the grid).
    grid_ranges=((-2.4, 2.4), (-2.0, 2.0), (-0.25, 0.25), (-2.5, 2.5)),
    grid_points=9,
    slice_axes=(2, 3),
    slice_labels=("theta", "theta_dot"),
    scripted_policy=state_feedback,
)
SPEC = EnvSpec(
    name="CartPole-v1",
    make=CartPole,
    transition_reward=constant_reward,
    state_reward=constant_reward,
    expert_ppo=_PPO,
    **_COMMON,
)
SEALS_SPEC = EnvSpec(
    terminates=False,
    name="seals/CartPole-v0",
    make=lambda **kwargs: CartPole(fixed_horizon=True, **kwargs),
    gym_wrapper=_fixed_horizon_original,
    transition_reward=lambda obs, action, next_obs: upright_reward(next_obs),
    state_reward=upright_reward,
    expert_ppo=_PPO,
    **_COMMON,
)
