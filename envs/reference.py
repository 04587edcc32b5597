"""What the IRL evaluation needs to know of each environment's true reward and states.

Pure JAX functions of observations (the ``obs`` layout of the ports), so the learned
reward can be compared with the true one on expert states, on a grid and by EPIC.
"""

from __future__ import annotations

import functools

import jax.numpy as jnp
import numpy as np

from envs.cartpole import CartPoleParams
from envs.pendulum import angle_normalize

_CP = CartPoleParams()


def _pendulum_theta(obs):
    return jnp.arctan2(obs[..., 1], obs[..., 0])


def true_reward(name: str, obs, action, next_obs) -> jnp.ndarray:
    """The environment's reward of transitions ``(obs, action, next_obs)``.

    Args:
      name: environment name.
      obs: ``[..., d]`` observations before the step.
      action: ``[..., 1]`` torques (Pendulum) or ``[...]`` ints (CartPole).
      next_obs: ``[..., d]`` observations after the step.

    Returns:
      ``[...]`` rewards, as gymnasium (seals) pays them.
    """
    if name == "Pendulum-v1":
        u = jnp.clip(jnp.asarray(action, jnp.float32), -2.0, 2.0)[..., 0]
        th = angle_normalize(_pendulum_theta(obs))
        return -(th**2 + 0.1 * obs[..., 2] ** 2 + 0.001 * u**2)
    if name == "CartPole-v1":
        return jnp.ones(jnp.shape(obs)[:-1])
    if name == "seals/CartPole-v0":
        return state_reward(name, next_obs)
    raise ValueError(f"unknown environment {name!r}")


def state_reward(name: str, obs) -> jnp.ndarray:
    """The true reward as a function of the state alone, ``[..., d] -> [...]``.

    Pendulum: ``-(th^2 + 0.1 thdot^2)``, the action cost (at most 0.004) left out;
    CartPole-v1: the constant 1; seals/CartPole-v0: 1 while upright and in bounds.
    """
    if name == "Pendulum-v1":
        th = angle_normalize(_pendulum_theta(obs))
        return -(th**2 + 0.1 * obs[..., 2] ** 2)
    if name == "CartPole-v1":
        return jnp.ones(jnp.shape(obs)[:-1])
    if name == "seals/CartPole-v0":
        x, th = obs[..., 0], obs[..., 2]
        inside = (jnp.abs(x) <= _CP.x_threshold) & (
            jnp.abs(th) <= _CP.theta_threshold_radians
        )
        return inside.astype(jnp.float32)
    raise ValueError(f"unknown environment {name!r}")


# Ranges of the evaluation grid and of the 2-D slice plotted: Pendulum (th, thdot);
# CartPole (x, x_dot, theta, theta_dot) over the region where episodes live (theta a
# little past the 12 degree threshold, so the seals reward's edge is inside the grid).
_RANGES = {
    "Pendulum-v1": [(-np.pi, np.pi), (-8.0, 8.0)],
    "CartPole-v1": [(-2.4, 2.4), (-2.0, 2.0), (-0.25, 0.25), (-2.5, 2.5)],
}
_RANGES["seals/CartPole-v0"] = _RANGES["CartPole-v1"]


def _to_obs(name: str, phys: np.ndarray) -> np.ndarray:
    if name == "Pendulum-v1":
        th, thdot = phys[..., 0], phys[..., 1]
        return np.stack([np.cos(th), np.sin(th), thdot], -1).astype(np.float32)
    return phys.astype(np.float32)


def obs_grid(name: str, points_per_axis: int | None = None) -> np.ndarray:
    """A uniform grid over the physical state space, as observations ``[G, d]``."""
    ranges = _RANGES[name]
    n = points_per_axis or (64 if len(ranges) == 2 else 9)
    axes = [np.linspace(lo, hi, n) for lo, hi in ranges]
    phys = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, len(ranges))
    return _to_obs(name, phys)


def obs_slice(name: str, n: int = 61):
    """The 2-D slice plotted: ``(obs [n, n, d], x_axis, y_axis, (x_label, y_label))``.

    Pendulum: th x thdot; CartPole: theta x theta_dot with x = x_dot = 0.
    """
    ranges = _RANGES[name]
    if name == "Pendulum-v1":
        (a0, a1), (b0, b1) = ranges
        xs, ys = np.linspace(a0, a1, n), np.linspace(b0, b1, n)
        th, thd = np.meshgrid(xs, ys, indexing="xy")
        return _to_obs(name, np.stack([th, thd], -1)), xs, ys, ("theta", "theta_dot")
    (a0, a1), (b0, b1) = ranges[2], ranges[3]
    xs, ys = np.linspace(a0, a1, n), np.linspace(b0, b1, n)
    th, thd = np.meshgrid(xs, ys, indexing="xy")
    zero = np.zeros_like(th)
    return (
        _to_obs(name, np.stack([zero, zero, th, thd], -1)),
        xs,
        ys,
        ("theta", "theta_dot"),
    )


def sample_actions(name: str, rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` uniform random actions (the action coverage distribution of EPIC)."""
    if name == "Pendulum-v1":
        return rng.uniform(-2, 2, (n, 1)).astype(np.float32)
    return rng.integers(0, 2, n).astype(np.int32)


@functools.lru_cache(maxsize=8)
def random_transitions(
    name: str, num_envs: int = 16, num_steps: int = 128, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Transitions of a uniform random policy from fresh resets (EPIC's coverage).

    Expert transitions alone do not cover the states where rewards differ: in
    seals/CartPole-v0 the true reward is 1 on every expert state. A random policy
    falls over, so its transitions hold the states the expert avoids.

    Returns:
      ``(obs, actions, next_obs)`` numpy arrays of ``num_envs * num_steps`` rows
      (``next_obs`` is the true successor, before any auto-reset); cached, so a sweep
      that evaluates many rewards simulates (and compiles) this once.
    """
    import jax

    import envs

    rng = np.random.default_rng(seed)
    acts = sample_actions(name, rng, num_envs * num_steps)
    acts = acts.reshape((num_steps, num_envs) + acts.shape[1:])
    env = envs.make_training_env(name, num_envs)

    def step(state, a):
        nxt = env.step(state, a)
        return nxt, (state.obs, nxt.info["final_obs"])

    @jax.jit
    def run(key, acts):
        return jax.lax.scan(step, env.reset(key), acts)[1]

    obs, nxt = run(jax.random.key(seed), jnp.asarray(acts))
    def flat(x):
        x = np.asarray(x).reshape((-1,) + x.shape[2:])
        x.setflags(write=False)  # shared by the cache
        return x

    return flat(obs), flat(acts), flat(nxt)
