"""The pure core imports nothing that touches the world (STYLE.md section 1).

Each check runs in a fresh interpreter (``sys.executable -c``), since this process has
long imported gymnasium (``conftest.py`` does).
"""

import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

CORE = ("jaxirl.features", "jaxirl.reward", "jaxirl.families", "jaxirl.losses",
        "jaxirl.irl", "jaxirl.ppo")
# gymnasium and the modules built on it, demonstrations I/O, the checkpoint code and
# scikit-learn (the host layer's K and initial reward: ``jaxirl/__init__.py`` loads
# them on first use).
EDGE = ("gymnasium", "envs.gymnasium_adapter", "envs.gymnasium_wrappers",
        "envs.episodes", "jaxirl.demos", "jaxirl.checkpoint", "sklearn")


def loaded_after(*modules: str) -> list[str]:
    """The ``EDGE`` modules in ``sys.modules`` after a fresh interpreter imports
    ``modules``."""
    code = (
        "import importlib, json, sys\n"
        f"for m in {list(modules)!r}:\n"
        "    importlib.import_module(m)\n"
        f"print(json.dumps([m for m in {list(EDGE)!r} if m in sys.modules]))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("modules", [("envs",), CORE], ids=["envs", "core"])
def test_the_core_does_not_import_gymnasium_or_demos_io(modules):
    assert loaded_after(*modules) == []


def test_the_check_sees_gymnasium_where_it_is_imported():
    # The adapter is where gymnasium lives: a check that missed it would pass vacuously.
    assert {"gymnasium", "envs.gymnasium_adapter"} <= set(
        loaded_after("envs.gymnasium_adapter"))
