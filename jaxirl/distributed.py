"""Several processes (and hosts) through JAX's own multi-process runtime.

A sweep over N processes is the one-process sweep run by each of them (SPMD): every
process reads the same demonstrations and builds the same stacked configurations; the
configuration axis is sharded over the global mesh of all processes' devices
(``jaxirl.pipeline._sharding``: ``jax.devices()`` lists them all once
``jax.distributed.initialize`` has run), so each process trains the configurations
its devices hold; host-side work on the rows (gymnasium episodes, reward agreement)
is done by the process that owns them, and the results are gathered everywhere.
Process 0 alone writes files. The numbers are those of one process.

Three ways in, all through ``python -m jaxirl.sweep``:

    --coordinator HOST:PORT --num-processes N --process-id I   # explicit, one per process
    --distributed auto                      # detected: SLURM, Open MPI, TPU pods, ...
    --local-processes N                     # N processes on this machine (launched here)

``initialize`` must run before any JAX computation. On CPU the collectives go through
gloo.

Helpers, each a no-op (or the plain JAX call) in a single process:

- ``put(tree, sharding)``: host (or process-local) values to global arrays, every
  process giving the same value (``jax.make_array_from_callback``; typed PRNG keys as
  their key data).
- ``fetch(tree)``: global arrays back as host arrays on every process
  (``multihost_utils.process_allgather``).
- ``owned_rows(tree)``, ``rows_on_host(tree, rows)``: the leading-axis rows this
  process owns (those its devices hold; host data split in blocks) and their values,
  read from its own shards.
- ``gather_rows(rows, values, n)``, ``gather_list(rows, items, n)``: every process's
  rows back in order, on every process (bytes through ``process_allgather``, so
  float64 stays float64).
- ``process_0_first(fn)``, ``assert_same(x, what)``, ``is_main()``.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple, TypeVar

import jax
import numpy as np
from jax.experimental import multihost_utils

from envs import deps
from jaxirl.errors import UserError

T = TypeVar("T")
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


def is_main() -> bool:
    """Whether this is process 0 (the one that logs and writes files)."""
    return jax.process_index() == 0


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
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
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


# ------------------------------------------------------------ arrays in and out
def _is_key(x) -> bool:
    return isinstance(x, jax.Array) and jax.dtypes.issubdtype(x.dtype,
                                                               jax.dtypes.prng_key)


def _is_global(x) -> bool:
    return isinstance(x, jax.Array) and not x.is_fully_addressable


def put(tree: Any, sharding: jax.sharding.Sharding) -> Any:
    """``jax.device_put(tree, sharding)``, also for a sharding over other processes'
    devices: every process passes the same host (or process-local) value and keeps
    the shards on its own devices."""
    if sharding.is_fully_addressable:
        return jax.device_put(tree, sharding)

    def leaf(x):
        if _is_key(x):
            return jax.random.wrap_key_data(leaf(jax.random.key_data(x)),
                                            impl=jax.random.key_impl(x))
        host = np.asarray(jax.device_get(x))
        return jax.make_array_from_callback(host.shape, sharding, lambda i: host[i])

    return jax.tree.map(leaf, tree)


def fetch(tree: Any) -> Any:
    """``jax.device_get(tree)``, also for global arrays (gathered from every process:
    a collective, so every process calls it)."""
    if jax.process_count() == 1:
        return jax.device_get(tree)

    def leaf(x):
        if not _is_global(x):
            return jax.device_get(x)
        if _is_key(x):
            return jax.random.wrap_key_data(leaf(jax.random.key_data(x)),
                                            impl=jax.random.key_impl(x))
        return multihost_utils.process_allgather(x, tiled=True)

    return jax.tree.map(leaf, tree)


def _holders(x) -> list[set[int]]:
    """The processes holding each leading-axis row of ``x`` (all, for host data)."""
    n, everyone = int(x.shape[0]), set(range(jax.process_count()))
    if not _is_global(x):
        return [everyone] * n
    holders: list[set[int]] = [set() for _ in range(n)]
    for device, idx in x.sharding.devices_indices_map(tuple(x.shape)).items():
        for r in range(*idx[0].indices(n)):
            holders[r].add(device.process_index)
    return holders


def _owners(x) -> np.ndarray:
    """``[n]`` the owning process of each row: its one holder, or, for a row several
    processes hold (replicated, host data), one of them in blocks of rows."""
    holders = _holders(x)
    n = len(holders)
    return np.array([sorted(h)[r * len(h) // n] for r, h in enumerate(holders)], int)


def owned_rows(tree: Any) -> np.ndarray:
    """Indices of the leading-axis rows of ``tree`` this process owns.

    All rows in one process. With several, a sharded array's rows belong to the
    process whose device holds them; rows every process has (replicated or host
    arrays) are split in contiguous blocks. Decided by the first leaf.
    """
    x = jax.tree.leaves(tree)[0]
    if jax.process_count() == 1:
        return np.arange(int(x.shape[0]))
    return np.flatnonzero(_owners(x) == jax.process_index())


def rows_on_host(tree: Any, rows: np.ndarray) -> Any:
    """Host values of ``rows`` of every leaf of ``tree`` (the whole tree, fetched, in
    one process), read from this process's own shards where they hold the rows and
    gathered otherwise (decided from the shardings, the same on every process)."""
    if jax.process_count() == 1:
        host = jax.device_get(tree)
        if len(rows) == int(jax.tree.leaves(tree)[0].shape[0]):
            return host
        return jax.tree.map(lambda v: v[rows], host)
    owners = _owners(jax.tree.leaves(tree)[0])
    return jax.tree.map(lambda x: _leaf_rows(x, np.asarray(rows), owners), tree)


def _readable_locally(x, owners: np.ndarray) -> bool:
    """Whether every row's owner holds all of that row on its own devices."""
    for idx in x.sharding.devices_indices_map(tuple(x.shape)).values():
        if any(s.indices(d) != (0, d, 1) for s, d in zip(idx[1:], x.shape[1:])):
            return False
    return all(int(o) in h for o, h in zip(owners, _holders(x)))


def _leaf_rows(x, rows: np.ndarray, owners: np.ndarray):
    if _is_key(x):
        data = _leaf_rows(jax.random.key_data(x), rows, owners)
        return jax.random.wrap_key_data(data, impl=jax.random.key_impl(x))
    if not _is_global(x):
        return np.asarray(jax.device_get(x))[rows]
    if not _readable_locally(x, owners):
        return multihost_utils.process_allgather(x, tiled=True)[rows]
    n, where = int(x.shape[0]), {int(r): j for j, r in enumerate(rows)}
    out: list[Any] = [None] * len(rows)
    for shard in x.addressable_shards:
        data = None
        for j, r in enumerate(range(*shard.index[0].indices(n))):
            if r in where and out[where[r]] is None:
                data = np.asarray(shard.data) if data is None else data
                out[where[r]] = data[j]
    if not out:
        return np.empty((0, *x.shape[1:]), x.dtype)
    return np.stack(out)


# ------------------------------------------------------------------- gathering
def allgather_bytes(data: bytes) -> list[bytes]:
    """Every process's ``data``, in process order, on every process (a collective)."""
    if jax.process_count() == 1:
        return [data]
    sizes = multihost_utils.process_allgather(np.array([len(data)], np.int32))
    buf = np.zeros(max(int(sizes.max()), 1), np.uint8)
    buf[: len(data)] = np.frombuffer(data, np.uint8)
    everyone = multihost_utils.process_allgather(buf)
    return [everyone[p, : int(sizes[p, 0])].tobytes() for p in range(len(everyone))]


def gather_rows(rows: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """``[n, ...]``: each process's ``values`` (``[len(rows), ...]``, rows it owns)
    put in place, on every process; ``values`` itself in one process."""
    if jax.process_count() == 1:
        return values
    buf = io.BytesIO()
    np.savez(buf, rows=np.asarray(rows, np.int64), values=np.asarray(values))
    parts = []
    for b in allgather_bytes(buf.getvalue()):
        with np.load(io.BytesIO(b), allow_pickle=False) as f:
            parts.append((f["rows"], f["values"]))
    ref = next(v for r, v in parts if len(r))
    out = np.empty((n, *ref.shape[1:]), ref.dtype)
    _place(parts, n, out.__setitem__)
    return out


def gather_list(rows: np.ndarray, items: Sequence[Any], n: int) -> list[Any]:
    """``gather_rows`` of JSON values (dicts of floats and None, ...): a list of ``n``.
    """
    if jax.process_count() == 1:
        return list(items)
    mine = json.dumps({"rows": [int(r) for r in rows], "items": list(items)})
    parts = [(np.asarray(d["rows"], int), d["items"]) for d in
             (json.loads(b) for b in allgather_bytes(mine.encode()))]
    out: list[Any] = [None] * n

    def set_rows(r, v):
        for i, item in zip(r, v):
            out[i] = item

    _place(parts, n, set_rows)
    return out


def _place(parts, n: int, set_rows: Callable[[Any, Any], None]) -> None:
    seen = np.zeros(n, int)
    for r, v in parts:
        if len(r):
            set_rows(r, v)
            seen[r] += 1
    if not (seen == 1).all():
        raise RuntimeError(f"rows gathered {seen.tolist()} times, expected once each")


# ---------------------------------------------------------- agreement, ordering
def assert_same(x: np.ndarray, what: str) -> None:
    """Raises ``UserError`` on every process unless all processes hold the same
    ``x`` (compared by SHA-256)."""
    if jax.process_count() == 1:
        return
    x = np.ascontiguousarray(x)
    digest = hashlib.sha256(f"{x.dtype}{x.shape}".encode() + x.tobytes()).digest()
    digests = allgather_bytes(digest)
    if len(set(digests)) > 1:
        differ = [p for p, d in enumerate(digests) if d != digests[0]]
        raise UserError(
            f"processes {differ} have other {what} than process 0; every process must "
            "read the same inputs (the same arguments, a --demos file or cache on a "
            "shared filesystem)"
        )


def process_0_first(fn: Callable[[], T]) -> T:
    """``fn()`` on process 0, then on the others (so what process 0 caches, such as
    an expert's demonstrations, is reused by them, not made again at the same time).
    """
    if jax.process_count() == 1:
        return fn()
    if is_main():
        try:
            return fn()
        finally:
            multihost_utils.sync_global_devices("jaxirl: process 0 first")
    multihost_utils.sync_global_devices("jaxirl: process 0 first")
    return fn()


__all__ = [
    "Launch", "add_arguments", "allgather_bytes", "assert_same", "fetch", "free_port",
    "gather_list", "gather_rows", "initialize", "is_main", "launch_from_args",
    "launch_local", "lost_peer", "owned_rows", "process_0_first", "put", "rows_on_host",
    "strip_option",
]
