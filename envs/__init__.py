"""Brax-style (``brax.envs.Env``) environments and their specs.

``make(name)`` returns the bare environment (no time limit, no auto-reset, one env);
keyword arguments add brax's training wrappers, outermost last::

    env = envs.make("Pendulum-v1", episode_length=200, batch_size=64, auto_reset=True)
    state = env.reset(jax.random.key(0))      # batched State, obs [64, 3]
    state = env.step(state, actions)          # actions [64, 1]

Everything else the toolkit knows about an environment is its ``EnvSpec``
(``get_spec(name)``; ``envs/registry.py`` lists them). The ports are also registered
with brax (``brax.envs.get_environment(name)``). Importing this package first runs
``envs/_process.py``, the one place with process-wide side effects.
"""

from __future__ import annotations

# First, before brax or JAX's backend: the process-wide side effects (envs/_process.py).
from envs._process import cache_root, compile_cache_dir, disable_compile_cache

# isort: split
import numpy as np  # noqa: E402
from brax.envs.base import Env  # noqa: E402
from brax.envs.wrappers.training import (  # noqa: E402
    AutoResetWrapper,
    EpisodeWrapper,
    VmapWrapper,
)

from envs.cartpole import CartPole, CartPoleParams  # noqa: E402
from envs.pendulum import Pendulum, PendulumParams  # noqa: E402
from envs.registry import env_names, get_spec, register  # noqa: E402
from envs.spec import EnvSpec, is_discrete  # noqa: E402
from envs.wrappers import ClipActionWrapper, RandomAutoResetWrapper  # noqa: E402


def make(
    env: str | EnvSpec,
    *,
    episode_length: int | None = None,
    batch_size: int | None = None,
    auto_reset: bool = False,
    reset: str = "random",
    clip_actions: bool = False,
    **kwargs,
) -> Env:
    """Makes an environment, optionally wrapped with brax's training wrappers.

    Args:
      env: a registered name (``env_names()``) or an ``EnvSpec``.
      episode_length: time limit through brax's ``EpisodeWrapper`` (sets
        ``info["truncation"]``); the spec's ``time_limit`` is the original's. None: no
        limit.
      batch_size: vectorise with brax's ``VmapWrapper`` (``reset`` takes one key and
        splits it); None: a single environment.
      auto_reset: reset finished environments inside ``step``.
      reset: with ``auto_reset``, ``"random"`` restarts from a fresh random state
        (``RandomAutoResetWrapper``), ``"first"`` from the env's first state (brax's
        ``AutoResetWrapper``).
      clip_actions: clip continuous actions to the spec's ``action_bounds`` first
        (``ClipActionWrapper``, innermost).
      **kwargs: passed to the environment's constructor (e.g. ``params=``).

    Returns:
      A ``brax.envs.Env``.
    """
    spec = get_spec(env)
    if reset not in ("random", "first"):
        raise ValueError(f"reset must be 'random' or 'first', got {reset!r}")
    out = spec.make(**kwargs)
    if clip_actions and not is_discrete(out):
        out = ClipActionWrapper(out, *spec.action_bounds)
    if episode_length is not None:
        out = EpisodeWrapper(out, int(episode_length), action_repeat=1)
    if batch_size is not None:
        out = VmapWrapper(out, batch_size=int(batch_size))
    if auto_reset:
        out = RandomAutoResetWrapper(out) if reset == "random" else AutoResetWrapper(out)
    return out


def make_training_env(env: str | EnvSpec, batch_size: int, **kwargs) -> Env:
    """``make`` with the original's time limit, ``batch_size`` envs, random auto-reset
    and actions clipped to the spec's bounds."""
    return make(
        env,
        episode_length=get_spec(env).time_limit,
        batch_size=batch_size,
        auto_reset=True,
        clip_actions=True,
        **kwargs,
    )


def start_obs(env: str | EnvSpec, n: int = 1024, seed: int = 0) -> np.ndarray:
    """``[n, d]`` float64 start observations (``reset`` of ``n`` keys): where every
    learner begins."""
    import jax

    base = get_spec(env).make()
    obs = jax.jit(jax.vmap(base.reset))(jax.random.split(jax.random.key(seed), n)).obs
    return np.asarray(obs, np.float64)


def start_obs_std(env: str | EnvSpec, n: int = 1024, seed: int = 0) -> np.ndarray:
    """``[d]`` float64 standard deviation of ``n`` start observations (``start_obs``).

    ``jaxirl``'s reward features are never narrower than a fraction of it
    (``RunConfig.scale_floor``). 0 in a coordinate the reset does not randomise.
    """
    return start_obs(env, n, seed).std(axis=0)


__all__ = [
    "start_obs",
    "cache_root",
    "compile_cache_dir",
    "disable_compile_cache",
    "CartPole",
    "CartPoleParams",
    "ClipActionWrapper",
    "EnvSpec",
    "Pendulum",
    "PendulumParams",
    "RandomAutoResetWrapper",
    "env_names",
    "get_spec",
    "is_discrete",
    "make",
    "make_training_env",
    "start_obs_std",
    "register",
]
