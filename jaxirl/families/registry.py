"""The reward families by name and by parameter type: ``register_family``,
``get_family``, ``family_of`` (``jaxirl.families`` registers the built-in ones)."""

from __future__ import annotations

from typing import Any

from jaxirl.errors import add_to_registry
from jaxirl.families.base import RewardFamily

_FAMILIES: dict[str, RewardFamily] = {}


def register_family(family: RewardFamily, replace: bool = False) -> RewardFamily:
    """Makes a family known to ``get_family``/``family_of`` (saved rewards, ``reward``).

    Raises:
      UserError: ``family.name`` is taken and ``replace`` is not set (one line).
    """
    return add_to_registry(_FAMILIES, family.name, family, replace, "reward family",
                           "register_family")


def get_family(name: str) -> RewardFamily:
    """The family called ``name``."""
    try:
        return _FAMILIES[name]
    except KeyError:
        raise ValueError(
            f"unknown reward family {name!r}; known: {', '.join(_FAMILIES)}"
        ) from None


def family_of(params: Any) -> RewardFamily:
    """The family whose parameter type ``params`` is."""
    for family in _FAMILIES.values():
        if isinstance(params, family.params_type):
            return family
    known = ", ".join(f.params_type.__name__ for f in _FAMILIES.values())
    raise TypeError(f"params must be one of {known}; got {type(params).__name__}")
