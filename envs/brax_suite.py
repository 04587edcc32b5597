"""brax's own environments as ``brax/<name>`` (``brax/<name>@<backend>`` for a backend),
and its locomotion tasks on seals' terms as ``seals-brax/<name>``.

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

``seals-brax/hopper``, ``seals-brax/walker2d`` and ``seals-brax/halfcheetah`` make
seals' changes to gymnasium's MuJoCo tasks (``seals/mujoco.py``) on brax's: the x
position stays in the observation (the true reward, forward velocity less the action's
cost plus the healthy reward, is then a function of what a learned reward sees), and no
episode ends early (``terminate_when_unhealthy=False``: a fallen body plays out the
1,000 steps and is paid the healthy reward only while healthy), so that staying alive
alone earns nothing. Their default backend is ``positional``, the fastest of brax's on a
CPU for these bodies.
"""

from __future__ import annotations

import functools
import warnings

from envs import deps
from envs._process import brax_envs
from envs.spec import EnvSpec

PREFIX = "brax/"
SEALS_PREFIX = "seals-brax/"
# seals' variants: brax's keyword arguments that make them (the module docstring).
_SEALS = {
    "hopper": dict(terminate_when_unhealthy=False),
    "walker2d": dict(terminate_when_unhealthy=False),
    "halfcheetah": {},
}
SEALS_BACKEND = "positional"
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
# The locomotion experts (seals-brax/*): PPO as brax trains these bodies (thousands
# of environments in short unrolls, many minibatches, discount 0.97, learning rate
# 3e-4, a reward scale of 10), about 10M steps. Not an expert yet: on hopper the
# greedy return after 9.8M steps is 886, where standing still earns about 1,000
# (benchmarks/locomotion_expert.py; CHANGELOG.md).
_LOCOMOTION_PPO = dict(
    num_envs=2048, num_steps=20, num_updates=240, update_epochs=8, num_minibatches=32,
    gamma=0.97, gae_lambda=0.95, clip_eps=0.3, ent_coef=1e-3, lr=3e-4,
    anneal_lr=False, normalize_obs=True,
    reward_scale=10.0,
)
TIME_LIMIT = 1000
# brax's environments whose step never sets ``done`` (brax/envs/<name>.py): their
# episodes run to the time limit, so there is no absorbing state (the others end when a
# body falls or a pole tips, unless built with terminate_when_unhealthy=False).
_NEVER_END = frozenset({"reacher", "pusher", "halfcheetah", "swimmer", "humanoidstandup"})


def is_brax_name(name: object) -> bool:
    """Whether ``name`` is a ``brax/<name>[@<backend>]`` or a
    ``seals-brax/<name>[@<backend>]`` environment name."""
    return isinstance(name, str) and name.startswith((PREFIX, SEALS_PREFIX))


def default_backend(env_name: str) -> str:
    """The backend of ``brax/<env_name>`` without an ``@<backend>``."""
    return _DEFAULT_BACKENDS.get(env_name, DEFAULT_BACKEND)


def parse(name: str) -> tuple[str, str]:
    """``brax/<env>[@<backend>]`` or ``seals-brax/<env>[@<backend>]`` ->
    ``(env, backend)``.

    Raises:
      ValueError: for an environment brax does not have (or has no seals variant of)
        or an unknown backend.
    """
    seals = name.startswith(SEALS_PREFIX)
    env_name, _, backend = name[len(SEALS_PREFIX if seals else PREFIX):].partition("@")
    backend = backend or (SEALS_BACKEND if seals else default_backend(env_name))
    known = sorted(n for n, cls in brax_envs._envs.items()
                   if cls.__module__.startswith("brax."))  # not the ports registered there
    if seals and env_name not in _SEALS:
        raise ValueError(
            f"seals-brax has no environment {env_name!r}; its environments: "
            f"{', '.join(_SEALS)}"
        )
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
    """The spec of ``brax/<env>[@<backend>]`` or ``seals-brax/<env>[@<backend>]`` (see
    the module docstring)."""
    env_name, backend = parse(name)
    seals = name.startswith(SEALS_PREFIX)
    variant = ({**_SEALS[env_name], "exclude_current_positions_from_observation": False}
               if seals else {})

    def load(**kwargs):
        kwargs = {**variant, **kwargs}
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
        expert_ppo=_LOCOMOTION_PPO if seals else _PPO.get(env_name, _PPO["default"]),
        terminates=not seals and env_name not in _NEVER_END,
    )
