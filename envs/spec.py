"""``EnvSpec``: everything the toolkit knows about one environment, in one value.

Each environment module (``envs/pendulum.py``, ``envs/cartpole.py``, ...) ends with its
``SPEC``; ``envs/registry.py`` lists them. Nothing in ``jaxirl/`` names an environment:
the IRL pipeline, PPO, the evaluation, the figures and the gymnasium adapter read what
they need from the spec (gymnax's ``registration.py`` plays the same role there).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from brax.envs.base import Env


def is_discrete(env: Env) -> bool:
    """Whether ``env`` takes integer actions below ``action_size``.

    An env says so with a ``discrete_actions = True`` attribute; brax's own environments
    have none and are continuous (actions in ``[-1, 1]^action_size``).
    """
    return bool(getattr(env, "discrete_actions", False))


@functools.lru_cache(maxsize=64)
def _facts_of(spec) -> tuple[bool, int, int]:
    """``(discrete, action_size, observation_size)`` of ``spec``'s environment, built
    once a spec (a brax environment loads its model when made: tens of milliseconds,
    too slow for a policy called every step)."""
    env = spec.make()
    return is_discrete(env), int(env.action_size), int(env.observation_size)


@dataclasses.dataclass(frozen=True, eq=False)
class EnvSpec:
    """One environment, as the toolkit needs it.

    Hashed and compared by identity (it holds functions and a dict), so a spec can be a
    static argument of ``jax.jit``. Only ``name``, ``make`` and ``time_limit`` are
    required (a user's own ``brax.envs.Env``): without ``gym_id`` every episode runs in
    the JAX environment; without ``state_reward`` / ``transition_reward`` / grid the
    learned reward's correlations, EPIC and reward figures are skipped; without
    ``sample_actions``, random actions are uniform over the env's actions (integers
    below ``action_size`` if ``discrete_actions``, else uniform over ``action_bounds``).

    Attributes:
      name: the registry name (``--env``).
      make: constructor of the bare ``brax.envs.Env`` (no time limit, no auto-reset);
        keyword arguments go to it (e.g. ``params=``).
      time_limit: episode length of the original (gymnasium's ``TimeLimit``; seals'
        fixed horizon).
      gym_id: the gymnasium id whose physics the port copies, or None when there is no
        gymnasium original (evaluation then runs in the JAX environment).
      gym_wrapper: applied to ``gym.make(gym_id)`` to turn it into this variant (seals'
        fixed horizon on CartPole-v1's physics), or None.
      sample_actions: ``(rng: np.random.Generator, n) -> [n, ...]`` uniform random
        actions (EPIC's action coverage, random play in parity tests).
      transition_reward: ``(obs, action, next_obs) -> [...]`` the true reward, as the
        original pays it, pure JAX.
      state_reward: ``obs [..., d] -> [...]`` the true reward as a function of the state
        alone (for correlations with a state-only learned reward, and the figures).
      grid_ranges: ``[(lo, hi)]`` per physical coordinate: the evaluation grid and the
        plotted slice cover these.
      grid_points: points per axis of the evaluation grid.
      slice_axes: the two physical coordinates of the plotted slice (the others 0).
      slice_labels: their names.
      phys_to_obs: ``phys [..., p] -> obs [..., d]`` (numpy).
      obs_to_phys: its inverse, ``obs [..., d] -> phys [..., p]`` (numpy).
      expert_ppo: ``PPOConfig`` fields of the PPO demonstrator this project trains on
        it (``python -m jaxirl.experts``; default: ``PPOConfig``'s own). How the
        benchmark's demonstrations are made, read by nothing that learns from them:
        a run's own settings are derived from the task (``jaxirl.task_settings``).
      scripted_policy: a hand-written demonstrator, ``obs [N, d] (numpy) -> actions
        [N, ...]``, that is not PPO (``jaxirl.experts --demonstrator scripted``), or
        None.
      action_bounds: ``(low, high)`` of every coordinate of a continuous action (the
        original's action space). A policy's actions are clipped to it before they
        reach the environment, as stable-baselines3 and gymnasium's ``ClipAction`` do:
        the Gaussian stays unbounded for PPO's log-probabilities, but an env that
        charges for the action (MountainCarContinuous) is never paid more than the
        bounds allow.
      terminates: whether an episode can end before its time limit (a pole that falls,
        a car at its goal). Then the IRL loop by default treats a termination as
        entering an absorbing state for the rest of the horizon and learns the
        reward's constant from it (``jaxirl.losses``; ``--absorbing``). False for
        fixed-horizon tasks (Pendulum, seals' variants), where nothing changes either
        way.
      noop_action: the discrete action that does nothing (Acrobot's zero torque,
        MountainCar's "no push"), played by the ``still`` reference policy; None where
        the action set has none (CartPole pushes left or right). Continuous actions
        need none: their still action is 0 wherever ``action_bounds`` contain it.
    """

    name: str
    make: Callable[..., Env]
    time_limit: int
    sample_actions: Callable[[np.random.Generator, int], np.ndarray] | None = None
    transition_reward: Callable[[Any, Any, Any], Any] | None = None
    state_reward: Callable[[Any], Any] | None = None
    grid_ranges: tuple[tuple[float, float], ...] | None = None
    slice_axes: tuple[int, int] = (0, 1)
    slice_labels: tuple[str, str] = ("s[0]", "s[1]")
    expert_ppo: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    gym_id: str | None = None
    gym_wrapper: Callable[[Any], Any] | None = None
    grid_points: int = 9
    phys_to_obs: Callable[[np.ndarray], np.ndarray] = lambda phys: phys
    obs_to_phys: Callable[[np.ndarray], np.ndarray] = lambda obs: obs
    scripted_policy: Callable[[np.ndarray], np.ndarray] | None = None
    action_bounds: tuple[float, float] = (-1.0, 1.0)
    terminates: bool = True
    noop_action: int | None = None

    @property
    def discrete(self) -> bool:
        """Whether its actions are integers below ``action_size``."""
        return _facts_of(self)[0]

    @property
    def action_size(self) -> int:
        """Coordinates of an action (choices of a discrete one)."""
        return _facts_of(self)[1]

    @property
    def observation_size(self) -> int:
        """Coordinates of an observation."""
        return _facts_of(self)[2]

    def random_actions(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` uniform random actions (``sample_actions``, or from the env's sizes)."""
        if self.sample_actions is not None:
            return self.sample_actions(rng, n)
        discrete, size = self.discrete, self.action_size
        if discrete:
            return rng.integers(0, size, n).astype(np.int32)
        lo, hi = self.action_bounds
        return rng.uniform(lo, hi, (n, size)).astype(np.float32)

    def still_actions(self, n: int) -> np.ndarray | None:
        """``n`` actions of the policy that does nothing (the ``still`` reference
        beside random actions: where the true reward charges for acting, it can earn
        far more than random play): the spec's ``noop_action`` for discrete actions,
        zeros for continuous ones whose bounds contain 0; None where there is no such
        action."""
        discrete, size = self.discrete, self.action_size
        if discrete:
            if self.noop_action is None:
                return None
            return np.full((n,), self.noop_action, np.int32)
        lo, hi = (np.asarray(b, np.float32) for b in self.action_bounds)
        if np.any(lo > 0) or np.any(hi < 0):
            return None
        return np.zeros((n, size), np.float32)

    @property
    def slug(self) -> str:
        """The name as a file-name part (``seals/CartPole-v0`` -> ``seals-CartPole-v0``)."""
        return self.name.replace("/", "-")

    def obs_grid(self, points_per_axis: int | None = None) -> np.ndarray:
        """A uniform grid over the physical state space, as observations ``[G, d]``."""
        n = points_per_axis or self.grid_points
        axes = [np.linspace(lo, hi, n) for lo, hi in self.grid_ranges]
        phys = np.stack(np.meshgrid(*axes, indexing="ij"), -1)
        return self.phys_to_obs(phys.reshape(-1, len(axes))).astype(np.float32)

    def obs_slice(self, n: int = 61):
        """The 2-D slice plotted: ``(obs [n, n, d], x_axis, y_axis, (x_label, y_label))``.

        The two ``slice_axes`` span their ranges; every other physical coordinate is 0.
        """
        (i, j), ranges = self.slice_axes, self.grid_ranges
        xs, ys = np.linspace(*ranges[i], n), np.linspace(*ranges[j], n)
        gx, gy = np.meshgrid(xs, ys, indexing="xy")
        phys = np.zeros(gx.shape + (len(ranges),))
        phys[..., i], phys[..., j] = gx, gy
        obs = self.phys_to_obs(phys).astype(np.float32)
        return obs, xs, ys, self.slice_labels

    def slice_coordinates(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Observations ``[N, d]`` projected onto the plotted slice's two axes."""
        phys = self.obs_to_phys(np.asarray(obs))
        return phys[..., self.slice_axes[0]], phys[..., self.slice_axes[1]]
