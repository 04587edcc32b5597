"""brax's own environments as ``brax/<name>`` (``brax/<name>@<backend>`` for a backend).

There is no gymnasium original: the expert, the demonstrations and every evaluation run
in the JAX environment itself, and the true reward is the environment's own. A spec is
made the first time its name is asked for (``envs.get_spec``) and registered then.

The default backend is ``spring``: on a CPU it steps these environments faster than
``positional`` and ``generalized`` and its PPO experts train fastest
(``benchmarks/brax_backends.py``; the figures are in CHANGELOG.md). ``inverted_pendulum``
defaults to ``positional`` (``default_backend``): with spring's physics, PPO's
balancing policies swing the cart along the slider in growing swings and fall after
600-900 steps on about half of the seeds; with positional's, every seed balances for
all 1000.
"""

from __future__ import annotations

import functools
import warnings

from envs import deps
from envs._process import brax_envs
from envs.spec import EnvSpec

PREFIX = "brax/"
BACKENDS = ("spring", "positional", "generalized")
DEFAULT_BACKEND = "spring"
# Where spring holds PPO back (the module docstring; 1.5x the training time, every seed
# an expert instead of half of them).
_DEFAULT_BACKENDS = {"inverted_pendulum": "positional"}

# PPO settings (continuous actions, running observation statistics) that make an expert
# of brax's balancing tasks in under a minute on the CPU (gamma 0.995: with 0.99 the
# inverted pendulum's expert drifts off in one episode in ten); names not listed get the
# default.
_PPO = {
    "default": dict(
        num_envs=16, num_steps=128, num_updates=300, update_epochs=4, num_minibatches=4,
        gamma=0.995, gae_lambda=0.95, clip_eps=0.2, ent_coef=0.0, lr=1e-3,
        anneal_lr=True, normalize_obs=True,
        reward_scale=0.1,
    ),
}
TIME_LIMIT = 1000
# brax's environments whose step never sets ``done`` (brax/envs/<name>.py): their
# episodes run to the time limit, so there is no absorbing state (the others end when a
# body falls or a pole tips, unless built with terminate_when_unhealthy=False).
_NEVER_END = frozenset({"reacher", "pusher", "halfcheetah", "swimmer", "humanoidstandup"})


def is_brax_name(name: object) -> bool:
    """Whether ``name`` is a ``brax/<name>[@<backend>]`` environment name."""
    return isinstance(name, str) and name.startswith(PREFIX)


def default_backend(env_name: str) -> str:
    """The backend of ``brax/<env_name>`` without an ``@<backend>``."""
    return _DEFAULT_BACKENDS.get(env_name, DEFAULT_BACKEND)


def parse(name: str) -> tuple[str, str]:
    """``brax/<env>[@<backend>]`` -> ``(env, backend)``.

    Raises:
      ValueError: for an environment brax does not have or an unknown backend.
    """
    env_name, _, backend = name[len(PREFIX):].partition("@")
    backend = backend or default_backend(env_name)
    known = sorted(n for n, cls in brax_envs._envs.items()
                   if cls.__module__.startswith("brax."))  # not the ports registered there
    if env_name not in known:
        raise ValueError(
            f"brax has no environment {env_name!r}; brax's environments: "
            f"{', '.join(known)}"
        )
    if backend not in BACKENDS:
        raise ValueError(
            f"unknown brax backend {backend!r} in {name!r}; known: {', '.join(BACKENDS)}"
        )
    return env_name, backend


def brax_spec(name: str) -> EnvSpec:
    """The spec of ``brax/<env>[@<backend>]`` (see the module docstring)."""
    env_name, backend = parse(name)

    def load(**kwargs):
        for dist in deps.BRAX_STACK:  # brax's MJCF loader reads MuJoCo's model structs
            deps.check(dist, name)
        with warnings.catch_warnings():  # brax's "not actively maintained" notice
            warnings.filterwarnings("ignore", message="Brax System", category=UserWarning)
            try:
                return brax_envs.get_environment(env_name, backend=backend, **kwargs)
            except (AttributeError, ImportError) as e:  # a name an upstream release
                # removed, within the bounds (any other error keeps its traceback)
                raise deps.broken(f"brax's loader of {name}", deps.BRAX_STACK,
                                  e) from None

    build = functools.cache(load)  # loading the system costs a second: once a process

    def make(**kwargs):
        return load(**kwargs) if kwargs else build()

    return EnvSpec(
        name=name,
        make=make,
        time_limit=TIME_LIMIT,
        expert_ppo=_PPO.get(env_name, _PPO["default"]),
        terminates=env_name not in _NEVER_END,
    )
