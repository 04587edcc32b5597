"""What a benchmark's results file records beside its figures: the command, the commit,
the versions, the device and the date; and the file's atomic write."""

from __future__ import annotations

import datetime
import json
import math
import os
import platform
import shlex
import subprocess
import sys
import tempfile


def provenance(script: str, argv: list[str] | None) -> dict:
    """``{"command", "commit", "dirty", "source_hash", "versions", "cpu", "devices",
    "device", "date"}`` of this process (``jaxirl.provenance.provenance``: every
    declared package's version, the CPU model and vector instruction set); ``device``
    in words: the CPU, and JAX's accelerators where its default backend is not the
    CPU."""
    import jax

    from jaxirl.provenance import BENCHMARK_FILES
    from jaxirl.provenance import provenance as code_provenance

    return {
        "command": shlex.join(["python", script,
                               *(argv if argv is not None else sys.argv[1:])]),
        **code_provenance(BENCHMARK_FILES),
        "device": _device(jax),
        "date": datetime.date.today().isoformat(),
    }


def _device(jax) -> str:
    cpu = f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs"
    devices = jax.devices()
    if devices[0].platform == "cpu":
        return cpu
    return f"{cpu}; {len(devices)} x {devices[0].device_kind}"


def finished_row(run_dir: str) -> dict | None:
    """The ``table_row.json`` of the finished run in ``run_dir``, or None where there
    is none yet; ``UserError`` (one line) where it was made by other code than this
    (``jaxirl.provenance.check_reusable``: a benchmark reuses only runs of the code
    it reports)."""
    from jaxirl.provenance import check_reusable

    path = os.path.join(run_dir, "table_row.json")
    if not os.path.exists(path):
        return None
    with open(path) as f:
        row = json.load(f)
    check_reusable(run_dir, row)
    return row


def train_once(run_dir: str, args: list[str]) -> tuple[int, dict | None]:
    """``(0, row)``: the finished run in ``run_dir`` if this code made it, else
    ``python -m jaxirl.train *args --out run_dir`` in a process of its own first (one
    process's compiled programs for dozens of runs of several environments outgrow
    what XLA:CPU can map); ``(status, None)`` where that fails, and ``(2, None)``,
    its ``error:`` line printed, for a finished run of other code."""
    from jaxirl.errors import UserError

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    try:
        row = finished_row(run_dir)
        if row is None:
            rc = subprocess.run(
                [sys.executable, "-m", "jaxirl.train", *args, "--out", run_dir],
                cwd=root, stdout=subprocess.DEVNULL, check=False).returncode
            if rc != 0:
                return rc, None
            row = finished_row(run_dir)
    except UserError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2, None
    return 0, row


def plain(x):
    """``x`` as JSON holds it: numpy scalars and arrays as Python numbers and lists,
    tuples as lists, NaN and infinities (which JSON has no word for) as ``None``."""
    if isinstance(x, dict):
        return {str(k): plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plain(v) for v in x]
    if hasattr(x, "tolist"):  # numpy scalar or array
        return plain(x.tolist())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def write_json(path: str, record: dict) -> None:
    """``record`` (through ``plain``) to ``path``: a temporary file beside it, then
    renamed, so a reader never sees half a file."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=os.path.basename(path) + ".",
                               suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(plain(record), f, indent=1, allow_nan=False)
        os.chmod(tmp, 0o644)  # mkstemp's is 0600
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
