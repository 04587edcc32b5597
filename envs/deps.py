"""The toolkit's third-party packages: the bounds it declares, the versions installed,
and one ``error:`` line when a part cannot load with what is installed.

The bounds are read from the installed ``jaxirl`` distribution (``pyproject.toml``'s
dependencies and extras), or from ``pyproject.toml`` itself when the source tree runs
uninstalled, so they are written in one place. ``requirements/constraints.txt`` pins
every package to the versions the test suite last passed with.

- ``check(dist, needed_by)``: the installed ``dist`` is within the declared bounds, or a
  ``DependencyError`` naming the package, the bounds and the installed version.
- ``load(module, dist, needed_by)``: an optional module, or that error when it is
  missing or broken.
- ``versions()``: what ``python -m jaxirl.info`` prints.

The commands report a ``DependencyError`` as one ``error:`` line with exit status 2
(``jaxirl.errors.USER_ERRORS``).
"""

from __future__ import annotations

import functools
import importlib
import os
from importlib import metadata
from types import ModuleType

from packaging.requirements import InvalidRequirement, Requirement
from packaging.utils import canonicalize_name
from packaging.version import InvalidVersion, Version

DIST = "jaxirl"
CONSTRAINTS = "requirements/constraints.txt"


class DependencyError(RuntimeError):
    """A package the toolkit needs is missing, outside its bounds, or broken: reported
    by the commands as one ``error:`` line, exit status 2."""


def install_hint(dist: str | None = None) -> str:
    """The command that installs the tested set, with ``dist``'s extra where ``dist``
    is in one (``pip install DIST`` for a package jaxirl does not declare)."""
    if dist is not None and canonicalize_name(dist) not in declared():
        return f"pip install {dist}"
    extra = _extra(dist) if dist is not None else None
    target = f'".[{extra}]"' if extra else "."
    return f"pip install -c {CONSTRAINTS} -e {target}"


def _pyproject_requirements() -> list[str]:
    """``pyproject.toml``'s dependencies, extras as ``; extra == "x"`` markers."""
    import tomllib

    path = os.path.join(os.path.dirname(os.path.dirname(__file__)), "pyproject.toml")
    try:
        with open(path, "rb") as f:
            project = tomllib.load(f)["project"]
    except (OSError, KeyError, tomllib.TOMLDecodeError):
        return []
    reqs = list(project.get("dependencies", []))
    for extra, items in project.get("optional-dependencies", {}).items():
        reqs += [f'{r}; extra == "{extra}"' for r in items]
    return reqs


@functools.cache
def declared() -> dict[str, tuple[Requirement, str | None]]:
    """jaxirl's requirements by canonical package name, each with its extra (None for
    the core dependencies)."""
    try:
        lines = metadata.requires(DIST) or []
    except metadata.PackageNotFoundError:  # the source tree, not installed
        lines = _pyproject_requirements()
    out = {}
    for line in lines:
        try:
            req = Requirement(line)
        except InvalidRequirement:  # pragma: no cover - metadata pip accepted
            continue
        extra = None
        if req.marker is not None and "extra" in str(req.marker):
            extra = next((e for e in _extras(line) if req.marker.evaluate(
                {"extra": e})), None)
        out.setdefault(canonicalize_name(req.name), (req, extra))
    return out


def _extras(line: str) -> list[str]:
    """The extra names a requirement line's marker mentions."""
    _, _, marker = line.partition(";")
    parts = marker.replace("'", '"').split('"')
    return [parts[i] for i in range(1, len(parts), 2)]


def installed(dist: str) -> str | None:
    """The installed version of ``dist``, or None."""
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def wanted(dist: str) -> str:
    """``dist`` with its declared bounds (``"mujoco>=3.3,<4"``), or the bare name."""
    entry = declared().get(canonicalize_name(dist))
    if entry is None or not str(entry[0].specifier):
        return dist
    parts = sorted(map(str, entry[0].specifier), key=lambda s: not s.startswith(">"))
    return f"{dist}{','.join(parts)}"  # lower bound first


def _extra(dist: str) -> str | None:
    entry = declared().get(canonicalize_name(dist))
    return entry[1] if entry else None


def satisfied(dist: str) -> bool | None:
    """Whether the installed ``dist`` is within the declared bounds (None: not
    installed, or not a declared package)."""
    version = installed(dist)
    entry = declared().get(canonicalize_name(dist))
    if version is None or entry is None:
        return None
    try:
        return entry[0].specifier.contains(Version(version), prereleases=True)
    except InvalidVersion:  # pragma: no cover - a local build's odd version string
        return None


def check(dist: str, needed_by: str) -> None:
    """Raises a ``DependencyError`` if ``dist`` is missing or outside its bounds.

    Args:
      dist: the package's distribution name (``"mujoco"``).
      needed_by: what needs it, for the message (``"brax/reacher"``).
    """
    version = installed(dist)
    if version is None:
        raise DependencyError(
            f"{needed_by} needs {wanted(dist)}, which is not installed; install the "
            f"tested set: {install_hint(dist)}"
        )
    if satisfied(dist) is False:
        raise DependencyError(
            f"{needed_by} needs {wanted(dist)} (installed: {dist} {version}); install "
            f"the tested set: {install_hint(dist)}"
        )


def load(module: str, dist: str, needed_by: str) -> ModuleType:
    """Imports an optional ``module`` of package ``dist``, or raises a
    ``DependencyError`` naming the package, its bounds and the install command."""
    try:
        mod = importlib.import_module(module)
    except ImportError as e:
        version = installed(dist)
        why = (f"{dist} {version} does not import ({_first_line(e)})" if version
               else "it is not installed")
        raise DependencyError(
            f"{needed_by} needs {wanted(dist)}: {why}; install it with "
            f"{install_hint(dist)}"
        ) from None
    check(dist, needed_by)
    return mod


def _first_line(e: BaseException) -> str:
    text = str(e).strip().splitlines()
    return f"{type(e).__name__}: {text[0]}" if text else type(e).__name__


def broken(needed_by: str, dists: tuple[str, ...], e: BaseException) -> DependencyError:
    """The error for a third-party loader that failed with ``e`` although every one of
    ``dists`` is within bounds: which versions were installed, and the tested set."""
    have = ", ".join(f"{d} {installed(d) or 'missing'}" for d in dists)
    return DependencyError(
        f"{needed_by} failed with {have} ({_first_line(e)}); install the tested set: "
        f"{install_hint()}"
    )


# What ``python -m jaxirl.info`` lists first, in this order; every other declared
# package follows.
REPORTED = ("jax", "jaxlib", "brax", "mujoco", "mujoco-mjx", "flax", "optax", "chex",
            "gymnasium", "scikit-learn", "numpy")


def versions() -> list[tuple[str, str | None, str, str | None, bool | None]]:
    """``(package, installed version, declared bounds, its extra, within the bounds)``
    for the packages a bug report needs: ``REPORTED``, then every other declared one."""
    names = list(REPORTED)
    for name in declared():
        if name not in names:
            names.append(name)
    return [(n, installed(n), wanted(n)[len(n):], _extra(n), satisfied(n))
            for n in names]
