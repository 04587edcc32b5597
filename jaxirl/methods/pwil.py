"""``pwil``: Primal Wasserstein Imitation Learning's reward, a null kernel baseline.

Dadashi, Hussenot, Geist and Pietquin (2021), "Primal Wasserstein Imitation Learning"
(ICLR; arXiv:2006.04678). Every expert state is an atom of mass ``1/N``; each step of
an episode brings mass ``1/T`` (``T`` the task's horizon), coupled greedily with the
nearest atoms that still have mass (the earlier steps of the episode have used up the
rest); with ``c_t`` the mass moved times its distance, in the expert's standardised
units, the step's reward is

    r_t = alpha * exp(-beta * T / sqrt(d) * c_t),      alpha = beta = 5 (the paper's).

Nothing is learned, so it answers what KMeans, the bandit and feature matching add to
a kernel on every expert state. The reward depends on the episode so far (which atoms
are left), not on the state alone: it is no ``RewardFamily``. PPO trains on it through
its public ``collect`` and ``learn`` (as the adversarial methods do), each training
environment carrying its atoms' remaining mass across updates, all of it restored
where an episode ends. The policy trained on it from the run's first epoch is the fresh
policy of a fixed reward, and scores the method (``irl_policy``); its epochs run until
its return on the PWIL reward (``reward_return``, from fresh resets) plateaus.

As the paper's, but: states only (its observation-only variant: the harness's rewards
are of states); the atoms are the demonstrations' supported states, at most
``MAX_ATOMS`` drawn by the run's key, rather than demonstrations subsampled every 20
steps; standardised as the RBF reward is (``pipeline.reward_standardiser``), so
the two kernels see the same units; PPO (the harness's) in place of D4PG. The greedy
coupling is the paper's Algorithm 1 in closed form: with the atoms sorted by distance,
atom ``j`` gives ``clip(m - (mass of the nearer atoms), 0, w_j)`` of the step's mass
``m``.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxirl import ppo
from jaxirl.features import Standardiser, fit_standardiser, standardise
from jaxirl.methods import options
from jaxirl.methods.base import Method, Setup
from jaxirl.methods.poly import check  # the counts and --action-cost, as poly's
from jaxirl.methods.shared import initial_states
from jaxirl.pipeline import (Machine, episode_steps, jitted_init, reward_standardiser,
                             shapes, static_config)
from jaxirl.ppo.rollout import first_episode_weights, first_episodes_return

MAX_ATOMS = 512  # expert states kept (a step sorts them); the paper's 11 Hopper
# demonstrations of 1,000 steps, subsampled every 20, are 550 atoms
ALPHA = 5.0  # the reward's scale (the paper's)
BETA = 5.0  # the kernel's width factor (the paper's)


class PWILParams(NamedTuple):
    """The PWIL reward's data (a pytree).

    Attributes:
      atoms: ``[N, d]`` expert states, standardised.
      standardiser: the units of the distance (``mean [d]``, ``std [d]``).
    """

    atoms: jax.Array
    standardiser: Standardiser


def couple(atoms: jax.Array, left: jax.Array, z: jax.Array, mass) -> tuple:
    """One step of the greedy coupling: ``(cost [], left [N])``.

    ``mass`` of the standardised state ``z [d]`` is moved to the nearest of ``atoms
    [N, d]`` with mass ``left [N]`` still, nearest first; ``cost`` is the mass moved
    times its distance, summed, and ``left`` what the atoms keep."""
    dist = jnp.sqrt(jnp.maximum(jnp.sum((atoms - z) ** 2, -1), 0.0))
    order = jnp.argsort(dist, stable=True)  # atoms without mass move nothing
    w = left[order]
    moved = jnp.clip(mass - (jnp.cumsum(w) - w), 0.0, w)
    return (moved * dist[order]).sum(), jnp.maximum(left.at[order].add(-moved), 0.0)


def full_mass(n: int) -> jax.Array:
    """``[n]`` every atom's mass at an episode's start (``1/n`` each)."""
    return jnp.full((n,), 1.0 / n, jnp.float32)


def rewards(params: PWILParams, obs: jax.Array, ended: jax.Array, left: jax.Array,
            horizon: int, alpha=ALPHA, beta=BETA) -> tuple[jax.Array, jax.Array]:
    """``(reward [T, B], left [B, N])`` of raw states ``obs [T, B, d]``, time first.

    ``left [B, N]`` is each environment's atoms' mass before ``obs[0]``; where
    ``ended [T, B]`` (the step from ``obs[t]`` ended the episode), the next step starts
    with every atom's mass again. ``horizon`` is ``T`` of the rule (the episode's
    length: a step's mass is ``1 / horizon``)."""
    atoms = params.atoms
    n, d = atoms.shape
    scale = beta * horizon / jnp.sqrt(jnp.float32(d))
    z = standardise(params.standardiser, obs)
    step_couple = jax.vmap(couple, (None, 0, 0, None))  # over environments

    def body(left, x):  # one time step of every environment
        z_t, ended_t = x
        cost, after = step_couple(atoms, left, z_t, 1.0 / horizon)
        reset = jnp.where(ended_t[:, None] > 0, full_mass(n)[None, :], after)
        return reset, alpha * jnp.exp(-scale * cost)

    left, r = jax.lax.scan(body, left, (z, ended.astype(jnp.float32)))
    return r, left


class PWILState(NamedTuple):
    """The carried state of a PWIL run (a pytree).

    Attributes:
      reward_params: ``PWILParams``.
      ppo_state: the policy trained on the reward.
      left: ``[num_envs, N]`` each training environment's atoms' mass left.
      key: PRNG key for the next epoch.
      epoch: ``[]`` int32 epochs done.
    """

    reward_params: PWILParams
    ppo_state: ppo.PPOState
    left: jax.Array
    key: jax.Array
    epoch: jax.Array


class PWIL(NamedTuple):
    """``init(key, states, standardiser) -> PWILState`` (``states [M, d]`` raw expert
    states, at most ``MAX_ATOMS`` of them drawn by ``key``) and ``step(state, expert)
    -> (state, metrics)``, one epoch of ``ppo.num_updates`` updates (``expert``
    unused: the atoms are in the state)."""

    init: object
    step: object
    horizon: int


def make_pwil(static, horizon: int) -> PWIL:
    """PWIL's ``init`` and epoch step on ``static`` (``config.StaticConfig``), a
    step's mass ``1 / horizon``; metrics: ``reward`` (the training rollouts' mean),
    ``reward_return`` (the PWIL return of fresh episodes, what its stopping rule
    reads), ``rollout_return`` and ``ppo_return`` (true returns, as every method's)."""
    pcfg = static.ppo
    learner = ppo.make_learner(static.env_name, pcfg)
    roll = ppo.make_rollout(static.env_name, pcfg, static.rollout_envs,
                            static.rollout_steps)

    def init(key, states, standardiser: Standardiser) -> PWILState:
        k_ppo, k_atoms, key = jax.random.split(key, 3)
        n = min(int(states.shape[0]), MAX_ATOMS)
        keep = jnp.sort(jax.random.permutation(k_atoms, states.shape[0])[:n])
        params = PWILParams(standardise(standardiser, states[keep]), standardiser)
        return PWILState(params, learner.init(k_ppo),
                         jnp.tile(full_mass(n)[None, :], (pcfg.num_envs, 1)), key,
                         jnp.zeros((), jnp.int32))

    def update(carry, _):  # one PPO update on the PWIL reward of its rollout
        ps, left, params = carry
        c = learner.collect(ps)
        r, left = rewards(params, c.traj.obs, c.traj.episode_done, left, horizon)
        ps, m = learner.learn(ps, c, r)
        return (ps, left, params), m

    def step(state: PWILState, expert=None) -> tuple[PWILState, dict]:
        key, k_roll = jax.random.split(state.key)
        (ps, left, _), m = jax.lax.scan(
            update, (state.ppo_state, state.left, state.reward_params), None,
            pcfg.num_updates)
        traj = jax.lax.stop_gradient(roll(ps, k_roll))
        weights = first_episode_weights(traj)
        n_envs, n = traj.obs.shape[1], state.reward_params.atoms.shape[0]
        r, _ = rewards(state.reward_params, traj.obs,
                       jnp.maximum(traj.done, traj.truncation),
                       jnp.tile(full_mass(n)[None, :], (n_envs, 1)), horizon)
        metrics = dict(
            reward=m["reward"].mean(),
            reward_return=(r * weights).sum() / n_envs,
            rollout_return=first_episodes_return(traj, weights),
            ppo_return=m["episode_return"][-1],
        )
        return state._replace(ppo_state=ps, left=left, key=key,
                              epoch=state.epoch + 1), metrics

    return PWIL(init, step, horizon)


def pwil_machine(cfg) -> Machine:
    """The PWIL ``Machine`` of ``cfg`` (the task's horizon), memoised on what shapes
    its programs."""
    return _machine(int(cfg.spec.time_limit), *shapes(cfg))


@functools.lru_cache(maxsize=8)
def _machine(horizon, *shapes) -> Machine:
    static = static_config(*shapes)
    p = make_pwil(static, horizon)
    return Machine(p, static, jitted_init(p))


def setup(cfg, data, seeds=None) -> Setup:
    """The policy and the atoms of each seed (drawn by its key), stacked over
    ``seeds`` for a sweep."""
    machine = pwil_machine(cfg)
    units = reward_standardiser(cfg, data.fit_obs, episode_steps(cfg, data))
    if units is None:  # the expert's own units
        units = fit_standardiser(data.fit_obs)
    states = jnp.asarray(data.fit_obs, jnp.float32)
    state = initial_states(lambda key: machine.init(key, states, units), cfg, seeds)
    return Setup(machine, state, data.expert)


PWIL_METHOD = Method(
    name="pwil", label="PWIL", short="PWIL", scored_policy="irl_policy", setup=setup,
    check=check, stop_metric=("reward_return", "max"),
    options=options.UNITS,
)
