"""The dependency bounds and the one-line errors when a package cannot load
(``envs.deps``): each failure simulated, none needing the broken version installed."""

import json
import os
import subprocess
import sys

import pytest

from envs import _process, brax_suite, deps, registry
from jaxirl import distributed, info, train

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
INSTALL = "pip install -c requirements/constraints.txt -e ."


@pytest.fixture
def fresh_brax_specs(monkeypatch):
    """No brax spec (nor its loaded environment) left from earlier tests: each
    ``brax/<name>`` is made anew, and forgotten afterwards."""
    monkeypatch.setattr(registry, "_SPECS", {
        k: v for k, v in registry._SPECS.items() if not brax_suite.is_brax_name(k)})


def fake_version(monkeypatch, **versions):
    """``deps.installed`` reports these versions (``mujoco="4.1.0"``; None: missing)."""
    real = deps.installed
    fake = {k.replace("_", "-"): v for k, v in versions.items()}
    monkeypatch.setattr(deps, "installed",
                        lambda d: fake[d] if d in fake else real(d))


def one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    return lines[0]


def test_the_declared_bounds_exclude_mujoco_4():
    for dist in ("mujoco", "mujoco-mjx"):
        req, extra = deps.declared()[dist]
        assert extra is None
        assert not req.specifier.contains("4.1.0") and req.specifier.contains("3.17.0")
        assert deps.satisfied(dist)  # what is installed here is within them
    assert deps.declared()["gymnax"][1] == "bench"
    assert deps.declared()["pytest"][1] == "test"


def test_the_constraints_file_pins_what_the_bounds_allow():
    pins = deps.pins(os.path.join(ROOT, deps.CONSTRAINTS))
    for name, (req, _) in deps.declared().items():
        assert name in pins, name
        assert req.specifier.contains(pins[name], prereleases=True), (name, pins[name])


def test_a_mujoco_outside_the_bounds_is_one_error_line(monkeypatch, capsys, tmp_path,
                                                        fresh_brax_specs):
    fake_version(monkeypatch, mujoco="4.1.0")
    out = tmp_path / "run"
    code = train.main(["--env", "brax/inverted_pendulum", "--cache-dir",
                       str(tmp_path / "cache"), "--out", str(out), "--quiet"])
    line = one_error_line(capsys.readouterr().err)
    assert code == 2
    assert "brax/inverted_pendulum needs mujoco" in line and "<4" in line
    assert "installed: mujoco 4.1.0" in line and INSTALL in line
    assert not out.exists()


def test_a_missing_mujoco_mjx_is_one_error_line(monkeypatch, fresh_brax_specs):
    fake_version(monkeypatch, mujoco_mjx=None)
    with pytest.raises(deps.DependencyError) as e:
        registry.get_spec("brax/reacher").make()
    assert str(e.value).startswith("brax/reacher needs mujoco-mjx>=")
    assert "which is not installed" in str(e.value) and "\n" not in str(e.value)


def test_a_broken_brax_loader_is_one_error_line(monkeypatch, capsys, tmp_path,
                                                fresh_brax_specs):
    # What brax 0.14.2 raises with mujoco 4.1 (the bounds let no such pair through; a
    # later release that breaks it the same way gives this error).
    def get_environment(*_, **__):
        raise AttributeError(
            "'mujoco._structs.MjModel' object has no attribute 'geom_solmix'")

    monkeypatch.setattr(brax_suite.brax_envs, "get_environment", get_environment)
    out = tmp_path / "run"
    code = train.main(["--env", "brax/inverted_pendulum", "--cache-dir",
                       str(tmp_path / "cache"), "--out", str(out), "--quiet"])
    line = one_error_line(capsys.readouterr().err)
    assert code == 2
    assert "brax's loader of brax/inverted_pendulum failed with brax " in line
    assert f"mujoco {deps.installed('mujoco')}" in line
    assert "AttributeError: 'mujoco._structs.MjModel' object has no attribute" in line
    assert INSTALL in line and not out.exists()


def test_a_brax_that_does_not_import_names_the_versions(monkeypatch):
    monkeypatch.setitem(sys.modules, "brax", None)  # import brax -> ImportError
    with pytest.raises(deps.DependencyError) as e:
        _process._import_brax_envs()
    assert str(e.value).startswith(f"importing brax failed with brax "
                                   f"{deps.installed('brax')}, mujoco ")
    assert "import of brax halted" in str(e.value) and INSTALL in str(e.value)


def test_a_command_whose_brax_does_not_import_is_one_error_line(tmp_path):
    # A brax that raises on import (MuJoCo's bindings missing after an in-place
    # upgrade to 4.x raise ImportError there): the command never reaches its main.
    (tmp_path / "brax").mkdir()
    (tmp_path / "brax" / "__init__.py").write_text(
        "raise ImportError(\"The 'mujoco' package is installed, but its core bindings "
        "('mujoco-core') are missing\")\n")
    env = dict(os.environ, PYTHONPATH=str(tmp_path))
    proc = subprocess.run([sys.executable, "-m", "jaxirl.info"], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=300, check=False)
    line = one_error_line(proc.stderr)
    assert proc.returncode == 2 and proc.stdout == ""
    assert line.startswith("error: importing brax failed with brax ")
    assert "(ImportError: The 'mujoco' package is installed" in line and INSTALL in line


def test_a_missing_optional_module_names_its_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "gymnax", None)
    with pytest.raises(deps.DependencyError) as e:
        deps.load("gymnax", "gymnax", "benchmarks/envs.py")
    msg = str(e.value)
    assert msg.startswith(f"benchmarks/envs.py needs gymnax{deps.bounds('gymnax')}")
    assert 'pip install -c requirements/constraints.txt -e ".[bench]"' in msg
    # a package jaxirl does not declare: the plain pip command
    monkeypatch.setitem(sys.modules, "mpi4py", None)
    hint = "install it with pip install mpi4py$"
    with pytest.raises(deps.DependencyError, match=hint):
        deps.load("mpi4py", "mpi4py", "--distributed mpi4py")


def test_the_environment_benchmark_without_gymnax_is_one_error_line():
    code = ("import runpy, sys; sys.modules['gymnax'] = None; "
            "sys.argv = ['benchmarks/envs.py', '--repeats', '1']; "
            "runpy.run_path('benchmarks/envs.py', run_name='__main__')")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=300, check=False)
    line = one_error_line(proc.stderr)
    assert proc.returncode == 2 and proc.stdout == ""
    assert "benchmarks/envs.py needs gymnax" in line and "--no-gymnax" in line


def test_distributed_mpi4py_without_mpi4py_is_one_error_line(monkeypatch):
    monkeypatch.setitem(sys.modules, "mpi4py", None)
    launch = distributed.Launch(mode="detect", detection="mpi4py")
    with pytest.raises(deps.DependencyError, match="--distributed mpi4py needs mpi4py"):
        distributed.initialize(launch)


def test_info_prints_the_versions_and_marks_one_outside_its_bounds(monkeypatch, capsys):
    assert info.main([]) == 0
    out = capsys.readouterr().out
    for name in ("jax", "jaxlib", "brax", "mujoco", "flax", "optax", "gymnasium"):
        assert f"\n{name} " in out, name
    assert "OUTSIDE" not in out and "devices: " in out
    assert info.main(["--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    mujoco = next(p for p in rep["packages"] if p["name"] == "mujoco")
    assert mujoco["installed"] == deps.installed("mujoco") and "<4" in mujoco["bounds"]
    fake_version(monkeypatch, mujoco="4.1.0")
    assert info.main([]) == 1
    out, err = capsys.readouterr()
    assert f"mujoco          4.1.0  (needs {deps.bounds('mujoco')})  OUTSIDE" in out
    assert one_error_line(err).startswith(
        f"error: outside jaxirl's bounds: mujoco 4.1.0 (needs {deps.bounds('mujoco')})")


def test_ci_runs_the_readme_test_command_through_the_lock():
    with open(os.path.join(ROOT, "README.md")) as f:
        readme = f.read()
    block = readme.split("```bash\n", 1)[1].split("```", 1)[0]
    commands = [line.split("#", 1)[0].strip() for line in block.splitlines()]
    assert all(c.startswith(f"pip install -c {deps.CONSTRAINTS} ") for c in commands)
    with open(os.path.join(ROOT, ".ci", "run")) as f:
        ci = [line.strip() for line in f if line.startswith("pip install")]
    # .ci/run's is the README's test command, quieted with pip's -q
    assert ci == [commands[1].replace("pip install ", "pip install -q ", 1)], ci
