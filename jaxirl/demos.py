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
directory, then ``os.replace``).
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from typing import Any, NamedTuple

import numpy as np

from jaxirl.checkpoint import atomic_write_bytes

FORMAT_VERSION = 1
ARRAY_FIELDS = (
    "observations",
    "actions",
    "rewards",
    "terminations",
    "truncations",
    "episode_starts",
    "episode_lengths",
)
REQUIRED_METADATA = ("environment", "format_version")


class DemosError(ValueError):
    """A demonstrations file or structure is missing, unreadable or inconsistent."""


class Demonstrations(NamedTuple):
    """Concatenated expert episodes (see the module docstring for the layout).

    Attributes:
      observations: ``[N + E, d]`` float32, each episode's final observation included.
      actions: ``[N]`` int64 (discrete) or ``[N, a]`` float32.
      rewards: ``[N]`` float64 true rewards.
      terminations: ``[N]`` bool.
      truncations: ``[N]`` bool.
      episode_starts: ``[E]`` int64 offsets into ``observations``.
      episode_lengths: ``[E]`` int64 transitions per episode ``T_i``.
      metadata: JSON-serialisable dict; ``environment`` and ``format_version`` at
        least; ``from_episodes`` / the experts CLI add ``seed``,
        ``expert_mean_return``, ``expert_std_return``.
    """

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray
    episode_starts: np.ndarray
    episode_lengths: np.ndarray
    metadata: dict

    @property
    def num_episodes(self) -> int:
        return int(self.episode_lengths.shape[0])

    @property
    def num_transitions(self) -> int:
        return int(self.actions.shape[0])

    @property
    def returns(self) -> np.ndarray:
        """``[E]`` undiscounted return of each episode."""
        ends = np.cumsum(self.episode_lengths)
        sums = np.add.reduceat(self.rewards, ends - self.episode_lengths)
        return np.where(self.episode_lengths > 0, sums, 0.0)

    def episode(self, i: int) -> dict[str, np.ndarray]:
        """Episode ``i``: observations ``[T_i + 1, d]``, the other fields ``[T_i]``."""
        t0 = int(self.episode_starts[i]) - i
        n = int(self.episode_lengths[i])
        o0 = int(self.episode_starts[i])
        return {
            "observations": self.observations[o0 : o0 + n + 1],
            "actions": self.actions[t0 : t0 + n],
            "rewards": self.rewards[t0 : t0 + n],
            "terminations": self.terminations[t0 : t0 + n],
            "truncations": self.truncations[t0 : t0 + n],
        }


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
    starts = np.concatenate([[0], np.cumsum(lengths + 1)[:-1]]).astype(np.int64)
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


def transition_obs_index(demos: Demonstrations) -> np.ndarray:
    """``[N]`` index into ``observations`` of each ``s_t`` (plus one: ``s_{t+1}``)."""
    episode_of = np.repeat(np.arange(demos.num_episodes), demos.episode_lengths)
    return np.arange(demos.num_transitions, dtype=np.int64) + episode_of


# --------------------------------------------------------------------------- validation
def _first_bad(a: np.ndarray) -> tuple[int, ...]:
    bad = np.argwhere(~np.isfinite(a))[0]
    return tuple(int(i) for i in bad)


def _check_finite(source: str, field: str, a: np.ndarray) -> None:
    if np.issubdtype(a.dtype, np.floating) and not np.isfinite(a).all():
        idx = _first_bad(a)
        value = a[idx]
        raise DemosError(
            f"{source}: field '{field}' has a non-finite value ({value}) at index "
            f"{list(idx)} ({int((~np.isfinite(a)).sum())} bad values in all)"
        )


def _check_dtype(source: str, field: str, a: np.ndarray) -> None:
    kind = a.dtype.kind
    if kind == "O":
        raise DemosError(f"{source}: field '{field}' is an object array; not allowed")
    allowed = {
        "observations": "f",
        "actions": "fiu",
        "rewards": "f",
        "terminations": "b",
        "truncations": "b",
        "episode_starts": "iu",
        "episode_lengths": "iu",
    }[field]
    names = {"f": "floating", "i": "integer", "u": "integer", "b": "bool"}
    if kind not in allowed:
        want = " or ".join(dict.fromkeys(names[k] for k in allowed))
        raise DemosError(
            f"{source}: field '{field}' has dtype {a.dtype}, expected {want}"
        )


def _env_sizes(env_name: str) -> tuple[int, bool, int]:
    import envs  # the port only (brax); imported lazily, I/O code needs it rarely

    if env_name not in envs.ENV_NAMES:
        raise DemosError(
            f"unknown environment {env_name!r}; known: {', '.join(envs.ENV_NAMES)}"
        )
    env = envs.make(env_name)
    return int(env.observation_size), bool(env.discrete_actions), int(env.action_size)


def validate(
    demos: Demonstrations, source: str = "demonstrations", env_name: str | None = None
) -> Demonstrations:
    """Checks dtypes, shapes, episode boundaries, finiteness and metadata.

    Args:
      demos: the structure to check.
      source: what to call it in messages (the file name when loading).
      env_name: when given, also check the state dimension and action space against
        that environment and the recorded ``metadata["environment"]``.

    Returns:
      ``demos`` unchanged.

    Raises:
      DemosError: naming ``source`` and the offending field.
    """
    for field in ARRAY_FIELDS:
        a = getattr(demos, field)
        if not isinstance(a, np.ndarray):
            raise DemosError(f"{source}: field '{field}' is not a numpy array")
        _check_dtype(source, field, a)
    obs, act = demos.observations, demos.actions
    if obs.ndim != 2 or obs.shape[1] < 1:
        raise DemosError(
            f"{source}: field 'observations' must have shape [N + E, d], "
            f"got {obs.shape}"
        )
    for field in ("episode_starts", "episode_lengths"):
        if getattr(demos, field).ndim != 1:
            raise DemosError(f"{source}: field '{field}' must be 1-D")
    lengths, starts = demos.episode_lengths, demos.episode_starts
    n_ep = lengths.shape[0]
    if n_ep < 1:
        raise DemosError(f"{source}: field 'episode_lengths' is empty (no episodes)")
    if starts.shape[0] != n_ep:
        raise DemosError(
            f"{source}: field 'episode_starts' has {starts.shape[0]} entries, "
            f"'episode_lengths' {n_ep}"
        )
    if (lengths < 1).any():
        i = int(np.argmax(lengths < 1))
        raise DemosError(
            f"{source}: field 'episode_lengths' has a length < 1 at episode {i}"
        )
    n = int(lengths.sum())
    if act.ndim not in (1, 2) or act.shape[0] != n:
        raise DemosError(
            f"{source}: field 'actions' has shape {act.shape}, expected [{n}] or "
            f"[{n}, a] (sum of episode_lengths)"
        )
    for field in ("rewards", "terminations", "truncations"):
        a = getattr(demos, field)
        if a.shape != (n,):
            raise DemosError(
                f"{source}: field '{field}' has shape {a.shape}, expected ({n},) "
                f"(sum of episode_lengths)"
            )
    if obs.shape[0] != n + n_ep:
        raise DemosError(
            f"{source}: field 'observations' has {obs.shape[0]} rows, expected "
            f"{n + n_ep} (transitions + one final observation per episode)"
        )
    expected_starts = np.concatenate([[0], np.cumsum(lengths + 1)[:-1]])
    if not np.array_equal(starts, expected_starts):
        i = int(np.argmax(starts != expected_starts))
        raise DemosError(
            f"{source}: field 'episode_starts' is inconsistent with 'episode_lengths' "
            f"at episode {i} (got {int(starts[i])}, expected {int(expected_starts[i])})"
        )
    for field in ("observations", "actions", "rewards"):
        _check_finite(source, field, getattr(demos, field))
    term, trunc = demos.terminations, demos.truncations
    if (term & trunc).any():
        i = int(np.argmax(term & trunc))
        raise DemosError(
            f"{source}: fields 'terminations'/'truncations' are both set at index {i}"
        )
    last = np.cumsum(lengths) - 1
    ended = term | trunc
    if not ended[last].all():
        i = int(np.argmax(~ended[last]))
        raise DemosError(
            f"{source}: field 'terminations'/'truncations': episode {i} does not end "
            f"with a termination or truncation"
        )
    if ended.sum() != n_ep:
        i = int(np.argmax(ended & ~np.isin(np.arange(n), last)))
        raise DemosError(
            f"{source}: field 'terminations'/'truncations' set at index {i}, before "
            f"its episode's last step (episode_lengths disagree)"
        )
    meta = demos.metadata
    if not isinstance(meta, dict):
        raise DemosError(f"{source}: field 'metadata' is not a dict")
    for k in REQUIRED_METADATA:
        if k not in meta:
            raise DemosError(f"{source}: field 'metadata' lacks the key '{k}'")
    if not isinstance(meta["format_version"], int) or not (
        1 <= meta["format_version"] <= FORMAT_VERSION
    ):
        raise DemosError(
            f"{source}: field 'metadata': unsupported format_version "
            f"{meta['format_version']!r} (this reader knows 1..{FORMAT_VERSION})"
        )
    if env_name is not None:
        if meta["environment"] != env_name:
            raise DemosError(
                f"{source}: field 'metadata': recorded for environment "
                f"{meta['environment']!r}, expected {env_name!r}"
            )
        obs_size, discrete, action_size = _env_sizes(env_name)
        if obs.shape[1] != obs_size:
            raise DemosError(
                f"{source}: field 'observations' has state dimension {obs.shape[1]}, "
                f"but {env_name} observations have {obs_size}"
            )
        if discrete:
            if act.ndim != 1 or act.dtype.kind not in "iu":
                raise DemosError(
                    f"{source}: field 'actions' must be [N] integers for {env_name}, "
                    f"got shape {act.shape} dtype {act.dtype}"
                )
            if act.size and (act.min() < 0 or act.max() >= action_size):
                raise DemosError(
                    f"{source}: field 'actions' has values outside "
                    f"[0, {action_size}) for {env_name}"
                )
        elif act.ndim != 2 or act.shape[1] != action_size or act.dtype.kind != "f":
            raise DemosError(
                f"{source}: field 'actions' must be [N, {action_size}] floats for "
                f"{env_name}, got shape {act.shape} dtype {act.dtype}"
            )
    return demos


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
        npz = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
        raise DemosError(f"{path}: unreadable .npz archive: {err}") from err
    with npz:
        keys = set(npz.files)
        for field in (*ARRAY_FIELDS, "metadata"):
            if field not in keys:
                raise DemosError(f"{path}: missing key '{field}'")
        arrays = {}
        for field in (*ARRAY_FIELDS, "metadata"):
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
    raw_meta = arrays.pop("metadata")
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
    for field, a in arrays.items():
        _check_dtype(path, field, a)
    arrays["observations"] = arrays["observations"].astype(np.float32, copy=False)
    arrays["episode_starts"] = arrays["episode_starts"].astype(np.int64, copy=False)
    arrays["episode_lengths"] = arrays["episode_lengths"].astype(np.int64, copy=False)
    demos = Demonstrations(metadata=meta, **arrays)
    return validate(demos, path, env_name)


def load_minari(dataset_id: str) -> Demonstrations:
    """Converts a Minari dataset (needs the optional ``minari`` package).

    Args:
      dataset_id: a locally available Minari dataset id (Minari's own download
        rules apply; this function does not fetch anything itself).

    Returns:
      ``Demonstrations`` whose metadata names the dataset and its environment id.
    """
    try:
        import minari
    except ImportError as err:
        raise DemosError(
            "load_minari needs the optional 'minari' package (pip install minari)"
        ) from err
    try:
        dataset = minari.load_dataset(dataset_id)
    except Exception as err:  # minari raises several types for unknown ids
        raise DemosError(f"minari dataset {dataset_id!r}: cannot load: {err}") from err
    obs, act, rew, term, trunc = [], [], [], [], []
    for ep in dataset.iterate_episodes():
        o = np.asarray(ep.observations)
        if o.dtype == object or o.ndim != 2:
            raise DemosError(
                f"minari dataset {dataset_id!r}: field 'observations' must be a flat "
                f"[T + 1, d] array per episode, got {o.shape} {o.dtype}"
            )
        obs.append(o)
        act.append(np.asarray(ep.actions))
        rew.append(np.asarray(ep.rewards))
        term.append(np.asarray(ep.terminations, bool))
        trunc.append(np.asarray(ep.truncations, bool))

    class _Episodes(NamedTuple):
        observations: list
        actions: list
        rewards: list
        terminations: list
        truncations: list

    env_id = None
    spec = getattr(dataset, "spec", None)
    env_spec = getattr(spec, "env_spec", None)
    if env_spec is not None:
        env_id = getattr(env_spec, "id", None)
    meta = {"environment": env_id or dataset_id, "minari_dataset": dataset_id}
    return from_episodes(_Episodes(obs, act, rew, term, trunc), meta)


__all__ = [
    "ARRAY_FIELDS",
    "FORMAT_VERSION",
    "Demonstrations",
    "DemosError",
    "expert_states",
    "from_episodes",
    "load_demos",
    "load_minari",
    "save_demos",
    "transition_obs_index",
    "validate",
]
