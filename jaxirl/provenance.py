"""What made a result: the code (a hash of its source, the commit, whether the tree was
clean), the installed packages and the machine (host side).

A run directory's ``provenance.json`` and every benchmark record carry
``provenance()``; a benchmark reuses a finished run only where the run's
``source_hash`` is this code's (``jaxirl.provenance.check_reusable``), and the expert
cache's file names carry ``code_hash(EXPERT_CODE)``, so no cached expert outlives a
change to the code that trains and records it. The hashes read the package's own
files, so they mean the same in a git checkout, an installed wheel and a copy.
"""

from __future__ import annotations

import functools
import hashlib
import os
import platform
import subprocess

from jaxirl.errors import UserError

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# The toolkit's source: its two packages.
SOURCE = ("jaxirl", "envs")
# The code on an expert's path, from training to the recorded demonstrations
# (``tests/test_provenance.py`` traces a PPO expert's and a scripted one's recording
# and checks that every project file whose code ran is under one of these).
EXPERT_CODE = (
    "envs", "jaxirl/ppo", "jaxirl/experts", "jaxirl/demos.py",
    "jaxirl/demos_validation.py", "jaxirl/checkpoint.py", "jaxirl/seeds.py",
    "jaxirl/evaluation.py", "jaxirl/types.py", "jaxirl/errors.py",
    "jaxirl/task_settings.py",
)

# Vector instruction sets, widest first, as /proc/cpuinfo's flags name them.
_ISAS = ("avx512f", "avx2", "avx", "sse4_2", "asimd", "neon")


def _files(parts: tuple[str, ...], root: str = _ROOT) -> list[str]:
    """The ``.py`` files under ``parts`` (folders or files, relative to ``root``, the
    source root), as sorted relative paths."""
    out = []
    for part in parts:
        path = os.path.join(root, part)
        if os.path.isfile(path):
            out.append(part)
            continue
        for folder, dirs, names in os.walk(path):
            dirs[:] = [d for d in dirs if d != "__pycache__"]
            out += [os.path.relpath(os.path.join(folder, n), root)
                    for n in names if n.endswith(".py")]
    return sorted(p.replace(os.sep, "/") for p in out)


def hash_files(parts: tuple[str, ...], root: str = _ROOT) -> str:
    """sha256 (16 hex digits) of the paths and bytes of every ``.py`` file under
    ``parts`` of the source tree at ``root``: the same files, the same hash, wherever
    they are installed."""
    h = hashlib.sha256()
    for rel in _files(parts, root):
        with open(os.path.join(root, rel), "rb") as f:
            data = f.read()
        h.update(rel.encode() + b"\0" + hashlib.sha256(data).digest())
    return h.hexdigest()[:16]


@functools.lru_cache(maxsize=8)
def code_hash(parts: tuple[str, ...] = SOURCE) -> str:
    """``hash_files`` of this installation's ``parts``, read once a process."""
    return hash_files(parts)


def source_hash() -> str:
    """``code_hash`` of the whole toolkit (``SOURCE``)."""
    return code_hash(SOURCE)


def _git(*args: str) -> str | None:
    try:
        r = subprocess.run(["git", *args], cwd=_ROOT, capture_output=True, text=True,
                           check=False, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return r.stdout if r.returncode == 0 else None


# What a run's numbers depend on in the checkout: the packages and the declared
# dependencies; a benchmark's record depends on its script too.
RUN_FILES = (*SOURCE, "pyproject.toml", "requirements")
BENCHMARK_FILES = (*RUN_FILES, "benchmarks/*.py")


def git_state(paths: tuple[str, ...] = RUN_FILES) -> dict:
    """``{"commit", "dirty"}`` of the checkout the toolkit runs from: the commit, and
    whether any of ``paths`` (by default what a run's numbers depend on: the packages
    and the declared dependencies) differs from it or is untracked; both None
    outside a git checkout."""
    commit = _git("rev-parse", "HEAD")
    if commit is None:
        return {"commit": None, "dirty": None}
    status = _git("status", "--porcelain", "--", *paths)
    return {"commit": commit.strip(), "dirty": None if status is None else bool(status)}


def cpu() -> dict:
    """``{"model", "vector_isa", "cores"}``: the CPU's model name and its widest vector
    instruction set (``avx512f``, ``avx2``, ...; None where unknown), which change
    XLA's kernels and so a run's last bits."""
    model, flags = None, set()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                key = key.strip()
                if key == "model name" and model is None:
                    model = value.strip()
                elif key in ("flags", "Features") and not flags:
                    flags = set(value.split())
    except OSError:  # not Linux
        pass
    isa = next((i for i in _ISAS if i in flags), None)
    return {"model": model or platform.processor() or platform.machine(),
            "vector_isa": isa, "cores": os.cpu_count()}


def provenance(paths: tuple[str, ...] = RUN_FILES) -> dict:
    """What made a result: ``source_hash``, ``commit``, ``dirty`` (of ``paths``,
    ``git_state``), every declared package's installed version (``jaxirl.info``),
    Python, the CPU and JAX's devices."""
    import jax

    from envs import deps

    return {
        "source_hash": source_hash(), **git_state(paths),
        "versions": {"python": platform.python_version(),
                     **{name: version for name, version, *_ in deps.versions()}},
        "cpu": cpu(),
        "devices": [d.device_kind for d in jax.devices()],
    }


def check_reusable(run_dir: str, row: dict) -> None:
    """Raises ``UserError`` unless the finished run in ``run_dir`` (its
    ``table_row.json`` as ``row``) was made by this code (the same ``source_hash``)."""
    record = row.get("provenance") or {}
    made = record.get("source_hash")
    if record.get("resumed_from") is not None:  # begun by other code
        made = record["resumed_from"].get("source_hash")
    if made != source_hash():
        raise UserError(
            f"{run_dir} was made by other code (source hash {made or 'unrecorded'}, "
            f"this code's {source_hash()}): remove it or give another --out")
