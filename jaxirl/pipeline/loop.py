"""The pipeline's host loop: stacked configurations, sharded over the devices, run
epoch by epoch (``run_epochs``) until each stops (``jaxirl.stopping``), and the fresh
policies trained on the learned rewards (``train_fresh``)."""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from jaxirl import distributed
from jaxirl.irl import frozen
from jaxirl.pipeline.machine import Machine, run_hparams
from jaxirl.seeds import run_keys
from jaxirl.stopping import Plateau, Stopper


# --------------------------------------------------------------- stacked pytrees
@functools.lru_cache(maxsize=None)
def _programs():
    """Jitted stack / split / merge of state pytrees: one compiled program each, where
    eager ``jnp`` calls leaf by leaf would compile (and dispatch) one per leaf shape."""

    def stack_(trees):
        return jax.tree.map(lambda *x: jnp.stack(x), *trees)

    def split(tree, chunk, n_pad):  # pad with copies of the last row, then cut in chunks
        def pad(x):
            return jnp.concatenate([x, jnp.repeat(x[-1:], n_pad - x.shape[0], 0)])

        tree = jax.tree.map(pad, tree)
        return tuple(jax.tree.map(lambda x: x[i : i + chunk], tree)
                     for i in range(0, n_pad, chunk))

    def merge(chunks, n):
        return jax.tree.map(lambda *x: jnp.concatenate(x)[:n], *chunks)

    def keep(done, old, new):  # rows of done configurations stay as they were
        def where(o, n):
            return jnp.where(done.reshape(done.shape + (1,) * (n.ndim - 1)), o, n)

        return jax.tree.map(where, old, new)

    return (jax.jit(stack_), jax.jit(split, static_argnums=(1, 2)),
            jax.jit(merge, static_argnums=1), jax.jit(keep))


def stack(trees: Sequence[Any]) -> Any:
    """A list of pytrees stacked along a new leading axis (one compiled program)."""
    return _programs()[0](list(trees))


def index(tree: Any, i: int) -> Any:
    """Row ``i`` of a stacked pytree."""
    return jax.tree.map(lambda x: x[i], tree)


def _sharding():
    """``(NamedSharding over the configuration axis, replicated)``, or Nones on one
    device. Over every device of every process: after ``jax.distributed.initialize``,
    ``jax.devices()`` lists them all (``jaxirl.distributed``)."""
    devices = jax.devices()
    if len(devices) < 2:
        return None, None
    mesh = Mesh(np.array(devices), ("config",))
    return NamedSharding(mesh, PartitionSpec("config")), NamedSharding(mesh, PartitionSpec())


@functools.lru_cache(maxsize=16)
def chunk_step(step, chunk: int):
    """The jitted step of a chunk of ``chunk`` stacked states, built once per step and size.

    ``jax.jit(jax.vmap(step, (0, None)))``; a chunk of one runs the unbatched step inside
    (the states' leading axis squeezed off and put back in the same program), which is
    what a single run compiles: on XLA:CPU the vmapped program takes 20-40% longer to
    compile, even over a batch of one.
    """
    if chunk > 1:
        return jax.jit(jax.vmap(step, (0, None)))

    def one_config_step(states, expert_obs):
        state, metrics = step(index(states, 0), expert_obs)
        return jax.tree.map(lambda x: x[None], (state, metrics))

    return jax.jit(one_config_step)


# ------------------------------------------------------------------ the epoch loop
EpochCallback = Callable[[int, dict, Callable[[], Any]], None]


def run_epochs(
    step,
    states,
    expert_obs,
    epochs: int,
    chunk_size: int | None = None,
    callbacks: Sequence[EpochCallback] = (),
    stopper: Stopper | None = None,
):
    """Trains stacked states ``epochs`` times, chunk by chunk, through one compiled step.

    Args:
      step: the pure, unbatched ``irl_step(state, expert) -> (state, metrics)``.
      states: ``IRLState`` stacked over configurations (leading axis N).
      expert_obs: what ``step`` takes of the demonstrations, shared by all
        configurations: ``jaxirl.irl.Expert`` (``RunData.expert``), ``[n, d]`` expert
        states, or another method's pytree (``jaxirl.adversarial.ExpertData``).
      epochs: epochs to run from the states' current epoch.
      chunk_size: configurations per call (None: all at once). Rounded up to a multiple
        of the device count; the last chunk is padded with copies of the last
        configuration, so every call has the same shape and the step compiles once.
        With several devices the configuration axis is sharded over them.
      callbacks: ``cb(epoch, metrics, get_states)`` after each epoch: ``epoch`` the
        number of epochs this call has run, ``metrics`` that epoch's host arrays
        ``[N, ...]``, ``get_states()`` the stacked states now (merged on demand).
      stopper: a ``jaxirl.stopping.Stopper`` over the N configurations: each stops
        when it says so (its state and metrics then held while others train), and
        the loop when all have; None: ``epochs`` epochs.

    Returns:
      ``(final states, metrics)``: metrics a pytree of ``[epochs run, N, ...]``
      arrays.
    """
    _, split, merge, keep = _programs()
    n = int(jax.tree.leaves(states)[0].shape[0])
    n_dev = len(jax.devices())
    chunk = -(-min(chunk_size or n, n) // n_dev) * n_dev  # a multiple of the devices
    n_pad = -(-n // chunk) * chunk
    shard, replicated = _sharding()
    expert = jax.device_put(expert_obs)  # an array, or a pytree of them
    if replicated is not None:
        expert = distributed.put(expert, replicated)
    chunks = [states] if n_pad == n == chunk else list(split(states, chunk, n_pad))
    if shard is not None:
        chunks = [distributed.put(c, shard) for c in chunks]
    fn = chunk_step(step, chunk)

    def current():
        return chunks[0] if len(chunks) == 1 and n_pad == n else merge(tuple(chunks), n)

    history = []
    for epoch in range(1, epochs + 1):
        done = np.zeros(n, bool) if stopper is None else stopper.done
        if done.all():
            break
        padded = np.concatenate([done, np.repeat(done[-1:], n_pad - n)])
        ms = []
        for j, c in enumerate(chunks):
            new, m = fn(c, expert)
            held = padded[j * chunk:(j + 1) * chunk]
            chunks[j] = keep(jnp.asarray(held), c, new) if held.any() else new
            ms.append(m)
        m = jax.tree.map(lambda *x: np.concatenate(x)[:n], *distributed.fetch(ms))
        if done.any() and history:  # a held configuration's metrics: its last epoch's
            m = jax.tree.map(lambda new, last: np.where(
                done.reshape(done.shape + (1,) * (new.ndim - 1)), last, new),
                m, history[-1])
        history.append(m)
        if stopper is not None:
            stopper.update(m)
        for cb in callbacks:
            cb(epoch, history[-1], current)
    metrics = jax.tree.map(lambda *x: np.stack(x), *history) if history else {}
    return current(), metrics


# -------------------------------------------------------------- fresh policies
def train_fresh(
    machine: Machine,
    cfg,
    rewards,
    seeds: Sequence[int],
    expert_obs,
    chunk_size: int | None = None,
    keys: Sequence[Any] | None = None,
    callbacks: Sequence[EpochCallback] = (),
    stopper: Stopper | None = None,
):
    """Fresh policies trained on fixed rewards (stacked, on the host) until their
    return on them plateaus, at most ``cfg.fresh_budget`` epochs (``stopper``;
    default ``fresh_stopper``: pass one to read what stopped each).

    The IRL step itself with ``frozen`` hyperparameters, so it shares the IRL run's
    compilation. Configuration ``i`` starts from ``run_keys(seeds[i]).fresh`` unless
    ``keys`` are given: a sweep's fresh policy equals a single run's with that seed.

    Returns:
      The final stacked ``IRLState`` (its ``ppo_state`` holds the policies).
    """
    hp = frozen(run_hparams(cfg, False))
    keys = keys or [run_keys(s).fresh for s in seeds]
    rewards = jax.device_get(rewards)  # rows sliced on the host (no program a leaf)
    states = stack([machine.init(k, index(rewards, i), hp) for i, k in enumerate(keys)])
    stopper = stopper or fresh_stopper(cfg, len(keys))
    final, _ = run_epochs(
        machine.irl.step, states, expert_obs, cfg.fresh_budget, chunk_size, callbacks,
        stopper,
    )
    return jax.block_until_ready(final)


def plateau_stopper(cfg, n: int, metric: tuple[str, str] | None,
                    max_epochs: int) -> Stopper:
    """A ``Stopper`` of ``n`` configurations on ``metric`` (``(name, "min" | "max")``;
    None: ``max_epochs`` alone) with ``cfg``'s patience and fewest epochs."""
    rule = None if metric is None else Plateau(
        metric[0], metric[1], int(cfg.patience), int(cfg.min_epochs))
    return Stopper(rule, n, max_epochs)


def irl_stopper(cfg, n: int, metric: tuple[str, str] | None) -> Stopper:
    """The stopping rule of ``n`` IRL runs on the method's ``metric``
    (``Method.stop_metric``), at most ``cfg.epochs`` epochs."""
    return plateau_stopper(cfg, n, metric, int(cfg.epochs))


def fresh_stopper(cfg, n: int) -> Stopper:
    """The stopping rule of ``n`` fresh policies: their return on the reward they
    train on, at most ``cfg.fresh_budget`` epochs (``jaxirl.stopping``)."""
    return plateau_stopper(cfg, n, ("reward_return", "max"), cfg.fresh_budget)
