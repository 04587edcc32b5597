"""Expert demonstrations on disk (host-side I/O; nothing here is traced).

A demonstrations file is an ``.npz`` archive with Minari's field names, every
episode's arrays concatenated::

    observations     [N + E, d] float   each episode's T_i + 1 observations
    actions          [N] int | [N, a] float
    rewards          [N] float
    terminations     [N] bool           gymnasium's ``terminated``
    truncations      [N] bool           cut by a time limit / the demo length
    episode_starts   [E] int64          offset of each episode's first observation
    episode_lengths  [E] int64          T_i, transitions per episode
    metadata         []  str            JSON: environment, format_version, seed,
                                        expert_mean_return, expert_std_return, ...

with ``N = sum(T_i)`` transitions and ``E`` episodes; episode ``i``'s observations are
``observations[episode_starts[i] : episode_starts[i] + T_i + 1]`` (so
``episode_starts[i] = sum_{j<i} (T_j + 1)``) and its transitions are
``[sum_{j<i} T_j, ... + T_i)`` in the other arrays. Every episode ends with exactly one
termination or truncation and has none before its last step.

``load_demos`` reads with ``allow_pickle=False`` and validates everything, raising
``DemosError`` (a ``ValueError``) with a one-line message that names the file and the
field. ``save_demos`` validates too and writes atomically (a temporary file in the same
directory, then ``os.replace``). The checks (``validate``), the field list, the format
version and ``DemosError`` live in ``jaxirl.demos_validation`` and are re-exported here.

A local Minari dataset holds the same fields per episode; ``jaxirl.demos_minari``
reads and writes one, and ``load`` (what ``--demos`` calls) picks the reader: an
``.npz`` file, else a Minari dataset. Both readers end in ``from_arrays``, so a dataset
is checked exactly as a file is.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from typing import Any

import numpy as np

from jaxirl.checkpoint import atomic_write_bytes
from jaxirl.demos_validation import (
    ARRAY_FIELDS,
    FORMAT_VERSION,
    REQUIRED_METADATA,  # noqa: F401  (re-exported: ``demos.REQUIRED_METADATA``)
    DemosError,
    check_dtype,
    episode_starts_for,
    validate,
)
from jaxirl.types import Demonstrations

# What a file holds: the array fields and the JSON metadata string.
_FILE_FIELDS = (*ARRAY_FIELDS, "metadata")


# --------------------------------------------------------------------------- building
def from_episodes(episodes: Any, metadata: dict) -> Demonstrations:
    """Concatenates ragged episodes (``envs.gymnasium_adapter.Episodes``).

    Args:
      episodes: anything with list fields ``observations`` (``[T_i + 1, d]``),
        ``actions``, ``rewards``, ``terminations``, ``truncations`` (``[T_i]``).
      metadata: must name the ``environment``; ``format_version`` is set here, and
        ``expert_mean_return`` / ``expert_std_return`` default to the episodes' own
        return statistics when absent. Stored as it reads back from JSON.

    Returns:
      A validated ``Demonstrations``.
    """
    obs = [np.asarray(o, np.float32) for o in episodes.observations]
    if not obs:
        raise DemosError("from_episodes: no episodes")
    lengths = np.array([len(a) for a in episodes.actions], np.int64)
    actions = np.concatenate([np.asarray(a) for a in episodes.actions])
    if np.issubdtype(actions.dtype, np.integer):
        actions = actions.astype(np.int64)
    else:
        actions = actions.astype(np.float32)
    rewards = np.concatenate([np.asarray(r, np.float64) for r in episodes.rewards])
    starts = episode_starts_for(lengths).astype(np.int64)
    meta = dict(metadata)
    meta["format_version"] = FORMAT_VERSION
    returns = np.array([np.sum(r) for r in episodes.rewards], np.float64)
    meta.setdefault("num_episodes", len(lengths))
    meta.setdefault("expert_mean_return", float(returns.mean()))
    meta.setdefault("expert_std_return", float(returns.std()))
    try:  # as it will read back from the file (tuples become lists)
        meta = json.loads(json.dumps(meta, allow_nan=False))
    except (TypeError, ValueError) as err:
        raise DemosError(
            f"from_episodes: metadata is not JSON-serialisable: {err}"
        ) from err
    demos = Demonstrations(
        observations=np.concatenate(obs),
        actions=actions,
        rewards=rewards,
        terminations=np.concatenate(
            [np.asarray(t, bool) for t in episodes.terminations]
        ),
        truncations=np.concatenate([np.asarray(t, bool) for t in episodes.truncations]),
        episode_starts=starts,
        episode_lengths=lengths,
        metadata=meta,
    )
    validate(demos, "from_episodes")
    return demos


def expert_states(demos: Demonstrations, include_final: bool = False) -> np.ndarray:
    """All visited expert observations, ``[N, d]`` (float32).

    By default the pre-step observations ``s_0 .. s_{T_i - 1}`` of every episode: the
    states at which a policy acts and at which ``make_ppo``'s injected reward is
    evaluated, so expert and rollout feature expectations see the same kind of state.
    Each episode's final observation ``s_{T_i}`` is dropped (it has no action and, for a
    terminated episode, is out of bounds).

    Args:
      demos: the demonstrations.
      include_final: also keep each episode's final observation (``[N + E, d]``).

    Returns:
      ``[N, d]`` (or ``[N + E, d]``) observations in episode order.
    """
    if include_final:
        return demos.observations
    return demos.observations[transition_obs_index(demos)]


def live_fraction(demos: Demonstrations, horizon: int) -> float:
    """The expert's fraction of ``horizon``-step episodes spent alive.

    A terminated episode of ``T_i < horizon`` transitions spends the rest of the horizon
    in an absorbing state (``jaxirl.losses.live_fraction``, which this mirrors on the
    host); a truncated or cut one counts its own length. 1.0 when no episode terminated
    before the horizon.
    """
    lengths = demos.episode_lengths.astype(np.float64)
    ends = np.cumsum(demos.episode_lengths) - 1
    terminated = demos.terminations[ends].astype(np.float64)
    absorbed = terminated * np.maximum(horizon - lengths, 0.0)
    return float(lengths.sum() / max(lengths.sum() + absorbed.sum(), 1.0))


def held_ends(demos: Demonstrations, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """``(ends [E, d] float32, held [E] float32)``: the last state of each episode that
    terminated before ``horizon`` transitions, and the steps it is held for to the
    horizon (``horizon - T_i``; ``jaxirl.config.StaticConfig.hold_ends``). Empty when
    none did."""
    lengths = demos.episode_lengths
    ends = np.cumsum(lengths) - 1
    last = ends + np.arange(1, len(lengths) + 1)  # T_i + 1 observations an episode
    held = demos.terminations[ends] & (lengths < horizon)
    return (demos.observations[last[held]].astype(np.float32),
            (horizon - lengths[held]).astype(np.float32))


def supported_states(
    demos: Demonstrations, margin: float = 2.0, min_episodes: int = 3
) -> np.ndarray:
    """``[N]`` mask over ``expert_states``: the states the other episodes support.

    A state of episode ``e`` is supported when every coordinate lies in the range the
    *other* episodes cover, widened on each side by ``margin`` times that range. An
    episode that leaves where all the others go (a noisy expert's pole that falls and
    spins, its cart 38 m away) has its unsupported states masked; what every episode
    shares (each swing-up of a pendulum, the start transients of a steady controller)
    is kept. The reward's features are fitted on the supported states only (the
    standardiser, the bandit's clustering, the centres and widths), so a rare excursion
    cannot take a centre or stretch the units of the rest; the expert's feature
    expectation still averages over every state. With fewer than ``min_episodes``
    episodes every state counts.
    """
    obs = expert_states(demos)
    n_ep = demos.num_episodes
    if n_ep < min_episodes:
        return np.ones(len(obs), bool)
    episode_of = np.repeat(np.arange(n_ep), demos.episode_lengths)
    lo = np.stack([obs[episode_of == e].min(0) for e in range(n_ep)])
    hi = np.stack([obs[episode_of == e].max(0) for e in range(n_ep)])
    mask = np.ones(len(obs), bool)
    for e in range(n_ep):
        others = np.arange(n_ep) != e
        low, high = lo[others].min(0), hi[others].max(0)
        pad = margin * (high - low)
        mine = episode_of == e
        mask[mine] = np.all((obs[mine] >= low - pad) & (obs[mine] <= high + pad), axis=1)
    return mask


def transition_obs_index(demos: Demonstrations) -> np.ndarray:
    """``[N]`` index into ``observations`` of each ``s_t`` (plus one: ``s_{t+1}``)."""
    episode_of = np.repeat(np.arange(demos.num_episodes), demos.episode_lengths)
    return np.arange(demos.num_transitions, dtype=np.int64) + episode_of


# --------------------------------------------------------------------------- I/O
def save_demos(path: str | os.PathLike, demos: Demonstrations) -> None:
    """Validates ``demos`` and writes them to ``path`` (``.npz``) atomically.

    The archive is written to a temporary file in the destination directory and moved
    into place with ``os.replace``, so readers never see a partial file.
    """
    path = os.fspath(path)
    validate(demos, path)
    try:
        meta_json = json.dumps(demos.metadata, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as err:
        raise DemosError(
            f"{path}: field 'metadata' is not JSON-serialisable: {err}"
        ) from err
    arrays = {f: np.ascontiguousarray(getattr(demos, f)) for f in ARRAY_FIELDS}
    arrays["metadata"] = np.array(meta_json)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def _open_npz(path: str) -> np.lib.npyio.NpzFile:
    """Opens ``path`` with ``allow_pickle=False`` once it is known to be a zip file."""
    if not os.path.exists(path):
        raise DemosError(f"{path}: no such demonstrations file")
    if os.path.isdir(path):
        raise DemosError(f"{path}: is a directory, not a demonstrations file")
    if not zipfile.is_zipfile(path):
        with open(path, "rb") as f:
            head = f.read(4)
        if head == b"PK\x03\x04":
            raise DemosError(
                f"{path}: truncated or corrupt .npz archive (no zip directory)"
            )
        raise DemosError(f"{path}: not an .npz (zip) archive")
    try:
        return np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
        raise DemosError(f"{path}: unreadable .npz archive: {err}") from err


def _read_fields(npz: np.lib.npyio.NpzFile, path: str) -> dict[str, np.ndarray]:
    """Every field of ``_FILE_FIELDS``, refusing pickled object arrays."""
    keys = set(npz.files)
    for field in _FILE_FIELDS:
        if field not in keys:
            raise DemosError(f"{path}: missing key '{field}'")
    arrays = {}
    for field in _FILE_FIELDS:
        try:
            arrays[field] = npz[field]
        except ValueError as err:
            if "pickle" in str(err).lower():
                raise DemosError(
                    f"{path}: field '{field}' is a pickled object array; "
                    f"refusing to unpickle (allow_pickle=False)"
                ) from err
            raise DemosError(f"{path}: field '{field}' unreadable: {err}") from err
        except (OSError, EOFError, zipfile.BadZipFile, KeyError) as err:
            raise DemosError(
                f"{path}: field '{field}' unreadable (truncated or corrupt file): "
                f"{err}"
            ) from err
        if not isinstance(arrays[field], np.ndarray):  # a member that is not .npy
            raise DemosError(f"{path}: field '{field}' is not a numpy array (.npy)")
    return arrays


def _parse_metadata(raw_meta: np.ndarray, path: str) -> dict:
    """The metadata dict from its stored JSON string (a 0-d unicode array)."""
    if raw_meta.dtype.kind != "U" or raw_meta.shape != ():
        raise DemosError(
            f"{path}: field 'metadata' must be a JSON string, got dtype "
            f"{raw_meta.dtype} shape {raw_meta.shape}"
        )
    try:
        meta = json.loads(str(raw_meta))
    except json.JSONDecodeError as err:
        raise DemosError(f"{path}: field 'metadata' is not valid JSON: {err}") from err
    if not isinstance(meta, dict):
        raise DemosError(f"{path}: field 'metadata' is not a JSON object")
    return meta


def load_demos(path: str | os.PathLike, env_name: str | None = None) -> Demonstrations:
    """Reads and validates a demonstrations file.

    Args:
      path: an ``.npz`` written by ``save_demos``.
      env_name: when given, the file must have been recorded in that environment
        and match its observation size and action space.

    Returns:
      ``Demonstrations`` (observations as float32).

    Raises:
      DemosError: one line naming the file and the field: missing file, not an
        ``.npz`` archive, truncated or corrupt file, missing key, wrong dtype,
        pickled object array, NaN/inf (with the first bad index), inconsistent
        episode boundaries, a state dimension or environment that does not match.
    """
    path = os.fspath(path)
    with _open_npz(path) as npz:
        arrays = _read_fields(npz, path)
    meta = _parse_metadata(arrays.pop("metadata"), path)
    return from_arrays(arrays, meta, path, env_name)


def from_arrays(
    arrays: dict[str, np.ndarray], meta: dict, source: str, env_name=None
) -> Demonstrations:
    """``Demonstrations`` of the array fields as read from disk, validated.

    The one path every reader (``load_demos``, ``jaxirl.demos_minari``) ends in: each
    field's dtype kind is checked before any cast (integer observations or float flags
    are refused, not converted), then observations become float32 and the episode
    table int64, then ``validate``.

    Args:
      arrays: every field of ``ARRAY_FIELDS``.
      meta: the metadata dict.
      source: what to call the data in messages (the file or dataset).
      env_name: as ``validate``'s.

    Raises:
      DemosError: as ``validate``.
    """
    arrays = dict(arrays)
    for field in ARRAY_FIELDS:
        check_dtype(source, field, arrays[field])
    arrays["observations"] = arrays["observations"].astype(np.float32, copy=False)
    arrays["episode_starts"] = arrays["episode_starts"].astype(np.int64, copy=False)
    arrays["episode_lengths"] = arrays["episode_lengths"].astype(np.int64, copy=False)
    demos = Demonstrations(metadata=meta, **arrays)
    return validate(demos, source, env_name)


def is_npz_source(source: str | os.PathLike) -> bool:
    """Whether ``load`` reads ``source`` as an ``.npz`` file: an existing file, or a
    name ending in ``.npz`` (so a missing one is reported as a missing file)."""
    source = os.fspath(source)
    return os.path.isfile(source) or source.lower().endswith(".npz")


__all__ = [
    "ARRAY_FIELDS",
    "FORMAT_VERSION",
    "Demonstrations",
    "DemosError",
    "expert_states",
    "from_arrays",
    "from_episodes",
    "is_npz_source",
    "load_demos",
    "save_demos",
    "transition_obs_index",
    "validate",
]
