"""Brax-style (``brax.envs.Env``) ports of gymnasium's classic-control environments.

``make(name)`` returns the bare environment (no time limit, no auto-reset, one env);
keyword arguments add brax's training wrappers, outermost last::

    env = envs.make("Pendulum-v1", episode_length=200, batch_size=64, auto_reset=True)
    state = env.reset(jax.random.key(0))      # batched State, obs [64, 3]
    state = env.step(state, actions)          # actions [64, 1]

The ports are also registered with brax (``brax.envs.get_environment(name)``).
"""

from __future__ import annotations

import contextlib
import io

from envs import _xla_flags  # noqa: F401  (first: XLA flags before the backend starts)

# brax.envs imports MuJoCo's MJX, which prints "Failed to import warp" to stdout when
# the optional warp backend is absent; the classic-control ports never use it.
with contextlib.redirect_stdout(io.StringIO()):
    from brax import envs as brax_envs
from brax.envs.base import Env
from brax.envs.wrappers.training import AutoResetWrapper, EpisodeWrapper, VmapWrapper

from envs.cartpole import CartPole, CartPoleParams
from envs.pendulum import Pendulum, PendulumParams
from envs.wrappers import RandomAutoResetWrapper


def _seals_cartpole(**kwargs) -> CartPole:
    return CartPole(fixed_horizon=True, **kwargs)


_CONSTRUCTORS = {
    "Pendulum-v1": Pendulum,
    "CartPole-v1": CartPole,
    "seals/CartPole-v0": _seals_cartpole,
}
ENV_NAMES = tuple(_CONSTRUCTORS)
# gymnasium's TimeLimit for each (seals: its fixed horizon).
TIME_LIMITS = {"Pendulum-v1": 200, "CartPole-v1": 500, "seals/CartPole-v0": 500}
# The gymnasium id whose physics each port copies (seals' variant reuses CartPole-v1).
GYMNASIUM_IDS = {
    "Pendulum-v1": "Pendulum-v1",
    "CartPole-v1": "CartPole-v1",
    "seals/CartPole-v0": "CartPole-v1",
}

for _name, _ctor in _CONSTRUCTORS.items():
    brax_envs.register_environment(_name, _ctor)


def make(
    name: str,
    *,
    episode_length: int | None = None,
    batch_size: int | None = None,
    auto_reset: bool = False,
    reset: str = "random",
    **kwargs,
) -> Env:
    """Makes an environment, optionally wrapped with brax's training wrappers.

    Args:
      name: one of ``ENV_NAMES``.
      episode_length: time limit through brax's ``EpisodeWrapper`` (sets
        ``info["truncation"]``); ``TIME_LIMITS[name]`` is gymnasium's. None: no limit.
      batch_size: vectorise with brax's ``VmapWrapper`` (``reset`` takes one key and
        splits it); None: a single environment.
      auto_reset: reset finished environments inside ``step``.
      reset: with ``auto_reset``, ``"random"`` restarts from a fresh random state
        (``RandomAutoResetWrapper``), ``"first"`` from the env's first state (brax's
        ``AutoResetWrapper``).
      **kwargs: passed to the environment's constructor (e.g. ``params=``).

    Returns:
      A ``brax.envs.Env``.
    """
    if name not in _CONSTRUCTORS:
        raise ValueError(
            f"unknown environment {name!r}; known environments: {', '.join(ENV_NAMES)}"
        )
    if reset not in ("random", "first"):
        raise ValueError(f"reset must be 'random' or 'first', got {reset!r}")
    env = _CONSTRUCTORS[name](**kwargs)
    if episode_length is not None:
        env = EpisodeWrapper(env, int(episode_length), action_repeat=1)
    if batch_size is not None:
        env = VmapWrapper(env, batch_size=int(batch_size))
    if auto_reset:
        env = RandomAutoResetWrapper(env) if reset == "random" else AutoResetWrapper(env)
    return env


def make_training_env(name: str, batch_size: int, **kwargs) -> Env:
    """``make`` with gymnasium's time limit, ``batch_size`` envs and random auto-reset."""
    return make(
        name,
        episode_length=TIME_LIMITS.get(name),
        batch_size=batch_size,
        auto_reset=True,
        **kwargs,
    )


__all__ = [
    "ENV_NAMES",
    "GYMNASIUM_IDS",
    "TIME_LIMITS",
    "CartPole",
    "CartPoleParams",
    "Pendulum",
    "PendulumParams",
    "RandomAutoResetWrapper",
    "make",
    "make_training_env",
]
