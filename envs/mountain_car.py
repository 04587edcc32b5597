"""MountainCar-v0, MountainCarContinuous-v0 and seals/MountainCar-v0 as `brax.envs.Env`.

Ports of gymnasium 1.x (checked against 1.4.0)
``gymnasium/envs/classic_control/mountain_car.py`` (``MountainCarEnv``, registered as
``MountainCar-v0``, 200 steps) and ``continuous_mountain_car.py``
(``Continuous_MountainCarEnv``, ``MountainCarContinuous-v0``, 999 steps): the same
constants and the same order of velocity update, velocity clip, position update,
position clip and inelastic left wall, in float32. The time limits are brax's
``EpisodeWrapper`` (see ``envs.make``).

``fixed_horizon=True`` gives ``seals/MountainCar-v0`` (seals 0.2.1,
``src/seals/classic_control.py``: ``mountain_car`` is ``gym.make("MountainCar-v0")`` in
``util.ObsCastWrapper(float32)`` and ``util.AbsorbAfterDoneWrapper``, registered with
``max_episode_steps=200``): MountainCar-v0's physics and -1 per step up to and including
the step that reaches the goal; from then on an absorbing state that repeats the goal
observation, ignores the action and pays 0; never terminated, truncated at 200 steps.
Only the step that terminates MountainCar-v0 enters the goal region, and absorbing
keeps the state, so "absorbed" is "the state is at the goal": ``pipeline_state`` stays
``[position, velocity]``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State
from flax import struct

from envs.actions import continuous_action, discrete_action
from envs.spec import EnvSpec


@struct.dataclass
class MountainCarParams:
    """Physical constants, named and valued as in gymnasium's ``MountainCarEnv``."""

    min_position: float = -1.2
    max_position: float = 0.6
    max_speed: float = 0.07
    goal_position: float = 0.5
    goal_velocity: float = 0.0
    force: float = 0.001
    gravity: float = 0.0025


@struct.dataclass
class ContinuousMountainCarParams:
    """Constants of gymnasium's ``Continuous_MountainCarEnv`` (its names and values)."""

    min_action: float = -1.0
    max_action: float = 1.0
    min_position: float = -1.2
    max_position: float = 0.6
    max_speed: float = 0.07
    goal_position: float = 0.45
    goal_velocity: float = 0.0
    power: float = 0.0015
    gravity: float = 0.0025  # a literal in gymnasium's ``step``


Params = MountainCarParams | ContinuousMountainCarParams


def at_goal(params: Params, state: jax.Array) -> jax.Array:
    """gymnasium's ``terminated`` for states ``[..., 2]`` = ``[position, velocity]``."""
    return (state[..., 0] >= params.goal_position) & (
        state[..., 1] >= params.goal_velocity
    )


def _dynamics(params: Params, state: jax.Array, push: jax.Array) -> jax.Array:
    """One gymnasium MountainCar step, for either version.

    Args:
      params: physical constants.
      state: ``[2]`` physical state ``[position, velocity]``.
      push: ``[]`` the engine's velocity change: ``(action - 1) * force`` (discrete) or
        ``clip(action, min_action, max_action) * power`` (continuous).

    Returns:
      ``[2]`` next state.
    """
    position, velocity = state[0], state[1]
    # push - gravity cos(3x): in floating point the same as mountain_car.py's
    # ``push + cos(3x) * (-gravity)`` and continuous_mountain_car.py's own form.
    velocity = velocity + (push - params.gravity * jnp.cos(3 * position))
    velocity = jnp.clip(velocity, -params.max_speed, params.max_speed)
    position = jnp.clip(position + velocity, params.min_position, params.max_position)
    # The left wall is inelastic.
    velocity = jnp.where(
        (position == params.min_position) & (velocity < 0), 0.0, velocity
    )
    return jnp.stack([position, velocity]).astype(jnp.float32)


def _reset_state(rng: jax.Array) -> jax.Array:
    """gymnasium's reset: position uniform in ``[-0.6, -0.4]``, velocity 0."""
    position = jax.random.uniform(rng, (), jnp.float32, -0.6, -0.4)
    return jnp.stack([position, jnp.zeros((), jnp.float32)])


class _MountainCarBase(Env):
    """``reset`` and the sizes the three versions share."""

    def reset(self, rng: jax.Array) -> State:
        state = _reset_state(rng)
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=state, obs=state, reward=zero, done=zero)

    @property
    def observation_size(self) -> int:
        return 2

    @property
    def backend(self) -> str:
        return "jax"


class MountainCar(_MountainCarBase):
    """MountainCar-v0 (or seals/MountainCar-v0 with ``fixed_horizon=True``).

    ``pipeline_state`` and ``obs`` are ``[position, velocity]`` (float32); an action is
    an integer scalar in {0: push left, 1: no push, 2: push right}; ``action_size`` is
    the number of discrete actions (3). ``done`` is gymnasium's ``terminated`` (never
    set in the fixed-horizon variant, which absorbs at the goal instead).
    """

    discrete_actions = True
    max_episode_steps = 200

    def __init__(
        self, params: MountainCarParams | None = None, fixed_horizon: bool = False
    ):
        self.params = MountainCarParams() if params is None else params
        self.fixed_horizon = fixed_horizon
        self.name = "seals/MountainCar-v0" if fixed_horizon else "MountainCar-v0"

    def step(self, state: State, action: jax.Array) -> State:
        action = discrete_action(self.name, action, 3)
        old = state.pipeline_state
        push = (action - 1).astype(jnp.float32) * self.params.force
        new = _dynamics(self.params, old, push)
        if self.fixed_horizon:
            absorbed = at_goal(self.params, old)
            new = jnp.where(absorbed, old, new)
            reward = jnp.where(absorbed, 0.0, -1.0)
            done = jnp.zeros((), jnp.float32)
        else:
            # -1 per step, the terminating step included.
            reward = -jnp.ones((), jnp.float32)
            done = at_goal(self.params, new).astype(jnp.float32)
        return state.replace(
            pipeline_state=new, obs=new, reward=reward.astype(jnp.float32), done=done
        )

    @property
    def action_size(self) -> int:
        return 3


class ContinuousMountainCar(_MountainCarBase):
    """MountainCarContinuous-v0: the car with a continuous engine.

    ``pipeline_state`` and ``obs`` are ``[position, velocity]`` (float32), an action is
    a float array of shape ``(1,)`` (clipped to ``[-1, 1]`` for the physics, not for the
    action cost, as in gymnasium); ``done`` is gymnasium's ``terminated``.
    """

    name = "MountainCarContinuous-v0"
    discrete_actions = False
    max_episode_steps = 999

    def __init__(self, params: ContinuousMountainCarParams | None = None):
        self.params = ContinuousMountainCarParams() if params is None else params

    def step(self, state: State, action: jax.Array) -> State:
        action = continuous_action(self.name, action, "a force")
        p = self.params
        a = action.astype(jnp.float32)[0]
        push = jnp.clip(a, p.min_action, p.max_action) * p.power
        new = _dynamics(p, state.pipeline_state, push)
        terminated = at_goal(p, new)
        reward = jnp.where(terminated, 100.0, 0.0) - a**2 * 0.1
        return state.replace(
            pipeline_state=new,
            obs=new,
            reward=reward.astype(jnp.float32),
            done=terminated.astype(jnp.float32),
        )

    @property
    def action_size(self) -> int:
        return 1


# ----------------------------------------------------------------------------- specs
def _fixed_horizon_original(env):
    """``SEALS_SPEC.gym_wrapper``: seals/MountainCar-v0 from gymnasium's MountainCar-v0
    (``envs.gymnasium_wrappers.FixedHorizonMountainCar``, imported with gymnasium only
    when an original is made)."""
    from envs.gymnasium_wrappers import FixedHorizonMountainCar

    return FixedHorizonMountainCar(env)


def _goal(obs, params: Params) -> jax.Array:
    return at_goal(params, jnp.asarray(obs, jnp.float32))


def step_cost(obs: jax.Array, *_) -> jax.Array:
    """MountainCar-v0's reward: -1 on every step."""
    return -jnp.ones(jnp.shape(obs)[:-1], jnp.float32)


def goal_reward(obs: jax.Array) -> jax.Array:
    """0 at the goal, -1 elsewhere, of states ``[..., 2]``.

    MountainCar-v0 pays -1 on every step; as a reward of the state reached this counts
    one step less on episodes that reach the goal. seals pays it for the state a step
    leaves (0 only in the absorbing goal state): summed over ``s_0 .. s_{T-1}`` it is
    seals' return exactly.
    """
    return jnp.where(_goal(obs, MountainCarParams()), 0.0, -1.0)


def seals_reward(obs: jax.Array, action: jax.Array, next_obs: jax.Array) -> jax.Array:
    """seals/MountainCar-v0's reward: -1, or 0 for a step from the absorbing goal."""
    return goal_reward(obs)


def continuous_goal_reward(obs: jax.Array) -> jax.Array:
    """100 at the goal (position >= 0.45, velocity >= 0), else 0; states ``[..., 2]``.

    The reward MountainCarContinuous-v0 pays for reaching a state; its action cost
    ``-0.1 a^2`` is left out (it is no function of the state).
    """
    return jnp.where(_goal(obs, ContinuousMountainCarParams()), 100.0, 0.0)


def continuous_reward(
    obs: jax.Array, action: jax.Array, next_obs: jax.Array
) -> jax.Array:
    """MountainCarContinuous-v0's reward of ``(obs, action [..., 1], next_obs)``: 100 on
    reaching the goal minus ``0.1 a^2`` of the unclipped action."""
    a = jnp.asarray(action, jnp.float32)[..., 0]
    return continuous_goal_reward(next_obs) - a**2 * 0.1


def energy_policy(obs: np.ndarray) -> np.ndarray:
    """Pushes in the direction of the velocity (at rest: right when left of -0.48).

    The plain rule (left at rest) swings from starts near -0.49 the long way and reaches
    the goal late or never: -133 over gymnasium seeds 100000..100099, -108 with the
    at-rest choice (the car is at rest at the start and, briefly, at the left wall).

    Args:
      obs: ``[N, 2]`` observations ``[position, velocity]``.

    Returns:
      ``[N]`` int32 actions: 2 (push right) or 0 (push left).
    """
    position, velocity = np.asarray(obs)[..., 0], np.asarray(obs)[..., 1]
    right = (velocity > 0) | ((velocity == 0) & (position < -0.48))
    return np.where(right, 2, 0).astype(np.int32)


def continuous_energy_policy(obs: np.ndarray) -> np.ndarray:
    """Full force in the direction of the velocity (-1 at rest).

    With this engine the first swing to the left is the better one from every start
    (92.1 over gymnasium seeds 100000..100099; a first push right, about 89.3).

    Args:
      obs: ``[N, 2]`` observations ``[position, velocity]``.

    Returns:
      ``[N, 1]`` float32 actions, +1 or -1.
    """
    right = np.asarray(obs)[..., 1] > 0
    return np.where(right, 1.0, -1.0)[..., None].astype(np.float32)


_COMMON = dict(
    # [position, velocity] over the whole state space.
    grid_ranges=((-1.2, 0.6), (-0.07, 0.07)),
    grid_points=64,
    slice_axes=(0, 1),
    slice_labels=("position", "velocity"),
)
_DISCRETE = dict(
    time_limit=MountainCar.max_episode_steps,
    gym_id="MountainCar-v0",
    sample_actions=lambda rng, n: rng.integers(0, 3, n).astype(np.int32),
    noop_action=1,  # no push
    state_reward=goal_reward,
    scripted_policy=energy_policy,
    **_COMMON,
)
SPEC = EnvSpec(
    name="MountainCar-v0",
    make=MountainCar,
    transition_reward=step_cost,
    # rl-zoo's settings: 16 envs x 16 steps x 3900 updates (1e6 steps), 4 epochs of 4
    # minibatches, gae_lambda 0.98, no entropy bonus, observation and reward
    # normalisation: greedy -111.3 and -110.3 (seeds 0, 1; 100 gymnasium episodes,
    # seeds 100000..), 20 s each on 2 CPU cores. (energy_policy: -108.2.)
    expert_ppo=dict(
        num_envs=16, num_steps=16, num_updates=3900, update_epochs=4,
        num_minibatches=4, gamma=0.99, gae_lambda=0.98, clip_eps=0.2, ent_coef=0.0,
        lr=3e-4, anneal_lr=True, normalize_obs=True, normalize_reward=True,
    ),
    **_DISCRETE,
)
SEALS_SPEC = EnvSpec(
    terminates=False,
    name="seals/MountainCar-v0",
    make=lambda **kwargs: MountainCar(fixed_horizon=True, **kwargs),
    gym_wrapper=_fixed_horizon_original,
    transition_reward=seals_reward,
    # Every episode lasts 200 steps, so the envs stay in phase and MountainCar-v0's
    # 16-step rollouts see one stretch of time each (greedy -131.7): whole episodes
    # instead, 16 envs x 200 steps x 312 updates (1e6 steps), 10 epochs of 16
    # minibatches: greedy -107.0 (seed 0; 100 gymnasium episodes, seeds 100000..), 29 s
    # on 2 CPU cores. (energy_policy: -108.2.)
    expert_ppo=dict(
        num_envs=16, num_steps=200, num_updates=312, update_epochs=10,
        num_minibatches=16, gamma=0.99, gae_lambda=0.98, clip_eps=0.2, ent_coef=0.0,
        lr=3e-4, anneal_lr=True, normalize_obs=True, normalize_reward=True,
    ),
    **_DISCRETE,
)
CONTINUOUS_SPEC = EnvSpec(
    name="MountainCarContinuous-v0",
    make=ContinuousMountainCar,
    time_limit=ContinuousMountainCar.max_episode_steps,
    gym_id="MountainCarContinuous-v0",
    transition_reward=continuous_reward,
    state_reward=continuous_goal_reward,
    # 16 envs x 256 steps x 488 updates (2e6 steps), 10 epochs of 16 minibatches,
    # gamma 0.9999 (the bonus is up to 999 steps away), gae_lambda 0.9, entropy 0.005,
    # initial std e^0.5 (random play with std 1.65 reaches the goal in ~4% of episodes,
    # with std 1 in ~1.5%; rl-zoo relies on gSDE instead), observation and reward
    # normalisation: greedy 96.2 and 96.1 (seeds 0, 1; 100 gymnasium episodes, seeds
    # 100000..), 41 s each on 2 CPU cores. (continuous_energy_policy: 92.1.)
    expert_ppo=dict(
        num_envs=16, num_steps=256, num_updates=488, update_epochs=10,
        num_minibatches=16, gamma=0.9999, gae_lambda=0.9, clip_eps=0.2,
        ent_coef=0.005,
        lr=3e-4, anneal_lr=True, normalize_obs=True, normalize_reward=True,
        init_log_std=0.5,
    ),
    scripted_policy=continuous_energy_policy,
    **_COMMON,
)
