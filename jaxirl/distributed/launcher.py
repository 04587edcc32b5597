"""The launcher: how a process joins a multi-process run (``jaxirl.distributed``).

Three ways in, all through ``python -m jaxirl.sweep``:

    --coordinator HOST:PORT --num-processes N --process-id I   # explicit, one per process
    --distributed auto                      # detected: SLURM, Open MPI, TPU pods, ...
    --local-processes N                     # N processes on this machine (launched here)

This module holds the command-line options (``add_arguments``), their checks
(``launch_from_args`` -> ``Launch``), ``initialize`` (``jax.distributed.initialize``,
whose detection ``--distributed`` uses), the ``--local-processes`` launcher
(``launch_local``: the child processes, their exit statuses, ``describe``) and
``lost_peer`` (the one-line error of a process whose peer is gone).

``initialize`` must run before any JAX computation. On CPU the collectives go through
gloo.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from typing import NamedTuple

import jax

from envs import deps
from jaxirl.errors import UserError

DETECTION = ("auto", "mpi4py")  # --distributed: JAX's detection, or through mpi4py


# ----------------------------------------------------------------- command line
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The multi-process options of a command (``python -m jaxirl.sweep``)."""
    g = parser.add_argument_group(
        "several processes",
        "one sweep over the devices of several processes or hosts, through JAX's "
        "multi-process runtime (jax.distributed); process 0 writes the results",
    )
    a = g.add_argument
    a("--coordinator", metavar="HOST:PORT",
      help="address of process 0's coordinator, the same for every process (with "
      "--num-processes and --process-id)")
    a("--num-processes", type=int, metavar="N", help="processes in all")
    a("--process-id", type=int, metavar="I", help="this process, in [0, N)")
    a("--distributed", choices=DETECTION,
      help="detect coordinator, process count and id from the cluster: 'auto' as "
      "jax.distributed.initialize() does (SLURM under srun, Open MPI, TPU pods), "
      "'mpi4py' through MPI")
    a("--local-processes", type=int, metavar="N",
      help="launch N processes of this command on this machine (coordinator "
      "127.0.0.1, CPU collectives via gloo) and wait for them")


class Launch(NamedTuple):
    """How this process takes part: validated multi-process options.

    ``mode``: None (one process), ``"local"`` (launch ``local_processes`` here),
    ``"coordinator"`` (join ``coordinator`` as ``process_id`` of ``num_processes``) or
    ``"detect"`` (``jax.distributed.initialize`` detects everything; ``detection``
    is ``auto`` or ``mpi4py``).
    """

    mode: str | None = None
    coordinator: str | None = None
    num_processes: int | None = None
    process_id: int | None = None
    local_processes: int | None = None
    detection: str | None = None


def launch_from_args(args: argparse.Namespace) -> Launch:
    """The ``Launch`` of parsed arguments; ``UserError`` on a bad combination."""
    explicit = {"--coordinator": args.coordinator, "--num-processes": args.num_processes,
                "--process-id": args.process_id}
    given = [name for name, v in explicit.items() if v is not None]
    if args.local_processes is not None:
        if args.local_processes < 1:
            raise UserError(f"--local-processes must be >= 1, got {args.local_processes}")
        clash = given + (["--distributed"] if args.distributed else [])
        if clash:
            raise UserError(
                f"--local-processes launches its own processes and picks their "
                f"coordinator; it cannot be combined with {', '.join(clash)}"
            )
        return Launch("local", local_processes=args.local_processes)
    if args.distributed:
        if given:
            raise UserError(
                f"--distributed {args.distributed} detects the coordinator, process "
                f"count and id itself; drop {', '.join(given)} (or drop --distributed "
                "and give all three)"
            )
        return Launch("detect", detection=args.distributed)
    if not given:
        return Launch()
    if args.coordinator is None:
        raise UserError(
            f"{' and '.join(given)} {'need' if len(given) > 1 else 'needs'} "
            "--coordinator HOST:PORT (the address of process 0), or use --distributed "
            "auto under SLURM / Open MPI"
        )
    _check_address(args.coordinator)
    if args.num_processes is None or args.process_id is None:
        raise UserError("--coordinator needs --num-processes N and --process-id I")
    if args.num_processes < 1:
        raise UserError(f"--num-processes must be >= 1, got {args.num_processes}")
    if not 0 <= args.process_id < args.num_processes:
        raise UserError(
            f"--process-id must be in [0, {args.num_processes}) for "
            f"--num-processes {args.num_processes}, got {args.process_id}"
        )
    return Launch("coordinator", args.coordinator, args.num_processes, args.process_id)


def _check_address(address: str) -> None:
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise UserError(f"--coordinator must be HOST:PORT (a port in 1-65535), got "
                        f"{address!r}")


# --------------------------------------------------------------- initialisation
def initialize(launch: Launch) -> None:
    """Joins the multi-process runtime as ``launch`` says (nothing for one process).

    Call before any JAX computation. Sets JAX's CPU collectives to gloo (so CPU
    devices of several processes can exchange arrays).

    Raises:
      UserError: nothing to detect (``--distributed`` outside a cluster), or the
        coordinator could not be reached.
      envs.deps.DependencyError: ``--distributed mpi4py`` without mpi4py.
    """
    if launch.mode not in ("coordinator", "detect"):
        return
    if launch.detection == "mpi4py":  # JAX imports it inside initialize
        deps.load("mpi4py", "mpi4py", "--distributed mpi4py")
    try:
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
    except AttributeError:  # pragma: no cover - a jax without the option
        pass
    if launch.mode == "coordinator":
        where = f"the coordinator at {launch.coordinator}"
        kwargs = {"coordinator_address": launch.coordinator,
                  "num_processes": launch.num_processes,
                  "process_id": launch.process_id}
    else:
        where = f"--distributed {launch.detection}"
        kwargs = ({"cluster_detection_method": "mpi4py"}
                  if launch.detection == "mpi4py" else {})
    try:
        jax.distributed.initialize(**kwargs)
    except ValueError as e:  # detection found nothing, or a bad value
        raise UserError(
            f"{where}: {e} (no cluster environment detected; give --coordinator "
            "HOST:PORT --num-processes N --process-id I instead)"
            if launch.mode == "detect" else f"{where}: {e}"
        ) from None
    except RuntimeError as e:  # unreachable coordinator, timeout
        raise UserError(f"could not join {where}: {str(e).splitlines()[0]}") from None


# -------------------------------------------------------------- local launcher
def free_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def strip_option(argv: Sequence[str], option: str) -> list[str]:
    """``argv`` without ``option`` and its value (``--opt V``, ``--opt=V`` and the
    unambiguous prefixes argparse accepts, ``--local V`` for ``--local-processes``)."""
    out, i = [], 0
    while i < len(argv):
        tok = argv[i]
        if tok == "--":
            out.extend(argv[i:])
            break
        name = tok.split("=", 1)[0]
        # argparse took any unambiguous prefix; "--l" alone could be another option
        if name.startswith("--") and len(name) > 3 and option.startswith(name):
            i += 1 if "=" in tok else 2
            continue
        out.append(tok)
        i += 1
    return out


def launch_local(n: int, module: str, argv: Sequence[str], poll_s: float = 0.2) -> int:
    """Runs ``python -m module argv`` as ``n`` processes of one multi-process run here.

    Each child gets ``--coordinator 127.0.0.1:<free port> --num-processes n
    --process-id i`` (``--local-processes`` taken out of ``argv``) and inherits stdout
    and stderr. Waits for all; as soon as one fails, the others are terminated and,
    unless the first failure exited with status 2 (a child's own ``error:`` line, a
    user's input), one ``error:`` line on stderr names the processes that failed and
    how (``describe``).

    Returns:
      0 if every child succeeded, else the exit status of the process that failed
      first (128 + signal for a child killed by a signal; of several seen failing
      at once, one killed by a signal, whose peers fail on the lost connection).
    """
    base = [sys.executable, "-m", module, *strip_option(argv, "--local-processes")]
    address = f"127.0.0.1:{free_port()}"
    env = dict(os.environ)
    here = os.path.abspath(__file__)  # <root>/jaxirl/distributed/launcher.py
    root = os.path.dirname(os.path.dirname(os.path.dirname(here)))
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    procs: list[subprocess.Popen] = []
    try:
        for i in range(n):
            procs.append(subprocess.Popen(
                [*base, "--coordinator", address, "--num-processes", str(n),
                 "--process-id", str(i)], env=env,
            ))
        while True:
            codes = [p.poll() for p in procs]
            failed = [(i, c) for i, c in enumerate(codes) if c not in (None, 0)]
            if failed or all(c == 0 for c in codes):
                break
            time.sleep(poll_s)
    except KeyboardInterrupt:
        return 130
    finally:
        _stop(procs)
    if not failed:
        return 0
    failed.sort(key=lambda f: f[1] > 0)  # a signal first: the likely cause
    code = failed[0][1]
    if code != 2:  # status 2: the child said why in its own error: line
        stopped = "; the others were stopped" if None in codes else ""
        print(f"error: {describe(failed, n)}{stopped}", file=sys.stderr)  # after theirs
    return code if code > 0 else 128 - code


def describe(failed: Sequence[tuple[int, int]], n: int) -> str:
    """``"process 1 of 2 was killed by SIGKILL"`` for ``[(1, -9)]`` (``Popen``'s
    return codes: negative for a signal), several joined by commas."""
    def one(i, code):
        if code < 0:
            try:
                sig = signal.Signals(-code).name
            except ValueError:
                sig = f"signal {-code}"
            return f"process {i} of {n} was killed by {sig}"
        return f"process {i} of {n} exited with status {code}"

    return ", ".join(one(i, c) for i, c in failed)


# Words of the errors a collective raises when a peer process is gone (gloo's
# "Connection closed by peer", the coordination service's missed heartbeats).
_LOST_PEER = ("closed by peer", "reset by peer", "heartbeat")


def lost_peer(e: Exception) -> str | None:
    """The one-line error for ``e`` when it is a collective of a multi-process run
    failing because another process is gone; None for any other error (a bug's
    traceback stays)."""
    text = str(e).strip()
    if jax.process_count() < 2 or not any(w in text.lower() for w in _LOST_PEER):
        return None
    first = text.splitlines()[0][:300] if text else type(e).__name__
    return (f"process {jax.process_index()} of {jax.process_count()} lost another "
            f"process of the run ({first})")


def _stop(procs: Sequence[subprocess.Popen], grace_s: float = 10.0) -> None:
    """Terminates the children still running (SIGTERM, then SIGKILL after grace)."""
    alive = [p for p in procs if p.poll() is None]
    for p in alive:
        p.terminate()
    deadline = time.monotonic() + grace_s
    for p in alive:
        try:
            p.wait(max(deadline - time.monotonic(), 0.1))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


__all__ = [
    "Launch", "add_arguments", "free_port", "initialize", "launch_from_args",
    "launch_local", "lost_peer", "strip_option",
]
