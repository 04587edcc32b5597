"""The rules a demonstrations structure obeys, checked field by field (host numpy).

The layout is described in ``jaxirl.demos``; this module holds what makes one valid:
the field list and the dtype kind of each field, the format version this reader
knows, and :func:`validate`, which checks dtypes, shapes, episode boundaries,
finiteness, metadata and (optionally) the environment's observation size and action
space, raising :class:`DemosError` with a one-line message naming the source and the
field. ``jaxirl.demos`` re-exports all of it.
"""

from __future__ import annotations

import numpy as np

from envs.registry import get_spec
from envs.spec import is_discrete
from jaxirl.errors import UserError
from jaxirl.types import Demonstrations

__all__ = [
    "ARRAY_FIELDS",
    "FIELD_KINDS",
    "FORMAT_VERSION",
    "REQUIRED_METADATA",
    "DemosError",
    "check_dtype",
    "env_sizes",
    "episode_starts_for",
    "validate",
]

FORMAT_VERSION = 1
# numpy dtype kinds each array field may have ("f" floating, "i"/"u" integer, "b"
# bool), in the order of the fields in a file.
FIELD_KINDS = {
    "observations": "f",
    "actions": "fiu",
    "rewards": "f",
    "terminations": "b",
    "truncations": "b",
    "episode_starts": "iu",
    "episode_lengths": "iu",
}
ARRAY_FIELDS = tuple(FIELD_KINDS)
REQUIRED_METADATA = ("environment", "format_version")
_KIND_NAMES = {"f": "floating", "i": "integer", "u": "integer", "b": "bool"}


class DemosError(UserError):
    """A demonstrations file or structure is missing, unreadable or inconsistent."""


def check_dtype(source: str, field: str, a: np.ndarray) -> None:
    """Raises ``DemosError`` unless ``a``'s dtype kind is one ``field`` allows."""
    kind = a.dtype.kind
    if kind == "O":
        raise DemosError(f"{source}: field '{field}' is an object array; not allowed")
    allowed = FIELD_KINDS[field]
    if kind not in allowed:
        want = " or ".join(dict.fromkeys(_KIND_NAMES[k] for k in allowed))
        raise DemosError(
            f"{source}: field '{field}' has dtype {a.dtype}, expected {want}"
        )


def episode_starts_for(lengths: np.ndarray) -> np.ndarray:
    """``[E]`` offsets ``sum_{j<i} (T_j + 1)`` of each episode's first observation."""
    return np.concatenate([[0], np.cumsum(lengths + 1)[:-1]])


def _check_arrays(demos: Demonstrations, source: str) -> None:
    """Every array field is a numpy array of an allowed dtype."""
    for field in ARRAY_FIELDS:
        a = getattr(demos, field)
        if not isinstance(a, np.ndarray):
            raise DemosError(f"{source}: field '{field}' is not a numpy array")
        check_dtype(source, field, a)


def _check_episode_table(demos: Demonstrations, source: str) -> None:
    """``episode_starts``, ``episode_lengths``: 1-D, equally long, lengths >= 1."""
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


def _check_transition_shapes(demos: Demonstrations, source: str) -> None:
    """``actions``, ``rewards``, flags and ``observations`` agree with the lengths."""
    obs, act, lengths = demos.observations, demos.actions, demos.episode_lengths
    n, n_ep = int(lengths.sum()), lengths.shape[0]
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


def _check_episode_starts(demos: Demonstrations, source: str) -> None:
    """``episode_starts[i] = sum_{j<i} (T_j + 1)``."""
    lengths, starts = demos.episode_lengths, demos.episode_starts
    expected_starts = episode_starts_for(lengths)
    if not np.array_equal(starts, expected_starts):
        i = int(np.argmax(starts != expected_starts))
        raise DemosError(
            f"{source}: field 'episode_starts' is inconsistent with 'episode_lengths' "
            f"at episode {i} (got {int(starts[i])}, expected {int(expected_starts[i])})"
        )


def _check_finite(source: str, field: str, a: np.ndarray) -> None:
    """A floating ``a`` has no NaN/inf (the message gives the first bad index)."""
    if np.issubdtype(a.dtype, np.floating) and not np.isfinite(a).all():
        idx = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
        value = a[idx]
        raise DemosError(
            f"{source}: field '{field}' has a non-finite value ({value}) at index "
            f"{list(idx)} ({int((~np.isfinite(a)).sum())} bad values in all)"
        )


def _check_episode_ends(demos: Demonstrations, source: str) -> None:
    """Exactly one termination or truncation per episode, at its last step."""
    lengths, term, trunc = demos.episode_lengths, demos.terminations, demos.truncations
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
    if ended.sum() != lengths.shape[0]:
        n = int(lengths.sum())
        i = int(np.argmax(ended & ~np.isin(np.arange(n), last)))
        raise DemosError(
            f"{source}: field 'terminations'/'truncations' set at index {i}, before "
            f"its episode's last step (episode_lengths disagree)"
        )


def _check_metadata(meta: object, source: str) -> None:
    """A dict with the required keys and a ``format_version`` this reader knows."""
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


def env_sizes(env_name) -> tuple[int, bool, int]:
    """``(observation_size, discrete_actions, action_size)`` of a registered env (a
    name, spec or Env)."""
    try:
        spec = get_spec(env_name)
    except ValueError as err:
        raise DemosError(str(err)) from err
    env = spec.make()
    return int(env.observation_size), is_discrete(env), int(env.action_size)


def _check_environment(demos: Demonstrations, source: str, env_name) -> None:
    """Recorded in ``env_name`` (a name, spec or Env), with its state dimension and
    action space."""
    spec_or_name = env_name
    obs, act, meta = demos.observations, demos.actions, demos.metadata
    if not isinstance(env_name, str):  # a spec or a user's own Env object
        try:
            env_name = get_spec(env_name).name
        except ValueError as err:
            raise DemosError(str(err)) from err
    if meta["environment"] != env_name:
        raise DemosError(
            f"{source}: field 'metadata': recorded for environment "
            f"{meta['environment']!r}, expected {env_name!r}"
        )
    obs_size, discrete, action_size = env_sizes(spec_or_name)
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
    _check_arrays(demos, source)
    obs = demos.observations
    if obs.ndim != 2 or obs.shape[1] < 1:
        raise DemosError(
            f"{source}: field 'observations' must have shape [N + E, d], "
            f"got {obs.shape}"
        )
    _check_episode_table(demos, source)
    _check_transition_shapes(demos, source)
    _check_episode_starts(demos, source)
    for field in ("observations", "actions", "rewards"):
        _check_finite(source, field, getattr(demos, field))
    _check_episode_ends(demos, source)
    _check_metadata(demos.metadata, source)
    if env_name is not None:
        _check_environment(demos, source, env_name)
    return demos
