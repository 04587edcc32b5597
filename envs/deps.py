"""The toolkit's third-party packages: the bounds it declares, the versions installed,
and one ``error:`` line when a part cannot load with what is installed.

The bounds are read from ``pyproject.toml`` beside the package (a source checkout or an
editable install), else from the installed ``jaxirl`` distribution's metadata, so they
are written in one place. ``requirements/constraints.txt`` pins every package to the
versions the whole test suite last passed with (``bash .ci/deps lock``).

- ``check(dist, needed_by)``: the installed ``dist`` is within the declared bounds, or a
  ``DependencyError`` naming the package, the bounds and the installed version.
- ``load(module, dist, needed_by)``: an optional module, or that error when it is
  missing or broken.
- ``broken(needed_by, dists, e)``: the error for a third-party loader that failed.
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

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import InvalidVersion, Version

DIST = "jaxirl"
CONSTRAINTS = "requirements/constraints.txt"
# What loading a brax environment reads (brax 0.14's MJCF loader reads MjModel fields
# that MuJoCo 4 removed: pyproject.toml bounds mujoco below 4).
BRAX_STACK = ("brax", "mujoco", "mujoco-mjx")


class DependencyError(RuntimeError):
    """A package the toolkit needs is missing, outside its bounds, or broken: reported
    by the commands as one ``error:`` line, exit status 2."""


def _requirements() -> list[tuple[Requirement, str | None]]:
    """``(requirement, extra or None)`` from ``pyproject.toml`` beside the package,
    else from the installed distribution's metadata."""
    import tomllib

    path = os.path.join(os.path.dirname(os.path.dirname(__file__)), "pyproject.toml")
    try:
        with open(path, "rb") as f:
            project = tomllib.load(f)["project"]
    except (OSError, KeyError, tomllib.TOMLDecodeError):  # an installed wheel
        project = None
    if project is not None and project.get("name") == DIST:
        reqs = [(Requirement(r), None) for r in project.get("dependencies", [])]
        for extra, items in project.get("optional-dependencies", {}).items():
            reqs += [(Requirement(r), extra) for r in items]
        return reqs
    try:
        meta = metadata.metadata(DIST)
    except metadata.PackageNotFoundError:
        return []
    extras = meta.get_all("Provides-Extra") or []
    reqs = []
    for line in meta.get_all("Requires-Dist") or []:
        req = Requirement(line)
        if req.marker is None or "extra" not in str(req.marker):
            reqs.append((req, None))
        else:
            extra = next((e for e in extras if req.marker.evaluate({"extra": e})), None)
            reqs.append((req, extra))
    return reqs


@functools.cache
def declared() -> dict[str, tuple[Requirement, str | None]]:
    """jaxirl's requirements by canonical package name, each with its extra (None for
    the core dependencies); those whose marker excludes this Python are left out."""
    out = {}
    for req, extra in _requirements():
        env = {"extra": extra or ""}
        if req.marker is not None and not req.marker.evaluate(env):
            continue
        out.setdefault(canonicalize_name(req.name), (req, extra))
    return out


def installed(dist: str) -> str | None:
    """The installed version of ``dist``, or None."""
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def bounds(dist: str) -> str:
    """``dist``'s declared bounds, lower bound first (``">=3.3.0,<4"``; ``""`` for
    none or an undeclared package)."""
    entry = declared().get(canonicalize_name(dist))
    if entry is None:
        return ""
    parts = sorted(map(str, entry[0].specifier), key=lambda s: not s.startswith(">"))
    return ",".join(parts)


def extra_of(dist: str) -> str | None:
    """The extra that declares ``dist`` (None: a core dependency, or undeclared)."""
    entry = declared().get(canonicalize_name(dist))
    return entry[1] if entry else None


def install_hint(dist: str | None = None) -> str:
    """The command that installs the tested set, with ``dist``'s extra where ``dist``
    is in one (``pip install DIST`` for a package jaxirl does not declare)."""
    if dist is not None and canonicalize_name(dist) not in declared():
        return f"pip install {dist}"
    extra = extra_of(dist) if dist is not None else None
    target = f'".[{extra}]"' if extra else "."
    return f"pip install -c {CONSTRAINTS} -e {target} (in the repository's root)"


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
            f"{needed_by} needs {dist}{bounds(dist)}, which is not installed; install "
            f"the tested set: {install_hint(dist)}"
        )
    if satisfied(dist) is False:
        raise DependencyError(
            f"{needed_by} needs {dist}{bounds(dist)} (installed: {dist} {version}); "
            f"install the tested set: {install_hint(dist)}"
        )


def load(module: str, dist: str, needed_by: str) -> ModuleType:
    """Imports an optional ``module`` of package ``dist``, or raises a
    ``DependencyError`` naming the package, its bounds and the install command."""
    try:
        mod = importlib.import_module(module)
    except Exception as e:  # noqa: BLE001 - missing, or broken by an upstream release
        version = installed(dist)
        why = (f"{dist} {version} does not import ({_first_line(e)})" if version
               else "it is not installed")
        raise DependencyError(
            f"{needed_by} needs {dist}{bounds(dist)}: {why}; install it with "
            f"{install_hint(dist)}"
        ) from None
    check(dist, needed_by)
    return mod


def _first_line(e: BaseException) -> str:
    """``"AttributeError: <the message's first line>"``."""
    text = str(e).strip().splitlines()
    return f"{type(e).__name__}: {text[0]}" if text else type(e).__name__


def broken(needed_by: str, dists: tuple[str, ...], e: BaseException) -> DependencyError:
    """The error for a third-party loader that failed with ``e``: which versions of
    ``dists`` are installed, and the command that installs the tested set."""
    have = ", ".join(f"{d} {installed(d) or 'missing'}" for d in dists)
    return DependencyError(
        f"{needed_by} failed with {have} ({_first_line(e)}); install the tested set: "
        f"{install_hint()}"
    )


def pins(path: str) -> dict[str, str]:
    """A constraints file's ``name==version`` lines by canonical name."""
    out = {}
    with open(path) as f:
        for line in f:
            name, sep, version = line.split("#", 1)[0].strip().partition("==")
            if sep:
                out[canonicalize_name(name)] = version
    return out


# What ``python -m jaxirl.info`` lists first, in this order; every other declared
# package follows.
REPORTED = ("jax", "jaxlib", "brax", "mujoco", "mujoco-mjx", "flax", "optax", "chex",
            "gymnasium", "scikit-learn", "numpy")


def versions() -> list[tuple[str, str | None, str, str | None, bool | None]]:
    """``(package, installed version, declared bounds, its extra, within the bounds)``
    for the packages a bug report needs: ``REPORTED``, then every other declared one."""
    names = list(REPORTED)
    names += [n for n in declared() if n not in names]
    return [(n, installed(n), bounds(n), extra_of(n), satisfied(n)) for n in names]
