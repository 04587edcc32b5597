"""``nearest``: the nearest-expert-state reward, a null kernel baseline.

The reward of a state is minus its distance to the nearest expert state,

    R(s) = -min_i ||z(s) - z_i|| / sqrt(d),

``z`` the state standardised by the demonstrations (the units the RBF reward uses),
``z_i`` the supported expert states (``jaxirl.demos.supported_states``), at most
``MAX_STATES`` of them drawn by the run's seed, ``d`` the state's length. This is the
Minimum-Distance Reward of Dong, Omori and Ross (2025), "Is Optimal Transport
Necessary for Inverse Reinforcement Learning?" (arXiv:2506.06793), with the Euclidean
distance in standardised units: no clustering, no bandit, no widths and nothing
learned, so it answers what KMeans, the bandit and feature matching add to a reward
made of expert states alone.

It runs through the same harness as every method: its "IRL" epochs train a policy on
the fixed reward until its return on that reward plateaus (the ``reward_return``
criterion of a fresh policy), and it is scored, like rbf, by a fresh PPO policy trained
on the reward, under the true reward. It has no controls of its own (nothing was
learned to take away); beside rbf it is itself the control.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxirl import distributed, irl, pipeline
from jaxirl.families import register_family
from jaxirl.families.base import RewardFamily, standardised_rows
from jaxirl.features import (Standardiser, basis_meta, fit_standardiser, standardise,
                             template_standardiser)
from jaxirl.methods import options
from jaxirl.methods.base import LearnedReward, Method, Setup
from jaxirl.methods.poly import check  # the counts and --action-cost, as poly's
from jaxirl.methods.shared import initial_states

MAX_STATES = 2048  # expert states kept (the reward's cost is linear in them)
CHUNK = 32  # expert states compared at once


class NearestParams(NamedTuple):
    """The nearest-expert-state reward (a pytree).

    Attributes:
      states: ``[N, d]`` expert states, standardised.
      weights: ``[1]`` the distance's weight (1: the reward; 0: a constant).
      bias: ``[]`` constant offset (0; trained by nothing).
      standardiser: the demonstrations' standardiser (``mean [d]``, ``std [d]``).
    """

    states: jax.Array
    weights: jax.Array
    bias: jax.Array
    standardiser: Standardiser


def features(params: NearestParams, states: jax.Array) -> jax.Array:
    """``[..., 1]`` minus the distance of raw ``states [..., d]`` to the nearest expert
    state, over ``sqrt(d)`` (a per-coordinate scale whatever the dimension)."""
    z, lead = standardised_rows(params.standardiser, states)
    n, d = params.states.shape
    pad = (-n) % CHUNK  # padded with copies of the first state: the minimum is the same
    e = jnp.concatenate([params.states, jnp.broadcast_to(params.states[:1], (pad, d))])
    z_sq = jnp.sum(z**2, -1)

    def closer(best, chunk):  # the running minimum over one chunk of expert states
        sq = z_sq[:, None] + jnp.sum(chunk**2, -1)[None, :] - 2.0 * z @ chunk.T
        return jnp.minimum(best, sq.min(-1)), None

    # a [M, CHUNK] matrix at a time, so memory stays bounded under vmap (EPIC scores
    # every state against thousands of others)
    sq, _ = jax.lax.scan(closer, jnp.full(z.shape[:1], jnp.inf, z.dtype),
                         e.reshape(-1, CHUNK, d))
    nearest = jnp.sqrt(jnp.maximum(sq, 1e-12))
    return (-nearest / jnp.sqrt(z.shape[-1])).reshape(lead + (1,))


def reward(params: NearestParams, states: jax.Array) -> jax.Array:
    """``[...]`` reward of raw states ``[..., d]``."""
    return features(params, states) @ params.weights + params.bias


def _template(meta: dict) -> NearestParams:
    n, d, f32 = int(meta["states"]), int(meta["state_dim"]), jnp.float32
    return NearestParams(
        states=jnp.zeros((n, d), f32), weights=jnp.zeros((1,), f32),
        bias=jnp.zeros((), f32),
        standardiser=template_standardiser(meta, d),
    )


NEAREST = register_family(RewardFamily(
    name="nearest",
    params_type=NearestParams,
    reward=reward,
    features=features,
    labels=lambda p: jax.tree.map(lambda _: "frozen", p),
    mask_grads=lambda grads, hp: grads,
    penalties=lambda p, init, hp: (),
    project=lambda p, init, hp: p,
    report=lambda p: {},
    meta=lambda p: {"states": int(jnp.shape(p.states)[0]),
                    "state_dim": int(jnp.shape(p.states)[-1]),
                    **basis_meta(p.standardiser)},
    template=_template,
))


def nearest_params(fit_obs: np.ndarray, seed: int, standardiser=None,
                   max_states: int = MAX_STATES) -> NearestParams:
    """The reward of expert states ``fit_obs [N, d]`` (at most ``max_states`` of them,
    drawn without replacement by ``seed``), standardised by ``standardiser`` (None:
    ``fit_standardiser`` of all of them)."""
    obs = np.asarray(fit_obs, np.float32)
    std = fit_standardiser(obs) if standardiser is None else standardiser
    if len(obs) > max_states:
        keep = np.random.default_rng(seed).choice(len(obs), max_states, replace=False)
        obs = obs[np.sort(keep)]
    return NearestParams(
        states=standardise(std, jnp.asarray(obs)),
        weights=jnp.ones((1,), jnp.float32), bias=jnp.zeros((), jnp.float32),
        standardiser=std,
    )


def setup(cfg, data, seeds=None) -> Setup:
    """The fixed reward and a policy's step on it (frozen: the reward never moves);
    states stacked over ``seeds`` for a sweep."""
    units = pipeline.reward_standardiser(cfg, data.fit_obs,
                                         pipeline.episode_steps(cfg, data))
    params = nearest_params(data.fit_obs, cfg.seed, units)
    family, params = pipeline.reward_model(cfg, NEAREST, params, data)
    machine = pipeline.make_machine(cfg, family)
    hp = irl.frozen(pipeline.run_hparams(cfg, False))
    state = initial_states(lambda key: machine.init(key, params, hp), cfg, seeds)
    return Setup(machine, state, data.expert)


def learned_reward(cfg, s: Setup, final) -> LearnedReward:
    """The reward, trained on by a fresh policy; no controls (nothing was learned)."""
    return LearnedReward(s.machine, distributed.fetch(final.reward_params),
                         lambda learned, key, flip: {})


NEAREST_METHOD = Method(
    name="nearest", label="nearest expert state", short="nearest",
    scored_policy="learned_reward_policy", setup=setup, learned_reward=learned_reward,
    check=check, features="nearest", stop_metric=("reward_return", "max"),
    holds_ends=True,
    options=options.UNITS,
)
