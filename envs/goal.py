"""Goal: a point reaching a target drawn anew every episode, the target observed.

Most reaching and manipulation tasks draw a target at every reset and put it in the
observation (brax's reacher and pusher, fetch, any goal-conditioned policy): the reward
that matters is a function of a relation between coordinates (the point to the
target), not of where the expert's states lie. ``goal/d<n>`` is the smallest such task
whose dimension is a parameter::

    env = envs.make("goal/d3")        # obs [6]: the point p [3], the target g [3]
    env = envs.make("goal/d3-rel")    # obs [9]: p, g and the relation g - p [3]
    env = envs.make("goal/d3-cost")   # the true reward also charges for the action

Dynamics: ``p' = clip(p + speed * clip(a, -1, 1), -bound, bound)``, ``a [n]``; the
target ``g`` and the start ``p`` are uniform in ``[-1, 1]^n`` at every reset, ``g``
constant within an episode. The true reward of a transition is ``-||p' - g||``, less
``COST ||a||^2`` with ``-cost``. Fixed horizon (never terminated). The demonstrator
goes at full speed toward the target, then holds it (optimal without the action cost;
not for it, and the normalised scores are measured against it).
"""

from __future__ import annotations

import re

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State

from envs.actions import continuous_action
from envs.spec import EnvSpec

PREFIX = "goal/"
_NAME = re.compile(r"goal/d(\d+)(-rel)?(-cost)?$")
MAX_DIM = 256
SPEED = 0.1
BOUND = 2.0
COST = 0.1
HORIZON = 50


class Goal(Env):
    """A point in ``R^n`` and a target drawn at every reset, both observed.

    ``pipeline_state`` is ``[2n]``: the point, then the target; ``obs`` adds the
    relation ``g - p`` where ``relation`` is set. An action is ``[n]``.
    """

    discrete_actions = False
    max_episode_steps = HORIZON

    def __init__(self, dim: int = 2, relation: bool = False, cost: bool = False):
        self.dim, self.relation, self.cost = int(dim), bool(relation), bool(cost)
        self.name = name(self.dim, self.relation, self.cost)

    def _obs(self, x: jax.Array) -> jax.Array:
        if not self.relation:
            return x
        n = self.dim
        return jnp.concatenate([x, x[..., n:] - x[..., :n]], -1)

    def reset(self, rng: jax.Array) -> State:
        x = jax.random.uniform(rng, (2 * self.dim,), jnp.float32, -1.0, 1.0)
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=x, obs=self._obs(x), reward=zero, done=zero)

    def step(self, state: State, action: jax.Array) -> State:
        a = continuous_action(self.name, action, "a velocity", self.dim)
        a = jnp.clip(a.astype(jnp.float32), -1.0, 1.0)
        x, n = state.pipeline_state, self.dim
        pos = jnp.clip(x[:n] + SPEED * a, -BOUND, BOUND)
        new = jnp.concatenate([pos, x[n:]])
        obs = self._obs(new)
        return state.replace(pipeline_state=new, obs=obs,
                             reward=self.transition_reward(state.obs, a, obs),
                             done=state.done)

    def distance_reward(self, obs: jax.Array) -> jax.Array:
        """``-||p - g||`` of observations ``[..., d]``."""
        n = self.dim
        gap = obs[..., n: 2 * n] - obs[..., :n]
        return -jnp.sqrt(jnp.sum(gap**2, -1) + 1e-12)

    def transition_reward(self, obs, action, next_obs) -> jax.Array:
        """The true reward: ``-||p' - g||``, less ``COST ||a||^2`` with ``cost``."""
        r = self.distance_reward(next_obs)
        if self.cost:
            a = jnp.clip(jnp.asarray(action, jnp.float32), -1.0, 1.0)
            r = r - COST * jnp.sum(a**2, -1)
        return r

    def expert(self, obs: np.ndarray) -> np.ndarray:
        """Full speed toward the target, then hold it: ``[N, d]`` to ``[N, n]``."""
        obs, n = np.asarray(obs), self.dim
        return np.clip((obs[:, n: 2 * n] - obs[:, :n]) / SPEED, -1, 1).astype(np.float32)

    observation_size = property(lambda self: (3 if self.relation else 2) * self.dim)
    action_size = property(lambda self: self.dim)
    backend = property(lambda self: "jax")


def name(dim: int, relation: bool = False, cost: bool = False) -> str:
    """The registry name of an ``n``-D point and target."""
    return f"goal/d{dim}" + ("-rel" if relation else "") + ("-cost" if cost else "")


def is_goal_name(env) -> bool:
    """Whether ``env`` is a ``goal/d<n>[-rel][-cost]`` name."""
    return isinstance(env, str) and env.startswith(PREFIX)


def goal_spec(env_name: str) -> EnvSpec:
    """The spec of ``goal/d<n>[-rel][-cost]``.

    Raises:
      ValueError: the name is not of that form, or ``n`` is not in ``1..MAX_DIM``.
    """
    m = _NAME.match(env_name)
    if not m:
        raise ValueError(f"unknown environment {env_name!r}: goal environments are "
                         "named goal/d<n>[-rel][-cost], e.g. goal/d3-rel")
    n, relation, cost = int(m.group(1)), m.group(2) is not None, m.group(3) is not None
    if not 1 <= n <= MAX_DIM:
        raise ValueError(f"{env_name}: needs 1 <= n <= {MAX_DIM}")
    env = Goal(n, relation, cost)
    return EnvSpec(
        name=env.name,
        make=lambda **_: Goal(n, relation, cost),
        time_limit=HORIZON,
        terminates=False,
        transition_reward=env.transition_reward,
        state_reward=None if cost else env.distance_reward,
        scripted_policy=env.expert,
    )
