"""Minari datasets as demonstrations (host-side I/O; needs the optional ``minari``).

A Minari dataset (Farama's format for offline RL data) stores, episode by episode, the
fields of a ``jaxirl.demos`` file before they are concatenated: ``observations``
``[T + 1, d]``, ``actions``, ``rewards``, ``terminations``, ``truncations`` ``[T]``. It
is a directory ``<root>/<dataset id>/data`` holding ``metadata.json`` (the spaces, the
gymnasium env spec if any, Minari's own fields) and ``main_data.hdf5``, where
``<root>`` is ``$MINARI_DATASETS_PATH``, or Minari's default ``~/.minari/datasets``
when that is unset.

Reading (``load_minari``, what ``--demos`` does with anything but an ``.npz`` file):
``source`` is an existing directory (the dataset's own, holding ``data/``, or that
``data/`` itself), else a dataset id looked up under the root. Nothing is downloaded:
this module never calls Minari's download functions, and a missing id is a one-line
error (``minari download ID`` fetches a published dataset first). The episodes are
read through ``minari.MinariDataset`` and end in ``jaxirl.demos.from_arrays``, the
checks of an ``.npz`` file (dtypes, shapes, finiteness, episode ends, the environment's
observation size and action space). Before that, the dataset's own spaces are checked
(a flat ``Box`` of observations, ``Discrete`` or flat ``Box`` actions, the sizes of the
environment's), and each episode's arrays against each other and the spaces, so a
malformed episode is named by its index. The metadata must hold both spaces: for a
dataset that names only an environment, Minari would make that environment to find
them, importing whatever module its env spec names.

The recorded environment is the ``environment`` of the metadata's ``jaxirl`` entry
(what ``save_minari`` writes), else the id of the dataset's gymnasium env spec
(gymnasium's ``CartPole-v1`` is ``--env CartPole-v1``). A dataset with neither is taken
to be of the environment it is loaded for: then only its spaces and shapes can tell a
wrong one.

Writing (``jaxirl.experts.minari_writer.save_minari``, ``python -m jaxirl.experts
--format minari --out ID``) makes
a dataset with ``minari.create_dataset_from_buffers`` under the root, ``ID`` in
Minari's form ``(namespace/)name-v<version>``, so Minari's own tools (``minari list
local``, ``minari.load_dataset(ID)``) and ``--demos ID`` find it. The ``jaxirl`` entry
of its metadata is the ``.npz`` file's whole metadata (the demonstrator, its evaluated
return, the seed, the PPO config), so a run on the dataset reports what a run on the
file reports. The dataset is made in a temporary root beside the real one and renamed
into place: an existing dataset is never overwritten, and a failed write leaves
nothing.
"""

from __future__ import annotations

import json
import os
import re

import numpy as np

from envs.registry import get_spec
from jaxirl.demos import from_arrays, is_npz_source, load_demos
from jaxirl.demos_validation import (
    FORMAT_VERSION,
    DemosError,
    check_dtype,
    env_sizes,
    episode_starts_for,
)
from jaxirl.types import Demonstrations

__all__ = [
    "datasets_root",
    "find_dataset",
    "import_minari",
    "load",
    "load_minari",
]

# Minari's id characters ([-_\w] and "/" between parts: no "." or "..", so an id stays
# under the root); writing also needs the version, without which Minari cannot read
# the dataset's spec back (``parse_dataset_id``, which also has the last word).
_ID_RE = re.compile(r"[-\w]+(?:/[-\w]+)*")
_METADATA_FILE = "metadata.json"
# What Minari raises on a malformed dataset: it checks with ``assert`` and lets
# h5py's and json's errors through.
_READ_ERRORS = (
    AssertionError, AttributeError, IndexError, KeyError, NotImplementedError,
    OSError, TypeError, ValueError,
)


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split()) or type(err).__name__


def import_minari():
    """The ``minari`` module, its HDF5 backend (h5py) loadable; else ``DemosError``."""
    try:
        import h5py  # noqa: F401  (the storage backend minari[hdf5] brings)
        import minari
    except ImportError as err:
        raise DemosError(
            "Minari datasets need the optional 'minari' package with its HDF5 "
            f"backend (pip install 'jaxirl[minari]'): {_one_line(err)}"
        ) from err
    return minari


def datasets_root() -> str:
    """Minari's datasets root: ``$MINARI_DATASETS_PATH``, else ``~/.minari/datasets``.

    Minari's own rule (``minari.storage.datasets_root_dir.get_dataset_path``), without
    its side effect of creating the directory when a dataset is only looked up.
    """
    root = os.environ.get("MINARI_DATASETS_PATH")
    if root is None:
        root = os.path.join(os.path.expanduser("~"), ".minari", "datasets")
    return root


# ------------------------------------------------------------------------- reading
def find_dataset(source: str | os.PathLike) -> tuple[str, str]:
    """``(data directory, name in messages)`` of a dataset directory or id.

    Args:
      source: a directory holding ``data/metadata.json`` (or ``metadata.json``), or a
        dataset id under ``datasets_root()``.

    Raises:
      DemosError: a directory that is not a dataset, or no such local dataset.
    """
    source = os.fspath(source)
    if os.path.isdir(source):
        for data in (os.path.join(source, "data"), source):
            if os.path.isfile(os.path.join(data, _METADATA_FILE)):
                return data, source
        raise DemosError(
            f"{source}: a directory, but not a Minari dataset (no data/"
            f"{_METADATA_FILE} in it)"
        )
    if not _ID_RE.fullmatch(source):
        raise DemosError(f"{source}: no such .npz file or Minari dataset directory")
    data = os.path.join(datasets_root(), source, "data")
    if os.path.isfile(os.path.join(data, _METADATA_FILE)):
        return data, source
    raise DemosError(
        f"{source}: no such .npz file, Minari dataset directory or local Minari "
        f"dataset (nothing at {data}; datasets are never downloaded: `minari "
        f"download {source}` fetches a published one)"
    )


def _raw_metadata(data_path: str, name: str) -> dict:
    """``metadata.json`` as stored; refuses one without both spaces."""
    path = os.path.join(data_path, _METADATA_FILE)
    try:
        with open(path) as f:
            raw = json.load(f)
    except (OSError, ValueError) as err:
        raise DemosError(
            f"{name}: unreadable Minari metadata {path}: {_one_line(err)}"
        ) from err
    if not isinstance(raw, dict):
        raise DemosError(f"{name}: Minari metadata {path} is not a JSON object")
    for key in ("observation_space", "action_space"):
        if not isinstance(raw.get(key), str):
            raise DemosError(
                f"{name}: Minari metadata lacks '{key}' (not made from the env spec: "
                "that would import the module it names)"
            )
    return raw


def _describe(space) -> str:
    n = getattr(space, "n", None)
    if n is not None:
        return f"{type(space).__name__}({int(n)})"
    return f"{type(space).__name__}{tuple(getattr(space, 'shape', None) or ())}"


def _check_spaces(dataset, name: str, env_name) -> None:
    """Flat ``Box`` observations; ``Discrete`` (from 0) or flat ``Box`` actions; with
    ``env_name``, that environment's observation size and action space."""
    from gymnasium import spaces

    obs_space, act_space = dataset.observation_space, dataset.action_space
    if not (isinstance(obs_space, spaces.Box) and len(obs_space.shape) == 1):
        raise DemosError(
            f"{name}: field 'observation_space' must be a flat Box [d], got "
            f"{_describe(obs_space)}"
        )
    if isinstance(act_space, spaces.Discrete):
        if int(act_space.start) != 0:
            raise DemosError(
                f"{name}: field 'action_space' is Discrete({int(act_space.n)}) "
                f"starting at {int(act_space.start)}, expected actions from 0"
            )
    elif not (isinstance(act_space, spaces.Box) and len(act_space.shape) == 1):
        raise DemosError(
            f"{name}: field 'action_space' must be Discrete or a flat Box [a], got "
            f"{_describe(act_space)}"
        )
    if env_name is None:
        return
    try:
        label = get_spec(env_name).name
    except ValueError as err:
        raise DemosError(str(err)) from err
    obs_size, discrete, action_size = env_sizes(env_name)
    if obs_space.shape != (obs_size,):
        raise DemosError(
            f"{name}: field 'observation_space' is {_describe(obs_space)}, but "
            f"{label} observations have {obs_size} coordinates"
        )
    if discrete:
        ok = isinstance(act_space, spaces.Discrete) and act_space.n == action_size
        want = f"Discrete({action_size})"
    else:
        ok = isinstance(act_space, spaces.Box) and act_space.shape == (action_size,)
        want = f"Box({action_size},)"
    if not ok:
        raise DemosError(
            f"{name}: field 'action_space' is {_describe(act_space)}, but {label} "
            f"takes {want}"
        )


def _episode_arrays(ep, i: int, name: str, obs_shape, act_shape) -> tuple:
    """One episode's five arrays, checked against each other and the spaces."""
    source = f"{name} episode {i}"
    o, a = ep.observations, ep.actions
    if not isinstance(o, np.ndarray) or not isinstance(a, np.ndarray):
        raise DemosError(f"{source}: observations and actions must be arrays")
    arrays = {
        "observations": o,
        "actions": a,
        "rewards": np.asarray(ep.rewards),
        "terminations": np.asarray(ep.terminations),
        "truncations": np.asarray(ep.truncations),
    }
    for field, x in arrays.items():
        check_dtype(source, field, x)
    for field, x, space_shape, rows in (
        ("observations", o, obs_shape, "T + 1"), ("actions", a, act_shape, "T")
    ):
        if x.ndim < 1 or x.shape[1:] != space_shape:
            want = ", ".join([rows, *map(str, space_shape)])
            raise DemosError(
                f"{source}: field '{field}' has shape {x.shape}, expected [{want}] "
                "(the dataset's space)"
            )
    t = a.shape[0]
    for field, x in arrays.items():
        want = t + 1 if field == "observations" else t
        if x.ndim < 1 or x.shape[0] != want:
            raise DemosError(
                f"{source}: field '{field}' has {x.shape[0] if x.ndim else 0} "
                f"entries, expected {want} ({t} actions"
                f"{' + 1' if field == 'observations' else ''})"
            )
    return tuple(arrays.values())


def _read_episodes(dataset, name: str) -> list[tuple]:
    """Every episode's arrays (``_episode_arrays``) in the dataset's order."""
    obs_shape = tuple(dataset.observation_space.shape)
    act_shape = tuple(getattr(dataset.action_space, "shape", None) or ())
    episodes, it = [], dataset.iterate_episodes()
    while True:  # only Minari's reading is caught, not the checks' own errors
        try:
            ep = next(it)
        except StopIteration:
            break
        except _READ_ERRORS as err:
            raise DemosError(
                f"{name}: unreadable Minari episode {len(episodes)}: {_one_line(err)}"
            ) from err
        episodes.append(_episode_arrays(ep, len(episodes), name, obs_shape, act_shape))
    if not episodes:
        raise DemosError(f"{name}: field 'episode_lengths' is empty (no episodes)")
    return episodes


def _metadata(raw: dict, dataset, episodes, name: str, env_name) -> dict:
    """The demonstrations' metadata: the ``jaxirl`` entry, else one made as
    ``demos.from_episodes`` makes it (the recorded environment, the episodes' own
    return statistics); the dataset id under ``minari_dataset``."""
    stored = raw.get("jaxirl")
    if stored is not None:
        if not isinstance(stored, dict):
            raise DemosError(f"{name}: Minari metadata entry 'jaxirl' is not an object")
        meta = dict(stored)
    else:
        env_spec = dataset.env_spec
        environment = getattr(env_spec, "id", None)
        if environment is None and env_name is not None:
            environment = get_spec(env_name).name  # nothing recorded: the spaces tell
        returns = np.array([np.sum(ep[2], dtype=np.float64) for ep in episodes])
        meta = {
            "environment": environment,
            "format_version": FORMAT_VERSION,
            "num_episodes": len(episodes),
            "expert_mean_return": float(returns.mean()),
            "expert_std_return": float(returns.std()),
        }
    meta["minari_dataset"] = str(raw.get("dataset_id", name))
    return meta


def load_minari(source: str | os.PathLike, env_name=None) -> Demonstrations:
    """Reads and validates a local Minari dataset.

    Args:
      source: a dataset directory or a dataset id under ``datasets_root()``
        (``find_dataset``); never downloaded.
      env_name: when given, the dataset must be of that environment (its recorded
        environment, its spaces, its arrays).

    Returns:
      ``Demonstrations`` (observations as float32); ``metadata`` is the dataset's
      ``jaxirl`` entry (or one made from the episodes) with ``minari_dataset`` added.

    Raises:
      DemosError: one line naming the dataset: minari missing, no such dataset, a
        malformed one (metadata, spaces, an episode's arrays), or anything the
        ``.npz`` checks refuse.
    """
    data_path, name = find_dataset(source)
    minari = import_minari()
    raw = _raw_metadata(data_path, name)
    try:
        dataset = minari.MinariDataset(data_path)
    except _READ_ERRORS as err:
        raise DemosError(
            f"{name}: unreadable Minari dataset: {_one_line(err)}"
        ) from err
    _check_spaces(dataset, name, env_name)
    episodes = _read_episodes(dataset, name)
    obs, act, rew, term, trunc = (list(f) for f in zip(*episodes))
    lengths = np.array([len(a) for a in act], np.int64)
    arrays = {
        "observations": np.concatenate(obs),
        "actions": np.concatenate(act),
        "rewards": np.concatenate(rew),
        "terminations": np.concatenate(term),
        "truncations": np.concatenate(trunc),
        "episode_starts": episode_starts_for(lengths).astype(np.int64),
        "episode_lengths": lengths,
    }
    meta = _metadata(raw, dataset, episodes, name, env_name)
    return from_arrays(arrays, meta, name, env_name)


def load(source: str | os.PathLike, env_name=None) -> Demonstrations:
    """What ``--demos`` names: an ``.npz`` file or a local Minari dataset.

    Args:
      source: an ``.npz`` file (``jaxirl.demos.is_npz_source``: read by
        ``jaxirl.demos.load_demos``); else a Minari dataset, a directory or a dataset
        id under ``$MINARI_DATASETS_PATH`` (``load_minari``; never downloaded).
      env_name: when given, the data must have been recorded in that environment.

    Raises:
      DemosError: one line, as ``load_demos`` / ``load_minari``.
    """
    if is_npz_source(source):
        return load_demos(source, env_name)
    return load_minari(source, env_name)
