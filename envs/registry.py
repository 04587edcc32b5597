"""The registry: every environment the toolkit runs, by name, validated in one place.

Adding an environment is its module (a ``brax.envs.Env`` and its ``EnvSpec``) and one
line in the tuple below; ``register`` adds one at run time (a user's own), and
``get_spec`` also takes a ``brax.envs.Env`` object with no entry at all.
"""

from __future__ import annotations

from brax.envs.base import Env

from envs import (
    acrobot,
    brax_suite,
    cartpole,
    goal,
    mountain_car,
    pendulum,
    random_tasks,
    reach,
)
from envs._process import brax_envs
from envs.spec import EnvSpec

_SPECS: dict[str, EnvSpec] = {}


def register(spec: EnvSpec, replace: bool = False) -> EnvSpec:
    """Adds an environment, here and in brax's registry; returns it.

    Raises:
      ValueError: ``spec.name`` is taken and ``replace`` is not set (one line).
    """
    if spec.name in _SPECS and not replace:
        raise ValueError(f"environment {spec.name!r} is already registered; "
                         "register(spec, replace=True) replaces it")
    _SPECS[spec.name] = spec
    brax_envs.register_environment(spec.name, spec.make)
    return spec


for _spec in (
    pendulum.SPEC, cartpole.SPEC, cartpole.SEALS_SPEC, acrobot.SPEC,
    mountain_car.SPEC, mountain_car.CONTINUOUS_SPEC, mountain_car.SEALS_SPEC,
):
    register(_spec)


# The families whose members are made when first named: (is it a member's name, the
# member's spec); brax's own environments as brax/<name>[@backend], their locomotion
# tasks on seals' terms as seals-brax/<name>[@backend].
_FAMILIES = (
    (brax_suite.is_brax_name, brax_suite.brax_spec),
    (reach.is_reach_name, reach.reach_spec),
    (goal.is_goal_name, goal.goal_spec),
    (random_tasks.is_random_name, random_tasks.random_spec),
)


def env_names() -> tuple[str, ...]:
    """The registered names, in registration order."""
    return tuple(_SPECS)


_WRAPPED: dict[int, tuple[Env, EnvSpec]] = {}


def spec_of_env(env: Env) -> EnvSpec:
    """A minimal spec of a user's own ``brax.envs.Env`` object (no registry entry):
    its class name, the object itself as constructor, ``env.max_episode_steps`` (or
    1000) as time limit; one spec per object, so compiled programs are shared."""
    if id(env) not in _WRAPPED:
        limit = int(getattr(env, "max_episode_steps", 1000))
        spec = EnvSpec(name=type(env).__name__, make=lambda **_: env, time_limit=limit)
        _WRAPPED[id(env)] = (env, spec)  # the env is kept alive with its id
    return _WRAPPED[id(env)][1]


def get_spec(env: str | EnvSpec | Env) -> EnvSpec:
    """The spec of a registered name; a spec passes through, a ``brax.envs.Env`` object
    gets a minimal one (``spec_of_env``).

    Raises:
      ValueError: naming the unknown environment and the known ones (``brax/<name>``
        for brax's own environments, ``brax/<name>@<backend>`` for a backend).
    """
    if isinstance(env, EnvSpec):
        return env
    if isinstance(env, Env):
        return spec_of_env(env)
    if isinstance(env, str) and env not in _SPECS:  # a family's, made when first named
        for is_member, member_spec in _FAMILIES:
            if is_member(env):
                spec = member_spec(env)  # one spec a member, however it is spelled
                return _SPECS.get(spec.name) or register(spec)
    try:
        return _SPECS[env]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown environment {env!r}; known environments: {', '.join(_SPECS)}, "
            "brax's as brax/<name>[@backend] (seals' locomotion terms: "
            "seals-brax/hopper, walker2d, halfcheetah), reach/d<d>[-r<r>], "
            "goal/d<n>[-rel][-cost] "
            "and the held-out tasks random/<seed>"
        ) from None
