"""Host-side input validation shared by the toolkit.

These checks run on the host (numpy), before anything is traced, and raise
``ValueError`` with a message that names the problem, so a bad demonstration
file or a bad CLI flag fails early and legibly instead of producing NaN
rewards deep inside a jitted loop.
"""

from __future__ import annotations

from collections.abc import Iterable
from numbers import Integral

import numpy as np

from jaxirl.errors import UserError

__all__ = [
    "check_candidates",
    "check_k",
    "check_states",
    "is_int",
    "n_distinct_rows",
]


def check_states(
    states: object,
    *,
    name: str = "states",
    dim: int | None = None,
    min_rows: int = 1,
) -> np.ndarray:
    """Validate a batch of states and return it as a float64 numpy array.

    Args:
        states: array-like of shape ``[N, d]``.
        name: what to call the array in error messages.
        dim: expected state dimension ``d``; ``None`` accepts any.
        min_rows: minimum number of rows ``N``.

    Returns:
        ``np.ndarray`` of shape ``[N, d]``, dtype float64 (a copy only when a
        conversion was needed).

    Raises:
        ValueError: if ``states`` is not numeric, not 2-D (empty and 1-D
            included), has fewer than ``min_rows`` rows or zero columns,
            contains NaN or inf (the message gives how many rows and the first
            bad row index), or its dimension differs from ``dim``.
    """
    try:
        arr = np.asarray(states, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise UserError(
            f"{name} must be a numeric array of shape [N, d]; could not convert "
            f"it to float: {err}"
        ) from err
    if arr.ndim != 2:
        hint = " (a single state? use states[None, :])" if arr.ndim == 1 else ""
        raise UserError(
            f"{name} must be a 2-D array of shape [N, d]; got {arr.ndim}-D array "
            f"of shape {arr.shape}{hint}"
        )
    n, d = arr.shape
    if d == 0:
        raise UserError(f"{name} has zero columns (shape {arr.shape}); need d >= 1")
    if n < min_rows:
        raise UserError(
            f"{name} has {n} rows (shape {arr.shape}); need at least {min_rows}"
        )
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        n_bad = int(bad.sum())
        first = int(np.argmax(bad))
        kinds = []
        if np.isnan(arr).any():
            kinds.append("NaN")
        if np.isinf(arr).any():
            kinds.append("inf")
        raise UserError(
            f"{name} contains {' and '.join(kinds)}: {n_bad} of {n} rows are not "
            f"finite, first bad row index {first}: {arr[first].tolist()}"
        )
    if dim is not None and d != dim:
        raise UserError(
            f"{name} has state dimension {d} (shape {arr.shape}) but {dim} was expected"
        )
    return arr


def n_distinct_rows(states: np.ndarray) -> int:
    """Number of distinct rows of a 2-D array ``[N, d]``."""
    return int(np.unique(np.asarray(states), axis=0).shape[0])


def is_int(x: object) -> bool:
    """True for Python/numpy integers, False for bools and everything else."""
    return isinstance(x, Integral | np.integer) and not isinstance(x, bool | np.bool_)


def check_k(k: object, n_distinct: int) -> int:
    """Validate a number of RBF centres / KMeans clusters.

    Args:
        k: the number of centres; must be an int in ``[2, n_distinct - 1]``
            (one cluster is not a clustering, and silhouette needs at least one
            cluster with two distinct points).
        n_distinct: number of distinct states available.

    Returns:
        ``k`` as a Python int.

    Raises:
        ValueError: if ``k`` is not an integer or outside the range; the
            message gives the valid range.
    """
    if not is_int(k):
        raise UserError(f"K must be an integer; got {k!r} ({type(k).__name__})")
    k = int(k)
    hi = int(n_distinct) - 1
    if hi < 2:
        raise UserError(
            f"K={k} impossible: need at least 3 distinct states to choose K in "
            f"[2, n_distinct - 1]; got {n_distinct} distinct states"
        )
    if not 2 <= k <= hi:
        raise UserError(
            f"K must be in [2, {hi}] (2 <= K <= number of distinct states - 1 = "
            f"{n_distinct} - 1); got K={k}"
        )
    return k


def check_candidates(candidates: Iterable[object]) -> tuple[int, ...]:
    """Validate the candidate K values of the bandit.

    Args:
        candidates: iterable of integers, each ``>= 2``, non-empty, no
            duplicates.

    Returns:
        Tuple of Python ints in the given order.

    Raises:
        ValueError: if empty, not iterable, or any entry is not an integer
            ``>= 2``, or an entry repeats.
    """
    msg = (
        f"candidates must be a non-empty sequence of integers >= 2; got {candidates!r}"
    )
    if isinstance(candidates, np.ndarray):
        if candidates.ndim != 1:
            raise UserError(msg)
        cands = candidates.tolist()
    else:
        try:
            cands = list(candidates)
        except TypeError as err:
            raise UserError(msg) from err
    if not cands:
        raise UserError("candidates must be non-empty: give at least one K >= 2")
    bad = [c for c in cands if not is_int(c) or int(c) < 2]
    if bad:
        raise UserError(
            f"candidates must be integers >= 2; bad entries {bad!r} in {cands!r}"
        )
    out = tuple(int(c) for c in cands)
    if len(set(out)) != len(out):
        raise UserError(f"candidates must not repeat; got {list(out)!r}")
    return out
