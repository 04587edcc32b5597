"""What a benchmark's results file records beside its figures: the command, the commit,
the versions, the device and the date."""

from __future__ import annotations

import datetime
import os
import platform
import subprocess
import sys


def provenance(script: str, argv: list[str] | None) -> dict:
    """``{"command", "commit", "versions", "device", "date"}`` of this process."""
    import jax

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, check=False,
                            capture_output=True, text=True).stdout.strip()
    return {
        "command": " ".join(["python", script,
                             *(argv if argv is not None else sys.argv[1:])]),
        "commit": commit,
        "versions": {"python": platform.python_version(), "jax": jax.__version__},
        "device": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs",
        "date": datetime.date.today().isoformat(),
    }


def write_json(path: str, record: dict) -> None:
    """``record`` to ``path`` (a temporary file, then renamed)."""
    import json

    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path + ".tmp", "w") as f:
        json.dump(record, f, indent=1)
    os.replace(path + ".tmp", path)
