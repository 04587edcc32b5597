"""The IRL pipeline: from a resolved ``RunConfig`` to trained, evaluated rewards.

Both commands run this, a single run being a sweep of one::

    data = load_data(cfg)                               # demonstrations (host)
    machine = make_machine(cfg, RBF)                    # the compiled IRL step
    states = stack([machine.init(key, params, hp) for ...])
    final, metrics = run_epochs(machine.irl.step, states, data.expert, cfg.epochs)
    fresh = train_fresh(machine, cfg, final.reward_params, seeds, data.expert)
    returns = scoring.evaluate_policies(machine, fresh.ppo_state, cfg.eval_episodes,
                                        "fresh")

``run_epochs`` is the one host loop over IRL epochs: one call of the jitted step per
epoch (per chunk of configurations), callbacks between calls (progress bars,
checkpoints), metrics gathered on the host. Everything here returns values; the run
directory and the tables are written by ``jaxirl.outputs``, the scores by
``jaxirl.scoring``. ``cfg`` is a resolved ``jaxirl.run_config.RunConfig`` throughout
(read, not imported: the config sits above the pipeline, since it reads the methods'
defaults).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
import threading
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from jaxirl import config, demos, demos_minari, distributed, experts, geometry, ppo
from jaxirl.errors import UserError
from jaxirl.families.action_cost import ACTION_COST, with_action_cost
from jaxirl.families.base import RewardFamily
from jaxirl.irl import IRL, Expert, frozen, make_irl
from jaxirl.provenance import EXPERT_CODE, code_hash
from jaxirl.seeds import run_keys
from jaxirl.stopping import Plateau, Stopper


# ---------------------------------------------------------------------------- data
class RunData(NamedTuple):
    """The demonstrations of a run and what the pipeline reads from them."""

    demos: demos.Demonstrations
    expert_obs: np.ndarray  # [N, d] float32 pre-step expert states
    transitions: tuple[np.ndarray, np.ndarray, np.ndarray]  # (obs, actions, next_obs)
    expert: Expert  # what the IRL step reads: the states and their live fraction
    fit_obs: np.ndarray  # [M, d] the states the features are fitted on (supported ones)


def demos_path(cfg) -> str:
    """Where the cached expert's demonstrations of ``cfg`` live.

    The name carries a hash of what made them (the expert's ``PPOConfig`` for the PPO
    demonstrator, and the hash of the code that trains and records an expert,
    ``provenance.code_hash(EXPERT_CODE)``), so a tuned expert config or any change to
    that code never reuses old demonstrations.
    """
    who = "" if cfg.demonstrator == "ppo" else f"-{cfg.demonstrator}"
    made_by = {"code": code_hash(EXPERT_CODE), "demonstrator": cfg.demonstrator}
    if cfg.demonstrator == "ppo":
        made_by["ppo"] = dataclasses.asdict(experts.expert_config(cfg.env))
    digest = hashlib.sha1(
        json.dumps(made_by, sort_keys=True, default=str).encode()
    ).hexdigest()[:8]
    name = (f"{cfg.spec.slug}{who}-seed{cfg.seed}-{cfg.expert_episodes}x"
            f"{cfg.expert_steps}-{digest}.npz")
    return os.path.join(cfg.cache_dir, "experts", name)


def load_data(cfg, log: Callable[[str], Any] = print) -> RunData:
    """The user's demonstrations (``--demos``: an ``.npz`` file or a local Minari
    dataset, ``demos_minari.load``), or the cached expert's (made on first use)."""
    if cfg.demos is not None:
        demo = demos_minari.load(cfg.demos, env_name=cfg.env)
    else:
        path = demos_path(cfg)
        if not os.path.exists(path):
            log(f"recording {cfg.demonstrator} demonstrations for {cfg.spec.name} (cached at "
                f"{path}) ...")
            os.makedirs(os.path.dirname(path), exist_ok=True)
            experts.make_demos(
                cfg.env, episodes=cfg.expert_episodes, max_steps=cfg.expert_steps,
                seed=cfg.seed, out=path, demonstrator=cfg.demonstrator,
            )
        demo = demos.load_demos(path, env_name=cfg.env)
    return run_data(demo, cfg.expert_steps)


def run_data(demo: demos.Demonstrations, horizon: int) -> RunData:
    """``RunData`` of loaded demonstrations, compared with ``horizon``-step rollouts."""
    idx = demos.transition_obs_index(demo)
    transitions = (demo.observations[idx], demo.actions, demo.observations[idx + 1])
    obs = demos.expert_states(demo).astype(np.float32)
    live = np.float32(demos.live_fraction(demo, horizon))
    fit = obs[demos.supported_states(demo)]
    return RunData(demo, obs, transitions, Expert(obs, live, _as_jax(demo.actions)), fit)


def _as_jax(actions: np.ndarray) -> np.ndarray:
    """Actions in JAX's default dtypes (int32 or float32)."""
    return actions.astype(np.int32 if np.issubdtype(actions.dtype, np.integer)
                          else np.float32)


def reward_standardiser(cfg, expert_obs: np.ndarray):
    """The RBF reward's standardiser under ``cfg.geometry`` (``jaxirl.geometry``);
    None: the expert's own."""
    return geometry.GEOMETRIES[cfg.geometry].units(cfg, expert_obs)


def bandit_standardiser(cfg, units):
    """The units the bandit clusters in: the reward's ``units`` where the geometry
    says so, else None (the expert's own)."""
    return units if geometry.GEOMETRIES[cfg.geometry].bandit_in_units else None


def reward_family(cfg, family: RewardFamily) -> RewardFamily:
    """The family of ``cfg``'s reward: ``family`` (a reward of states), or with
    ``cfg.action_cost`` it plus a learned cost of the action (``ACTION_COST``)."""
    return ACTION_COST if cfg.action_cost else family


def reward_model(cfg, family: RewardFamily, params, data: RunData
                 ) -> tuple[RewardFamily, Any]:
    """``(reward_family(cfg, family), params)``: with ``cfg.action_cost`` the state
    reward ``params`` plus a quadratic cost of the action (``families.action_cost``;
    weight 0 at first), bounded as the environment's actions are. Continuous actions
    only (``check_action_cost``)."""
    if not cfg.action_cost:
        return family, params
    m = data.expert.actions.shape[-1]
    lo, hi = cfg.spec.action_bounds
    return (reward_family(cfg, family),
            with_action_cost(params, np.full(m, lo), np.full(m, hi)))


def check_action_cost(cfg, data: RunData) -> None:
    """``UserError`` for ``--action-cost`` on demonstrations of discrete actions."""
    if cfg.action_cost and data.expert.actions.ndim != 2:
        raise UserError(f"--action-cost needs continuous actions; {cfg.spec.name}'s "
                        "demonstrations have discrete ones")


# ------------------------------------------------------------------------- machine
class Machine(NamedTuple):
    """A method's epoch step (``irl``: an ``IRL``, or another method's value with
    ``init`` and ``step``), its static config, and its ``init`` compiled.

    ``init(key, ...)`` is the step's ``init``, jitted (``jitted_init``, or
    ``irl_init`` for an ``IRL``): one compiled program where the eager function would
    compile one per operation of the network's and the optimiser's initialisation,
    with the same numbers, bit for bit (BC keeps its eager ``init``: jitted, its
    observation statistics of the demonstrations differ in their last bits).
    """

    irl: Any
    static: config.StaticConfig
    init: Callable


def jitted_init(step) -> Callable:
    """``step.init`` jitted."""
    return _jitted(step.init)


def irl_init(irl: IRL) -> Callable:
    """``irl.init`` with its policy initialised by a program of its own, shared by every
    family on the same environment and PPO settings (the policy does not depend on
    the reward): the RBF run and its polynomial baseline compile it once."""
    policy_init = _policy_init(irl.cfg.env_name, irl.cfg.ppo)
    init = _jitted(irl.init)

    def init_with_policy(key, reward_params, hp):
        return init(key, reward_params, hp, policy_init(_first_key(key)))

    return init_with_policy


_POLICY_LOCK = threading.Lock()


@functools.lru_cache(maxsize=16)
def _policy_init(env, ppo_cfg) -> Callable:
    init = jax.jit(ppo.make_learner(env, ppo_cfg).init)

    def locked(key):  # one compilation when two threads start runs at once
        with _POLICY_LOCK:
            return init(key)

    return locked


@jax.jit
def _first_key(key):
    return jax.random.split(key)[0]


def static_config(env, ppo_fields: tuple, ppo_updates: int, rollout_envs: int,
                  rollout_steps: int, **ppo_overrides) -> config.StaticConfig:
    """The harness's ``StaticConfig``: warm-started PPO of ``ppo_fields`` (the
    resolved ``RunConfig.ppo``) and ``ppo_updates`` updates an epoch
    (``ppo_overrides`` on top), rollouts of ``rollout_envs x rollout_steps``."""
    pcfg = ppo.PPOConfig(**{**dict(ppo_fields), "num_updates": ppo_updates,
                            **ppo_overrides})
    return config.StaticConfig(env_name=env, ppo=pcfg, rollout_envs=rollout_envs,
                               rollout_steps=rollout_steps)


def shapes(cfg) -> tuple:
    """What shapes a compiled program: environment, PPO settings and updates,
    rollout size."""
    return (cfg.env, tuple(cfg.ppo), int(cfg.ppo_updates), int(cfg.rollout_envs),
            int(cfg.expert_steps))


def with_demonstrations(cfg, data: RunData):
    """``cfg`` whose PPO standardises the policy's input by the demonstrations'
    mean and spread (``PPOConfig.obs_shift``, ``obs_scale``; ``jaxirl.task_settings``),
    unless its ``ppo`` sets a standardisation or running statistics already. The
    spread has a floor of a thousandth of the largest coordinate's, so a coordinate
    the demonstrator holds still does not blow up."""
    fields = dict(cfg.ppo)
    if fields.get("normalize_obs") or fields.get("obs_scale") is not None:
        return cfg
    x = np.asarray(data.expert_obs, np.float64)
    std = x.std(0)
    scale = np.maximum(std, 1e-3 * max(float(std.max()), 1e-6))
    fields.update(obs_shift=tuple(float(v) for v in x.mean(0)),
                  obs_scale=tuple(float(v) for v in scale))
    return dataclasses.replace(cfg, ppo=tuple(sorted(fields.items())))


def make_machine(cfg, family: RewardFamily, ppo_overrides: tuple = ()
                 ) -> Machine:
    """The IRL ``Machine`` of ``cfg`` and ``family`` (PPO with ``ppo_overrides``, a
    sorted tuple of ``(name, value)``).

    Memoised on what shapes the compiled program (environment, family, PPO updates per
    epoch, rollout size, overrides), so runs and sweeps in one process that share them
    share one step function and so its compilations.
    """
    return _machine(family, ppo_overrides, *shapes(cfg))


@functools.lru_cache(maxsize=None)
def _jitted(fn: Callable) -> Callable:
    """``jax.jit(fn)``, one wrapper a function (so one compiled program a shape)."""
    return jax.jit(fn)


@functools.lru_cache(maxsize=8)
def _machine(family, ppo_overrides, *shapes) -> Machine:
    static = static_config(*shapes, **dict(ppo_overrides))
    irl = make_irl(static, family)
    return Machine(irl, static, irl_init(irl))


def run_hparams(cfg, learn_widths: bool) -> config.Hparams:
    """The reward update's ``Hparams`` for ``cfg``."""
    return config.make_hparams(
        lr=cfg.lr,
        lr_decay=cfg.lr_decay,
        l2=cfg.l2,
        width_lr=cfg.width_lr,
        width_reg=cfg.width_reg,
        learn_widths=learn_widths,
        learn_centres=cfg.learn_centres and learn_widths,
        absorbing=bool(cfg.absorbing),
    )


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
