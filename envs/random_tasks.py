"""Held-out tasks: ``random/<seed>``, a control task drawn from a wide family.

A benchmark of defaults on tasks nobody tuned them on (``benchmarks/heldout.py``):
every seed draws a task, deterministically, with a scripted demonstrator::

    spec = envs.get_spec("random/7")      # made when first named
    spec.scripted_policy(obs)             # the demonstrator, obs [N, d] -> actions

The family (``draw(seed)`` says which member a seed is):

- **dynamics**: ``integrator`` (``p' = p + speed u``), ``double`` (``v' = (1 -
  damping) v + dt u``, ``p' = p + dt v'``) or ``pendulum`` (``double`` with a pull
  ``-stiffness sin(pi p)`` toward the nearest integer, so holding the goal needs a
  steady push; with discrete actions, at most ``HOLD_SHARE`` of one push a step in
  all), in ``n`` controlled coordinates;
- **a goal off the origin** in every controlled coordinate, fixed for the task;
- **distractors that move**: coordinates the action does not touch and the reward
  ignores, rotating in pairs at their own rates (one decays alone where their
  number is odd), drawn anew at every reset;
- **a rotated observation** on half the tasks: the physical coordinates reach the
  observation through a random orthogonal matrix, so no observed coordinate is a
  relevant one alone;
- **terminating** (the episode ends within ``SUCCESS`` of the goal in every
  coordinate's share, ``Task.radius``) or
  **fixed-horizon**, a horizon of 50 to 200 steps;
- **continuous** actions in ``[-1, 1]^n`` or **discrete** ones (``2n + 1``: nothing,
  or a push of +-1 along one coordinate), at most ``MAX_DISCRETE`` coordinates;
- a true reward ``-||p' - goal||``, with an action cost ``c ||u||^2`` on half the
  tasks (a discrete push costs ``c``);
- observation dimensions 2 to 40 in all.

The demonstrator is a clipped PD controller in the physical coordinates (with the
pull compensated), as a user's hand-written one would be; it is not optimal for the
action cost, and the normalised scores are measured against it.
"""

from __future__ import annotations

import dataclasses
import re

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State

from envs.actions import continuous_action, discrete_action
from envs.spec import EnvSpec

PREFIX = "random/"
_NAME = re.compile(r"random/(\d+)$")
DYNAMICS = ("integrator", "double", "pendulum")
MAX_OBS = 40
MAX_DISCRETE = 4
SUCCESS = 0.1
HOLD_SHARE = 0.5  # discrete actions: the steady push the goal needs, at most
DT = 0.1


@dataclasses.dataclass(frozen=True, eq=False)
class Task:
    """One drawn task (``draw(seed)``): numpy constants, fixed for every episode."""

    seed: int
    dynamics: str
    n: int  # controlled coordinates
    distractors: int
    discrete: bool
    terminates: bool
    horizon: int
    action_cost: float
    goal: np.ndarray  # [n]
    rotation: np.ndarray  # [p, p] orthogonal (identity where not rotated), p physical
    rates: np.ndarray  # [distractors // 2] rotation angles a step
    speed: float  # integrator: p' = p + speed u
    damping: float
    stiffness: float  # pendulum's pull
    gains: tuple[float, float]  # the demonstrator's (kp, kd)

    @property
    def physical(self) -> int:
        """Physical coordinates: the controlled state, then the distractors."""
        per = 1 if self.dynamics == "integrator" else 2
        return per * self.n + self.distractors

    @property
    def radius(self) -> float:
        """Where a terminating task ends: within ``SUCCESS`` of the goal a coordinate
        (``SUCCESS * sqrt(n)``)."""
        return SUCCESS * float(np.sqrt(self.n))

    def describe(self) -> dict:
        """The task's draws, as JSON (the benchmark's record)."""
        return {"seed": self.seed, "dynamics": self.dynamics, "controlled": self.n,
                "distractors": self.distractors, "obs_dim": self.physical,
                "discrete": self.discrete, "terminates": self.terminates,
                "horizon": self.horizon, "action_cost": self.action_cost,
                "rotated": bool(not np.allclose(self.rotation,
                                                np.eye(self.physical)))}


def draw(seed: int) -> Task:
    """The task of ``seed`` (the same task for the same seed, on any machine)."""
    rng = np.random.default_rng([20261223, int(seed)])
    dynamics = DYNAMICS[rng.integers(len(DYNAMICS))]
    per = 1 if dynamics == "integrator" else 2
    discrete = bool(rng.random() < 0.3)
    n_max = MAX_DISCRETE if discrete else 16
    n = int(rng.integers(1, n_max + 1))
    room = MAX_OBS - per * n
    distractors = int(rng.integers(0, room + 1)) if rng.random() < 0.5 else 0
    if per * n + distractors < 2:
        distractors = 1
    p = per * n + distractors
    rotation = np.eye(p)
    if rng.random() < 0.5:
        rotation, _ = np.linalg.qr(rng.normal(size=(p, p)))
    speed = float(rng.uniform(0.05, 0.15))
    horizon = int(rng.choice([50, 100, 200]))
    if dynamics == "integrator":  # the demonstrator must reach the goal in time
        horizon = max(horizon, int(np.ceil(3.0 / speed)))
    terminates = bool(rng.random() < 0.5)
    action_cost = float(rng.uniform(0.05, 0.2)) if rng.random() < 0.5 else 0.0
    goal = rng.uniform(-0.8, 0.8, n)
    rates = rng.uniform(0.05, 0.3, distractors // 2)
    damping, stiffness = float(rng.uniform(0.05, 0.2)), float(rng.uniform(0.2, 1.0))
    if discrete:  # one unit push a step in all: holding the goal must fit in it
        hold = float(np.abs(np.sin(np.pi * goal)).sum())
        stiffness = min(stiffness, HOLD_SHARE / max(hold, 1e-6))
    return Task(
        seed=int(seed), dynamics=dynamics, n=n, distractors=distractors,
        discrete=discrete, terminates=terminates, horizon=horizon,
        action_cost=action_cost, goal=goal, rotation=rotation, rates=rates,
        speed=speed, damping=damping, stiffness=stiffness,
        gains=(float(rng.uniform(2.0, 4.0)), float(rng.uniform(1.5, 3.0))),
    )


def _forces(task: Task, u, xp):
    """The action as a force ``[..., n]`` (discrete: a unit push on one axis)."""
    if not task.discrete:
        return xp.clip(u, -1.0, 1.0)
    axis, sign = (u - 1) // 2, 1.0 - 2.0 * ((u - 1) % 2)
    onehot = (xp.arange(task.n) == axis[..., None]).astype(np.float32)
    return onehot * xp.where(u > 0, sign, 0.0)[..., None]


def _dynamics(task: Task, x: jax.Array, f: jax.Array) -> jax.Array:
    """The physical state ``[p]`` after one step under force ``f [n]``."""
    n = task.n
    if task.dynamics == "integrator":
        pos, rest = x[:n] + task.speed * f, x[n:]
        ctrl = jnp.clip(pos, -2.0, 2.0)
    else:
        pos, vel, rest = x[:n], x[n:2 * n], x[2 * n:]
        pull = (-task.stiffness * jnp.sin(jnp.pi * pos) if task.dynamics == "pendulum"
                else 0.0)
        vel = (1.0 - task.damping) * vel + DT * (f + pull)
        ctrl = jnp.concatenate([jnp.clip(pos + DT * vel, -2.0, 2.0), vel])
    return jnp.concatenate([ctrl, _distract(task, rest)])


def _distract(task: Task, z: jax.Array) -> jax.Array:
    """Distractors after one step: pairs rotate, an odd one out decays."""
    k = len(task.rates)
    c, s = jnp.cos(task.rates), jnp.sin(task.rates)
    a, b = z[0:2 * k:2], z[1:2 * k:2]
    pairs = jnp.stack([c * a - s * b, s * a + c * b], -1).reshape(-1)
    return jnp.concatenate([pairs, 0.97 * z[2 * k:]])


class RandomTask(Env):
    """A drawn task as a ``brax.envs.Env``: ``pipeline_state`` the physical state,
    ``obs`` its rotation."""

    def __init__(self, task: Task):
        self.task = task
        self.discrete_actions = task.discrete
        self.max_episode_steps = task.horizon
        self._rot = jnp.asarray(task.rotation, jnp.float32)

    def reset(self, rng: jax.Array) -> State:
        t = self.task
        k_pos, k_rest = jax.random.split(rng)
        pos = jax.random.uniform(k_pos, (t.n,), jnp.float32, -1.0, 1.0)
        rest = jax.random.uniform(k_rest, (t.physical - t.n,), jnp.float32, -1.0, 1.0)
        if t.dynamics != "integrator":  # velocities start at rest
            rest = rest.at[: t.n].set(0.0)
        x = jnp.concatenate([pos, rest])
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=x, obs=self._rot @ x, reward=zero, done=zero)

    def step(self, state: State, action: jax.Array) -> State:
        t = self.task
        name = f"random/{t.seed}"
        if t.discrete:
            action = discrete_action(name, action, 2 * t.n + 1)
        else:
            action = continuous_action(name, action, "a force", t.n).astype(jnp.float32)
        x = _dynamics(t, state.pipeline_state, _forces(t, action, jnp))
        obs = self._rot @ x
        dist = _distance(t, x[: t.n], jnp)
        done = (jnp.maximum(state.done, (dist < t.radius).astype(jnp.float32))
                if t.terminates else state.done)
        reward = -dist - _cost(t, action, jnp)
        return state.replace(pipeline_state=x, obs=obs, reward=reward, done=done)

    @property
    def observation_size(self) -> int:
        return self.task.physical

    @property
    def action_size(self) -> int:
        return 2 * self.task.n + 1 if self.task.discrete else self.task.n

    @property
    def backend(self) -> str:
        return "jax"


def _distance(task: Task, pos, xp):
    return xp.sqrt(xp.sum((pos - task.goal) ** 2, -1) + 1e-12)


def _cost(task: Task, action, xp):
    if task.action_cost == 0.0:
        return 0.0
    if task.discrete:
        return task.action_cost * (action > 0).astype(np.float32)
    return task.action_cost * xp.sum(xp.clip(action, -1.0, 1.0) ** 2, -1)


def demonstrator(task: Task):
    """The scripted demonstrator of ``task``: observations ``[N, d]`` (numpy) to
    actions, a clipped PD controller in the physical coordinates."""
    kp, kd = task.gains

    def policy(obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, np.float64) @ task.rotation  # rotation^T obs, row-wise
        pos, n = x[:, : task.n], task.n
        err = task.goal - pos
        if task.dynamics == "integrator":
            u = err / task.speed
        else:
            vel = x[:, n:2 * n]
            u = kp * err - kd * vel
            if task.dynamics == "pendulum":
                u = u + task.stiffness * np.sin(np.pi * pos)
        u = np.clip(u, -1.0, 1.0)
        if not task.discrete:
            return u.astype(np.float32)
        axis = np.argmax(np.abs(u), 1)
        mag = u[np.arange(len(u)), axis]
        a = 1 + 2 * axis + (mag < 0)
        return np.where(np.abs(mag) < 0.2, 0, a).astype(np.int32)

    return policy


def is_random_name(env) -> bool:
    """Whether ``env`` is a ``random/<seed>`` name."""
    return isinstance(env, str) and env.startswith(PREFIX)


def random_spec(env_name: str) -> EnvSpec:
    """The spec of ``random/<seed>``.

    Raises:
      ValueError: the name is not of that form.
    """
    m = _NAME.match(env_name)
    if not m:
        raise ValueError(f"unknown environment {env_name!r}: held-out tasks are named "
                         "random/<seed>, e.g. random/7")
    task = draw(int(m.group(1)))

    def transition_reward(obs, action, next_obs):
        x = next_obs @ jnp.asarray(task.rotation, jnp.float32)
        return -_distance(task, x[..., : task.n], jnp) - _cost(task, action, jnp)

    state_reward = None
    if task.action_cost == 0.0:
        def state_reward(obs):
            x = obs @ jnp.asarray(task.rotation, jnp.float32)
            return -_distance(task, x[..., : task.n], jnp)

    return EnvSpec(
        name=f"random/{task.seed}",
        make=lambda **_: RandomTask(task),
        time_limit=task.horizon,
        terminates=task.terminates,
        transition_reward=transition_reward,
        state_reward=state_reward,
        scripted_policy=demonstrator(task),
        noop_action=0 if task.discrete else None,
    )
