"""Demonstrations written as a Minari dataset (``python -m jaxirl.experts --format
minari``; the reading side and the format are ``jaxirl.demos_minari``'s)."""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import tempfile
import warnings

import numpy as np

from envs.registry import get_spec
from envs.spec import is_discrete
from jaxirl.demos_minari import datasets_root, import_minari
from jaxirl.demos_validation import DemosError, validate
from jaxirl.types import Demonstrations

__all__ = ["check_new_dataset", "save_minari"]

# Writing needs the version, without which Minari cannot read the dataset's spec back
# (``parse_dataset_id``, which also has the last word).
# Minari's reminders of optional fields (author, permalink, ...) a toolkit cannot know.
_NAGS = r"`\w+` is set to None|env_spec is None"
_NEW_ID_RE = re.compile(r"(?:[-\w]+/)*[-\w]+-v\d+")


def check_new_dataset(dataset_id: str) -> str:
    """The directory ``save_minari`` would make for ``dataset_id``.

    Raises:
      DemosError: minari missing, a malformed id, an existing dataset, or a root
        that cannot be written.
    """
    import_minari()
    from minari.dataset.minari_dataset import parse_dataset_id

    try:  # Minari's own rule (a namespace of 2 characters or more, ...), and a version
        ok = parse_dataset_id(dataset_id) is not None
    except (TypeError, ValueError):  # TypeError: no version
        ok = False
    if not (ok and _NEW_ID_RE.fullmatch(dataset_id)):
        raise DemosError(
            f"{dataset_id!r} is not a Minari dataset id: (namespace/)name-v<version>, "
            "e.g. cartpole/scripted-v0"
        )
    root = datasets_root()
    path = os.path.join(root, dataset_id)
    if os.path.exists(path):
        raise DemosError(
            f"Minari dataset {dataset_id!r} already exists at {path}; choose another "
            f"id or version (`minari delete {dataset_id}` removes it)"
        )
    try:
        os.makedirs(root, exist_ok=True)
    except OSError as err:
        raise DemosError(
            f"cannot create the Minari datasets root {root}: {err}"
        ) from None
    if not os.access(root, os.W_OK):
        raise DemosError(f"the Minari datasets root {root} is not writable")
    return path


def _env_or_spaces(spec) -> dict:
    """``create_dataset_from_buffers``' environment arguments: the gymnasium id when
    the environment is gymnasium's own (its env spec is recorded, so Minari can
    recover it), else the spaces of the JAX environment."""
    from gymnasium import spaces

    if spec.gym_id == spec.name and spec.gym_wrapper is None:
        return {"env": spec.gym_id}
    env = spec.make()
    obs = spaces.Box(-np.inf, np.inf, (int(env.observation_size),), np.float32)
    if is_discrete(env):
        act = spaces.Discrete(int(env.action_size))
    else:
        lo, hi = spec.action_bounds
        act = spaces.Box(lo, hi, (int(env.action_size),), np.float32)
    return {"observation_space": obs, "action_space": act}


@contextlib.contextmanager
def _datasets_root(root: str):
    """Minari's datasets root set to ``root`` for the block (its environment variable,
    which Minari reads at each call)."""
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = root
    try:
        yield
    finally:
        if old is None:
            del os.environ["MINARI_DATASETS_PATH"]
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def save_minari(dataset_id: str, demos: Demonstrations) -> str:
    """Validates ``demos`` and writes them as the Minari dataset ``dataset_id``.

    Args:
      dataset_id: ``(namespace/)name-v<version>``, made under ``datasets_root()``; it
        must not exist yet.
      demos: demonstrations whose ``metadata["environment"]`` is registered.

    Returns:
      The dataset's directory (``<root>/<dataset_id>``).

    Raises:
      DemosError: as ``check_new_dataset`` and ``validate``; metadata that is not
        JSON.
    """
    minari = import_minari()
    from minari.data_collector import EpisodeBuffer

    path = check_new_dataset(dataset_id)
    validate(demos, dataset_id)
    try:
        meta = json.loads(json.dumps(demos.metadata, allow_nan=False))
        spec = get_spec(meta["environment"])
    except (TypeError, ValueError) as err:
        raise DemosError(f"{dataset_id}: field 'metadata': {err}") from err
    ends = np.cumsum(demos.episode_lengths)
    buffers = [
        EpisodeBuffer(
            observations=demos.observations[s : s + t + 1],
            actions=demos.actions[e - t : e],
            rewards=demos.rewards[e - t : e],
            terminations=demos.terminations[e - t : e],
            truncations=demos.truncations[e - t : e],
        )
        for s, t, e in zip(demos.episode_starts, demos.episode_lengths, ends)
    ]
    policy = str(meta.get("policy") or "jaxirl")
    # Made in a temporary root beside the real one, then renamed into place: a reader
    # never sees half a dataset, and a dataset that appeared meanwhile is kept.
    tmp_root = tempfile.mkdtemp(dir=datasets_root(), prefix=".jaxirl-")
    try:
        with _datasets_root(tmp_root), warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=_NAGS, category=UserWarning)
            dataset = minari.create_dataset_from_buffers(
                dataset_id, buffers, algorithm_name=policy, data_format="hdf5",
                description=f"jaxirl demonstrations of {spec.name}, "
                f"{demos.num_episodes} episodes",
                **_env_or_spaces(spec),
            )
            dataset.storage.update_metadata({"jaxirl": meta})
        os.makedirs(os.path.dirname(path), exist_ok=True)
        try:
            os.rename(os.path.join(tmp_root, dataset_id), path)
        except OSError:
            raise DemosError(f"Minari dataset {dataset_id!r} appeared at {path} while "
                             "this one was written; it is left as it is") from None
    finally:
        shutil.rmtree(tmp_root, ignore_errors=True)
    return path
