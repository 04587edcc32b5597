"""Sphinx configuration of the jaxirl documentation.

Sphinx with MyST (the pages are Markdown) and the furo theme, as gymnasium and Minari
build theirs. The API reference is generated from the docstrings by ``sphinx.ext.autodoc``
(Google style, read by ``sphinx.ext.napoleon``); nothing is fetched from the network
(no intersphinx), so references to other projects' objects are plain text.

Build (warnings are errors)::

    pip install -e ".[docs]"
    python -m sphinx -W --keep-going -b html docs docs/_build/html

``results.md`` and ``benchmarks.md`` are written by ``benchmarks/render.py`` from
``benchmarks/results/*.json``; the other pages are written by hand.
"""

from __future__ import annotations

import importlib
import inspect
import os
import re
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)  # the checkout's jaxirl and envs, installed or not

project = "jaxirl"
author = "the jaxirl authors"
copyright = "the jaxirl authors"
version = release = "0.1.0"

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
]
source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "examples"]

# MyST: ``{ref}``/``{doc}`` roles, ``:::`` fences for directives, anchors on ##/### so
# ``[text](page.md#heading)`` resolves (and warns when it does not).
myst_enable_extensions = ["colon_fence", "deflist"]
myst_heading_anchors = 3

# A reference that resolves nowhere is a warning, so ``-W`` fails the build on it.
# Names from other projects (jax, numpy, brax, flax, ...) cannot resolve without
# intersphinx (no network); only references into jaxirl and envs must.
nitpicky = True
nitpick_ignore_regex = [
    (r"py:.*", r"(?!(jaxirl|envs)(\.|$)).*"),
    (r"py:.*", r"(jaxirl|envs)(\.\w+)*\.[A-Z]"),  # a TypeVar in a signature
]

html_theme = "furo"
html_title = "jaxirl"
pygments_style = "sphinx"

# autodoc + napoleon (Google-style docstrings, "Attributes:" as fields of the class).
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_typehints_format = "short"
autodoc_preserve_defaults = True
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_ivar = True
napoleon_use_rtype = False

#: The command-line front ends: documented on the commands page, not in the API.
CLI_MODULES = ("jaxirl.cli", "jaxirl.console", "jaxirl.info", "jaxirl.sweep",
               "jaxirl.train")


def api_modules() -> list[str]:
    """The modules the API reference lists (its ``automodule`` directives)."""
    out = []
    api = os.path.join(os.path.dirname(os.path.abspath(__file__)), "api")
    for name in sorted(os.listdir(api)):
        if name.endswith(".md"):
            with open(os.path.join(api, name), encoding="utf-8") as f:
                out += re.findall(r"^\.\. automodule:: (\S+)$", f.read(),
                                  re.MULTILINE)
    return out


def public_names(module) -> list[str]:
    """A module's public functions and classes: those in ``__all__`` where it has one,
    else those without a leading underscore that it defines itself."""
    if hasattr(module, "__all__"):
        names = list(module.__all__)
    else:
        names = [n for n, obj in vars(module).items() if not n.startswith("_")
                 and getattr(obj, "__module__", None) == module.__name__]
    return [n for n in names
            if inspect.isfunction(getattr(module, n)) or inspect.isclass(getattr(module, n))]


_API = set()
_CURRENT = {"module": None}


def _defined_elsewhere(obj, here: str) -> str | None:
    """The API module that defines ``obj``, when it is not ``here``."""
    home = getattr(obj, "__module__", None)
    if (inspect.isfunction(obj) or inspect.isclass(obj)) and home != here and home in _API:
        return home
    return None


def _module_docstring(app, what, name, obj, options, lines):
    """Remember which module autodoc documents, and list under it the names it
    re-exports (documented once, where they are defined), with links."""
    if what != "module":
        return
    _CURRENT["module"] = name
    links = []
    for n in getattr(obj, "__all__", ()):
        home = _defined_elsewhere(getattr(obj, n, None), name)
        if home is not None:
            links.append(f":py:obj:`~{home}.{n}`")
    if links:
        lines += ["", "Also here (defined elsewhere): " + ", ".join(links) + "."]


def _skip_member(app, what, name, obj, skip, options):
    """Document a function or class only in the module that defines it, and leave out
    NamedTuple fields (their docstring is ``Alias for field number N``; the class's
    ``Attributes:`` section describes them)."""
    if what == "module" and _defined_elsewhere(obj, _CURRENT["module"]):
        return True
    doc = getattr(obj, "__doc__", None) or ""
    if what == "class" and doc.startswith("Alias for field number"):
        return True
    return None


def _lookup(target: str):
    """The object a dotted name ``package.module.attr...`` names, or None."""
    parts = target.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        try:
            for attr in parts[i:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return None
        return obj
    return None


def _via_home(app, env, node, contnode):
    """Resolve a Python reference through a re-export (``jaxirl.make_irl``, or
    ``RBFParams`` read in ``jaxirl.reward``) to where the object is documented."""
    if node.get("refdomain") != "py":
        return None
    target = node.get("reftarget", "")
    module = node.get("py:module")
    for name in ([f"{module}.{target}"] if module else []) + [target]:
        obj = _lookup(name) if name.split(".")[0] in ("jaxirl", "envs") else None
        home, qual = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
        if home in _API and qual and f"{home}.{qual}" != name:
            return env.get_domain("py").resolve_xref(
                env, node["refdoc"], app.builder, node["reftype"], f"{home}.{qual}",
                node, contnode)
    return None


def setup(app):
    _API.update(api_modules())
    for name in _API:  # every listed module imports (before autodoc's own messages)
        importlib.import_module(name)
    app.connect("autodoc-process-docstring", _module_docstring)
    app.connect("autodoc-skip-member", _skip_member)
    app.connect("missing-reference", _via_home)
    return {"parallel_read_safe": True}
