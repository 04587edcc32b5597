"""The collectives a multi-process run uses (``jaxirl.distributed``).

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
  float64 stays float64); ``allgather_bytes(data)`` beneath them.
- ``process_0_first(fn)``, ``assert_same(x, what)``, ``is_main()``.
"""

from __future__ import annotations

import hashlib
import io
import json
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import jax
import numpy as np
from jax.experimental import multihost_utils

from jaxirl.errors import UserError

T = TypeVar("T")


# ------------------------------------------------------------------ process 0
def is_main() -> bool:
    """Whether this is process 0 (the one that logs and writes files)."""
    return jax.process_index() == 0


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
    "allgather_bytes", "assert_same", "fetch", "gather_list", "gather_rows", "is_main",
    "owned_rows", "process_0_first", "put", "rows_on_host",
]
