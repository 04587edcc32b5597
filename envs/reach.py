"""Reach: a goal-reaching family whose state dimension is a parameter.

``reach/d<d>`` is a point in ``R^d`` that the agent moves toward a fixed goal;
``reach/d<d>-r<r>`` moves only ``r`` of the ``d`` coordinates, and the other ``d - r``
are distractors: drawn anew at every reset and constant within an episode, as brax
reacher's target is, and ignored by the reward. No gymnasium original: a benchmark of
how a reward's representation scales with the dimension (``benchmarks/dimension.py``),
cheap to step, with a known true reward and a known optimal controller::

    env = envs.make("reach/d16-r2")     # obs [16]: 2 controlled, 14 distractors
    state = env.reset(key)
    state = env.step(state, action)     # action [2] in [-1, 1]^2

Dynamics: ``p' = clip(p + speed * clip(a, -1, 1), -bound, bound)``; the reward of a
transition is ``-||p' - goal||``, a function of the (next) state alone; the goal is
``goal`` in every controlled coordinate; starts and distractors are uniform in
``[-1, 1]``. Fixed horizon (never terminated), so the episode's length leaks nothing.
"""

from __future__ import annotations

import re

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State
from flax import struct

from envs.actions import continuous_action
from envs.spec import EnvSpec

PREFIX = "reach/"
_NAME = re.compile(r"reach/d(\d+)(?:-r(\d+))?$")
MAX_DIM = 1024
GRID_MAX_DIM = 6


@struct.dataclass
class ReachParams:
    """The family's constants."""

    speed: float = 0.1
    goal: float = 0.5
    bound: float = 2.0


def _dynamics(params: ReachParams, pos: jax.Array, a: jax.Array) -> jax.Array:
    """The controlled coordinates after one step (``pos [r]``, ``a [r]``)."""
    step = params.speed * jnp.clip(a, -1.0, 1.0)
    return jnp.clip(pos + step, -params.bound, params.bound)


class Reach(Env):
    """A point reaching a goal in ``r`` of its ``d`` observed coordinates.

    ``pipeline_state`` and ``obs`` are the ``[d]`` state: the ``r`` controlled
    coordinates first, then the ``d - r`` distractors; an action is ``[r]``.
    """

    discrete_actions = False
    max_episode_steps = 50

    def __init__(self, dim: int = 4, relevant: int | None = None,
                 params: ReachParams | None = None):
        self.dim = int(dim)
        self.relevant = self.dim if relevant is None else int(relevant)
        if not 1 <= self.relevant <= self.dim:
            raise ValueError(f"reach needs 1 <= r <= d; got d={dim}, r={relevant}")
        self.params = ReachParams() if params is None else params
        self.name = name(self.dim, self.relevant)

    def reset(self, rng: jax.Array) -> State:
        x = jax.random.uniform(rng, (self.dim,), jnp.float32, -1.0, 1.0)
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=x, obs=x, reward=zero, done=zero)

    def step(self, state: State, action: jax.Array) -> State:
        action = continuous_action(self.name, action, "a velocity",
                                   self.relevant)
        r = self.relevant
        x = state.pipeline_state
        pos = _dynamics(self.params, x[:r], action.astype(jnp.float32))
        new = jnp.concatenate([pos, x[r:]])
        return state.replace(pipeline_state=new, obs=new,
                             reward=self.distance_reward(new), done=state.done)

    def distance_reward(self, obs: jax.Array) -> jax.Array:
        """``-||p - goal||`` of observations ``[..., d]``."""
        pos = obs[..., : self.relevant]
        return -jnp.sqrt(jnp.sum((pos - self.params.goal) ** 2, -1) + 1e-12)

    def expert(self, obs: np.ndarray) -> np.ndarray:
        """The optimal controller (full speed toward the goal, then hold it):
        observations ``[N, d]`` (numpy) to actions ``[N, r]``."""
        pos = np.asarray(obs)[:, : self.relevant]
        return np.clip((self.params.goal - pos) / self.params.speed, -1, 1).astype(
            np.float32)

    @property
    def observation_size(self) -> int:
        return self.dim

    @property
    def action_size(self) -> int:
        return self.relevant

    @property
    def backend(self) -> str:
        return "jax"


def name(dim: int, relevant: int) -> str:
    """The registry name of ``d`` coordinates of which ``r`` are relevant."""
    return f"reach/d{dim}" if relevant == dim else f"reach/d{dim}-r{relevant}"


def is_reach_name(env) -> bool:
    """Whether ``env`` is a ``reach/d<d>[-r<r>]`` environment name."""
    return isinstance(env, str) and env.startswith(PREFIX)


EXPERT_UPDATES = 300  # the PPO demonstrator's updates at r <= 16 (times expert_scale)


def expert_scale(r: int) -> int:
    """The PPO demonstrator's updates as a multiple of those at ``r <= 16``
    controlled coordinates: one more multiple for every 16 more (the variance of a
    Gaussian policy's gradient estimate grows with the action's dimension)."""
    return -(-r // 16)


def reach_spec(env_name: str) -> EnvSpec:
    """The spec of ``reach/d<d>[-r<r>]``.

    Raises:
      ValueError: the name is not of that form, or ``r > d``, or ``d > MAX_DIM``.
    """
    m = _NAME.match(env_name)
    if not m:
        raise ValueError(f"unknown environment {env_name!r}: reach environments are "
                         "named reach/d<d> or reach/d<d>-r<r> (r of the d coordinates "
                         "controlled and rewarded), e.g. reach/d16-r2")
    d = int(m.group(1))
    r = d if m.group(2) is None else int(m.group(2))
    if not 1 <= r <= d <= MAX_DIM:
        raise ValueError(f"{env_name}: needs 1 <= r <= d <= {MAX_DIM}")
    env = Reach(d, r)
    reward = env.distance_reward
    return EnvSpec(
        name=name(d, r),
        make=lambda **kw: Reach(d, r, **kw),
        time_limit=Reach.max_episode_steps,
        terminates=False,
        transition_reward=lambda obs, action, next_obs: reward(next_obs),
        state_reward=reward,
        # a grid over every coordinate: only where it stays small (3^d points)
        grid_ranges=((-1.0, 1.0),) * d if 2 <= d <= GRID_MAX_DIM else None,
        grid_points=3,
        slice_labels=("s[0]", "s[1]"),
        scripted_policy=env.expert,
        # 16 envs x 50 steps (an episode an update), gamma 0.95 for the 50-step
        # horizon, a narrow initial policy (a wide one's random walk hides the goal's
        # pull), rewards normalised.
        expert_ppo=dict(num_envs=16, num_steps=50,
                        num_updates=EXPERT_UPDATES * expert_scale(r), update_epochs=4,
                        num_minibatches=4, gamma=0.95, lr=1e-3, ent_coef=0.0,
                        init_log_std=-0.5, normalize_reward=True),
    )
