"""Checkpoints and saved rewards: flax msgpack serialisation, atomic writes, no pickle.

Every write goes to a temporary file in the target's directory and is then renamed
over the target (``os.replace``), so an interrupted or failed write never leaves a
half-written checkpoint. Typed PRNG keys are stored as their key data.
"""

from __future__ import annotations

import json
import os
import tempfile
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import serialization

from jaxirl.errors import UserError
from jaxirl.families import family_of, get_family
from jaxirl.families.rbf import RBFParams
from jaxirl.features import Standardiser
from jaxirl.reward import reward


def _child(tree, key: str):
    """``tree``'s child under a state dict's ``key`` (None where it has none)."""
    if isinstance(tree, dict):
        return tree.get(key)
    if isinstance(tree, (list, tuple)) and not hasattr(tree, "_fields"):
        return tree[int(key)] if key.isdigit() and int(key) < len(tree) else None
    return getattr(tree, key, None)


_ARRAYS = (np.ndarray, np.generic, jax.Array)


def _compat_keys(tree, state, saving: bool):
    """``state`` (a state dict of ``tree``) as files written before three fields
    existed have it:

    - every ``Standardiser`` without a basis saved without the key (``saving``) or
      restored with it: files of a reward or run without a basis keep the bytes they
      had before ``Standardiser.basis`` existed;
    - an ``RBFParams`` whose ``outside`` weight is 0 saved without it, and one read
      from a file without it restored with it at 0: a reward that learned no outside
      weight (``--no-outside``, or written before it existed) keeps its bytes;
    - an ``RBFParams`` without a learned metric (``log_scales [0]``, and the optimiser's
      moments of it) saved without the key, and restored with the template's.
    """
    if not isinstance(state, dict):
        return state
    if isinstance(tree, Standardiser) and tree.basis is None:
        state = ({k: v for k, v in state.items() if k != "basis"} if saving
                 else {**state, "basis": None})
    if isinstance(tree, RBFParams) and isinstance(tree.outside, _ARRAYS):
        if saving and not np.any(state.get("outside", 1)):
            state = {k: v for k, v in state.items() if k != "outside"}
        elif not saving and "outside" not in state:
            state = {**state, "outside": np.zeros_like(np.asarray(tree.outside))}
    if isinstance(tree, RBFParams) and isinstance(tree.log_scales, _ARRAYS):
        if saving and np.size(state.get("log_scales", 1)) == 0:
            state = {k: v for k, v in state.items() if k != "log_scales"}
        elif not saving and "log_scales" not in state:
            state = {**state, "log_scales": np.zeros_like(np.asarray(tree.log_scales))}
    return {k: _compat_keys(_child(tree, k), v, saving) for k, v in state.items()}


class CheckpointError(UserError):
    """A checkpoint or saved reward that cannot be read back into the expected shape."""


def atomic_write_bytes(path: str | os.PathLike, data: bytes,
                       exclusive: bool = False) -> bool:
    """Writes ``data`` to ``path`` through a temp file and a rename; returns True.

    ``exclusive``: only if ``path`` does not exist yet (a hard link instead of the
    rename, which no other process can win too); False, and nothing written, where it
    does.
    """
    path = os.fspath(path)
    fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path) or ".", prefix=".tmp-")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        if not exclusive:
            os.replace(tmp, path)
            return True
        try:
            os.link(tmp, path)
        except FileExistsError:
            return False
        return True
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def atomic_write_json(path: str | os.PathLike, obj: Any, exclusive: bool = False
                      ) -> bool:
    """``obj`` as indented JSON at ``path``, written atomically (``atomic_write_bytes``,
    ``exclusive`` too); numpy and JAX scalars and arrays become numbers and lists."""
    text = json.dumps(obj, indent=2, default=_json_default) + "\n"
    return atomic_write_bytes(path, text.encode(), exclusive)


def _json_default(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, (np.ndarray, jax.Array)):
        return np.asarray(x).tolist()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def _is_key(x) -> bool:
    return isinstance(x, jax.Array) and jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key)


def to_host(tree):
    """A pytree's arrays as numpy arrays on the host (keys as their key data)."""
    return jax.tree.map(
        lambda x: np.asarray(jax.random.key_data(x)) if _is_key(x) else np.asarray(x), tree
    )


def state_dict(tree) -> dict:
    """flax's state dict of ``tree``, a ``Standardiser`` without a basis as before it
    had one (``_compat_keys``)."""
    return _compat_keys(tree, serialization.to_state_dict(tree), saving=True)


def from_state(template, state: dict):
    """flax's ``from_state_dict`` of a ``state_dict``: ``template``'s pytree."""
    return serialization.from_state_dict(
        template, _compat_keys(template, state, saving=False))


def to_bytes(tree) -> bytes:
    """msgpack bytes of a pytree of arrays (keys as key data)."""
    return serialization.msgpack_serialize(state_dict(to_host(jax.device_get(tree))),
                                           in_place=True)


def from_bytes(template, data: bytes, what: str = "checkpoint"):
    """Restores a pytree shaped like ``template``; checks every leaf's shape and dtype."""
    host_template = to_host(template)
    try:
        restored = from_state(host_template, serialization.msgpack_restore(data))
    except Exception as e:  # msgpack/structure errors
        raise CheckpointError(f"{what} does not match the expected structure: {e}") from e
    flat_t, treedef = jax.tree.flatten(template)
    flat_h = jax.tree.leaves(host_template)
    flat_r = jax.tree.leaves(restored)
    if len(flat_r) != len(flat_h):
        raise CheckpointError(
            f"{what} has {len(flat_r)} arrays, expected {len(flat_h)}"
        )
    out = []
    for i, (t, h, r) in enumerate(zip(flat_t, flat_h, flat_r)):
        r = np.asarray(r)
        if r.shape != h.shape or r.dtype != h.dtype:
            raise CheckpointError(
                f"{what}: array {i} has shape {r.shape} {r.dtype}, expected "
                f"{h.shape} {h.dtype}"
            )
        out.append(jax.random.wrap_key_data(jnp.asarray(r), impl=jax.random.key_impl(t))
                   if _is_key(t) else jnp.asarray(r))
    return jax.tree.unflatten(treedef, out)


def save(path: str | os.PathLike, tree) -> None:
    """Saves a pytree atomically."""
    atomic_write_bytes(path, to_bytes(tree))


def load(path: str | os.PathLike, template, what: str | None = None):
    """Loads a pytree saved by ``save`` into ``template``'s structure."""
    what = what or f"checkpoint {os.fspath(path)}"
    try:
        with open(path, "rb") as f:
            data = f.read()
    except FileNotFoundError:
        raise CheckpointError(f"{what}: no such file") from None
    return from_bytes(template, data, what)


# --------------------------------------------------------------------- saved rewards
REWARD_FILE = "reward.msgpack"
REWARD_META = "reward.json"


def save_reward(run_dir: str | os.PathLike, params, extra: dict | None = None) -> None:
    """Saves reward parameters and the family's ``meta`` (what rebuilds their shapes)."""
    family = family_of(params)
    meta = {"kind": family.name, **family.meta(params), **(extra or {})}
    save(os.path.join(run_dir, REWARD_FILE), params)
    atomic_write_json(os.path.join(run_dir, REWARD_META), meta)


def load_reward_params(run_dir: str | os.PathLike):
    """The reward parameters saved in ``run_dir`` (its family's parameter pytree)."""
    meta_path = os.path.join(run_dir, REWARD_META)
    try:
        with open(meta_path) as f:
            meta = json.load(f)
    except FileNotFoundError:
        raise CheckpointError(f"{meta_path}: no saved reward in {run_dir}") from None
    except json.JSONDecodeError as e:
        raise CheckpointError(f"{meta_path}: not valid JSON ({e})") from None
    try:
        template = get_family(meta["kind"]).template(meta)
    except (KeyError, ValueError, TypeError) as e:
        raise CheckpointError(f"{meta_path}: cannot rebuild the reward ({e})") from None
    return load(os.path.join(run_dir, REWARD_FILE), template, f"reward in {run_dir}")


def load_reward(run_dir: str | os.PathLike):
    """The learned reward of a run as a function of raw observations (and actions).

    Returns:
      ``reward_fn(obs [..., d], actions [..., m] = None) -> [...]``, pure JAX (usable
      under ``jit``, ``grad`` and ``vmap``); the parameters are closed over. A reward of
      states ignores ``actions``; a reward with an action cost (``--action-cost``)
      needs them.
    """
    params = load_reward_params(run_dir)
    inputs = family_of(params).inputs

    def reward_fn(obs, actions=None):
        return reward(params, inputs(obs, actions))

    return reward_fn
