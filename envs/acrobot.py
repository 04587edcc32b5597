"""Acrobot-v1 as a `brax.envs.Env`.

A port of gymnasium 1.x ``gymnasium/envs/classic_control/acrobot.py`` (``AcrobotEnv``,
registered as ``Acrobot-v1``; checked against gymnasium 1.4.0): the same constants, the
"book" dynamics of ``_dsdt`` (``book_or_nips="nips"`` selects the paper's), one step of
gymnasium's ``rk4`` over ``[0, dt]``, then ``wrap`` of both angles to ``[-pi, pi]`` and
``bound`` of the two velocities, in that order, in float32. Action ``a`` applies torque
``AVAIL_TORQUE[a]`` (``-1, 0, +1``) at the joint between the links. gymnasium's
``torque_noise_max`` is 0 and is not ported (a noisy torque would need a key in the
state). The 500-step time limit is brax's ``EpisodeWrapper`` (see ``envs.make``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State
from flax import struct

from envs.actions import discrete_action
from envs.spec import EnvSpec


@struct.dataclass
class AcrobotParams:
    """Physical constants, named and valued as in gymnasium's ``AcrobotEnv``."""

    dt: float = 0.2
    LINK_LENGTH_1: float = 1.0
    LINK_LENGTH_2: float = 1.0
    LINK_MASS_1: float = 1.0
    LINK_MASS_2: float = 1.0
    LINK_COM_POS_1: float = 0.5  # position of the centre of mass of link 1
    LINK_COM_POS_2: float = 0.5
    LINK_MOI: float = 1.0  # moment of inertia of both links
    MAX_VEL_1: float = 4 * np.pi
    MAX_VEL_2: float = 9 * np.pi
    g: float = 9.8  # a local of gymnasium's ``_dsdt``
    AVAIL_TORQUE: tuple[float, ...] = struct.field(
        pytree_node=False, default=(-1.0, 0.0, 1.0)
    )
    book_or_nips: str = struct.field(pytree_node=False, default="book")


def wrap(x: jax.Array, m: float, M: float) -> jax.Array:
    """gymnasium's ``wrap``: add or subtract ``M - m`` until ``m <= x <= M``.

    The same loops (``while x > M`` then ``while x < m``), so the result is the one
    gymnasium computes, boundaries included; an infinite ``x`` is returned as it is
    (gymnasium's loop would never end).
    """
    diff = M - m
    finite = jnp.isfinite(x)
    x = jax.lax.while_loop(lambda x: finite & (x > M), lambda x: x - diff, x)
    return jax.lax.while_loop(lambda x: finite & (x < m), lambda x: x + diff, x)


def bound(x: jax.Array, m: float, M: float) -> jax.Array:
    """gymnasium's ``bound``: ``min(max(x, m), M)``."""
    return jnp.minimum(jnp.maximum(x, m), M)


def _dsdt(params: AcrobotParams, s: jax.Array, a: jax.Array) -> jax.Array:
    """gymnasium's ``_dsdt``: ``d[th1, th2, dth1, dth2]/dt`` under torque ``a []``."""
    m1, m2 = params.LINK_MASS_1, params.LINK_MASS_2
    l1 = params.LINK_LENGTH_1
    lc1, lc2 = params.LINK_COM_POS_1, params.LINK_COM_POS_2
    I1 = I2 = params.LINK_MOI  # gymnasium's names
    g = params.g
    theta1, theta2, dtheta1, dtheta2 = s[0], s[1], s[2], s[3]
    d1 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * jnp.cos(theta2)) + I1 + I2
    d2 = m2 * (lc2**2 + l1 * lc2 * jnp.cos(theta2)) + I2
    phi2 = m2 * lc2 * g * jnp.cos(theta1 + theta2 - jnp.pi / 2.0)
    phi1 = (
        -m2 * l1 * lc2 * dtheta2**2 * jnp.sin(theta2)
        - 2 * m2 * l1 * lc2 * dtheta2 * dtheta1 * jnp.sin(theta2)
        + (m1 * lc1 + m2 * l1) * g * jnp.cos(theta1 - jnp.pi / 2)
        + phi2
    )
    if params.book_or_nips == "nips":
        ddtheta2 = (a + d2 / d1 * phi1 - phi2) / (m2 * lc2**2 + I2 - d2**2 / d1)
    else:
        ddtheta2 = (
            a + d2 / d1 * phi1 - m2 * l1 * lc2 * dtheta1**2 * jnp.sin(theta2) - phi2
        ) / (m2 * lc2**2 + I2 - d2**2 / d1)
    ddtheta1 = -(d2 * ddtheta2 + phi1) / d1
    return jnp.stack([dtheta1, dtheta2, ddtheta1, ddtheta2])


def rk4(params: AcrobotParams, y0: jax.Array, a: jax.Array) -> jax.Array:
    """gymnasium's ``rk4(_dsdt, [s, a], [0, dt])``: one classical Runge-Kutta step.

    gymnasium integrates the state augmented with the torque, whose derivative is 0, so
    the torque stays constant; here it is an argument.
    """
    dt = params.dt
    dt2 = dt / 2.0
    k1 = _dsdt(params, y0, a)
    k2 = _dsdt(params, y0 + dt2 * k1, a)
    k3 = _dsdt(params, y0 + dt2 * k2, a)
    k4 = _dsdt(params, y0 + dt * k3, a)
    return y0 + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def terminal(state: jax.Array) -> jax.Array:
    """gymnasium's ``_terminal`` of ``state [..., 4]``: the free end above the bar."""
    th1, th2 = state[..., 0], state[..., 1]
    return -jnp.cos(th1) - jnp.cos(th2 + th1) > 1.0


def _dynamics(params: AcrobotParams, state: jax.Array, action: jax.Array) -> jax.Array:
    """One gymnasium Acrobot step (no torque noise).

    Args:
      params: physical constants.
      state: ``[4]`` physical state ``[th1, th2, dth1, dth2]``.
      action: integer ``[]`` in {0, 1, 2}, the index into ``AVAIL_TORQUE``.

    Returns:
      ``[4]`` next state: angles wrapped to ``[-pi, pi]``, velocities bounded.
    """
    torque = jnp.asarray(params.AVAIL_TORQUE, state.dtype)[action]
    ns = rk4(params, state, torque)
    return jnp.stack(
        [
            wrap(ns[0], -jnp.pi, jnp.pi),
            wrap(ns[1], -jnp.pi, jnp.pi),
            bound(ns[2], -params.MAX_VEL_1, params.MAX_VEL_1),
            bound(ns[3], -params.MAX_VEL_2, params.MAX_VEL_2),
        ]
    )


def _obs(state: jax.Array) -> jax.Array:
    th1, th2 = state[0], state[1]
    return jnp.stack(
        [jnp.cos(th1), jnp.sin(th1), jnp.cos(th2), jnp.sin(th2), state[2], state[3]]
    )


class Acrobot(Env):
    """Acrobot-v1: swing the free end of a two-link chain above the bar.

    ``pipeline_state`` is gymnasium's ``state`` ``[th1, th2, dth1, dth2]`` (float32;
    ``th2`` relative to link 1), ``obs`` is
    ``[cos th1, sin th1, cos th2, sin th2, dth1, dth2]``; an action is an integer scalar
    in {0, 1, 2} (torque -1, 0, +1); ``action_size`` is the number of discrete actions
    (3). The reward is -1 per step and 0 on the terminating step; ``done`` is
    gymnasium's ``terminated``.
    """

    name = "Acrobot-v1"
    discrete_actions = True
    max_episode_steps = 500

    def __init__(self, params: AcrobotParams | None = None):
        self.params = AcrobotParams() if params is None else params

    def reset(self, rng: jax.Array) -> State:
        state = jax.random.uniform(rng, (4,), jnp.float32, -0.1, 0.1)
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=state, obs=_obs(state), reward=zero, done=zero)

    def step(self, state: State, action: jax.Array) -> State:
        action = discrete_action(self.name, action, 3)
        new = _dynamics(self.params, state.pipeline_state, action)
        done = terminal(new)
        return state.replace(
            pipeline_state=new,
            obs=_obs(new),
            reward=jnp.where(done, 0.0, -1.0).astype(jnp.float32),
            done=done.astype(jnp.float32),
        )

    @property
    def observation_size(self) -> int:
        return 6

    @property
    def action_size(self) -> int:
        return 3

    @property
    def backend(self) -> str:
        return "jax"


# ------------------------------------------------------------------------------ spec
def _obs_terminal(obs: jax.Array) -> jax.Array:
    """``terminal`` from observations ``[..., 6]``:
    ``cos(th1 + th2) = cos th1 cos th2 - sin th1 sin th2``."""
    c1, s1, c2, s2 = obs[..., 0], obs[..., 1], obs[..., 2], obs[..., 3]
    return -c1 - (c1 * c2 - s1 * s2) > 1.0


def state_reward(obs: jax.Array) -> jax.Array:
    """The reward of reaching the state ``obs [..., 6]``: 0 if terminal, else -1.

    gymnasium pays for the state a step reaches, so the state-only reward is that of
    the reached state (``transition_reward(o, a, next_o) == state_reward(next_o)``),
    not of the state the step leaves.
    """
    return jnp.where(_obs_terminal(obs), 0.0, -1.0)


def transition_reward(
    obs: jax.Array, action: jax.Array, next_obs: jax.Array
) -> jax.Array:
    """gymnasium's reward of ``(obs [..., 6], action [...], next_obs)``: -1, or 0 when
    ``next_obs`` is terminal."""
    del obs, action
    return state_reward(next_obs)


def _phys_to_obs(phys: np.ndarray) -> np.ndarray:
    th1, th2, dth1, dth2 = (phys[..., i] for i in range(4))
    c1, s1, c2, s2 = np.cos(th1), np.sin(th1), np.cos(th2), np.sin(th2)
    return np.stack([c1, s1, c2, s2, dth1, dth2], -1)


def _obs_to_phys(obs: np.ndarray) -> np.ndarray:
    return np.stack(
        [
            np.arctan2(obs[..., 1], obs[..., 0]),
            np.arctan2(obs[..., 3], obs[..., 2]),
            obs[..., 4],
            obs[..., 5],
        ],
        -1,
    )


def energy_pumping_policy(obs: np.ndarray) -> np.ndarray:
    """A scripted swing-up: torque in the direction the joint turns (``sign(dth2)``).

    The power the motor puts into the chain is ``torque * dth2``, so this pumps energy
    at the full rate on every step until the end reaches the bar. Measured in
    gymnasium (100 episodes, seeds 100000+): mean return -96.3. (Torque along link
    1's swing, ``sign(dth1)``, never reaches the bar: -500; against it, -86.4.)

    Args:
      obs: ``[N, 6]`` observations.

    Returns:
      ``[N]`` int32 actions: 2 (torque +1) when ``dth2 > 0``, else 0 (torque -1).
    """
    return np.where(np.asarray(obs)[..., 5] > 0, 2, 0).astype(np.int32)


SPEC = EnvSpec(
    name="Acrobot-v1",
    make=Acrobot,
    time_limit=Acrobot.max_episode_steps,
    gym_id="Acrobot-v1",
    sample_actions=lambda rng, n: rng.integers(0, 3, n).astype(np.int32),
    noop_action=1,  # zero torque
    transition_reward=transition_reward,
    state_reward=state_reward,
    # [th1, th2, dth1, dth2]: the wrapped angles and the velocity bounds; 7^4 points.
    grid_ranges=(
        (-np.pi, np.pi),
        (-np.pi, np.pi),
        (-4 * np.pi, 4 * np.pi),
        (-9 * np.pi, 9 * np.pi),
    ),
    grid_points=7,
    slice_axes=(0, 1),
    slice_labels=("theta1", "theta2"),
    phys_to_obs=_phys_to_obs,
    obs_to_phys=_obs_to_phys,
    # 16 envs x 128 steps x 250 updates (5.1e5 steps, seconds on a CPU), 4 epochs of
    # 4 minibatches, lr 2.5e-3 annealed, entropy 0.01, gamma 0.99, raw observations:
    # greedy return in gymnasium (100 episodes, seeds 100000+) -81.3 (seed 0) and
    # -80.4 (seed 1); with normalize_obs=True -83.4 (seed 0), no better.
    expert_ppo=dict(
        num_envs=16, num_steps=128, num_updates=250, update_epochs=4,
        num_minibatches=4, gamma=0.99, gae_lambda=0.95, clip_eps=0.2, ent_coef=0.01,
        lr=2.5e-3, anneal_lr=True,
    ),
    scripted_policy=energy_pumping_policy,
)
