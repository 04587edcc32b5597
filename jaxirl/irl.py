"""One IRL epoch as a pure, jitted, vmappable step (the report's Algorithm 1).

``make_irl(cfg, family)`` closes over a ``StaticConfig`` and a reward family
(``jaxirl.families``) and returns ``init`` and ``irl_step``::

    irl = make_irl(cfg, jaxirl.families.RBF)
    state = irl.init(key, reward_params, hparams)
    state, metrics = jax.jit(irl.step)(state, expert_obs)      # one epoch
    state, metrics = jax.jit(irl.step)(state, Expert(expert_obs, live))  # absorbing

An epoch trains the warm-started PPO policy on the current reward, rolls it out from fresh
resets, and takes one optax step on ``compute_feature_matching_loss``. Width methods
differ only in their initial parameters and ``Hparams.width_mask``, K only in the
parameters' mask, so one compiled step serves a whole sweep (``jax.vmap`` over stacked
``IRLState``s). With ``frozen(hparams)`` the reward stays fixed and the step just trains
a policy on it: the evaluation of a final reward and the controls (constant and random
rewards) reuse the same compiled step.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import optax

from jaxirl import ppo
from jaxirl.config import Hparams, StaticConfig
from jaxirl.families.base import RewardFamily
from jaxirl.losses import (
    compute_feature_matching_loss,
    feature_expectations,
    live_fraction,
)
from jaxirl.ppo.rollout import first_episode_weights, first_episodes_return
from jaxirl.types import PRNGKey

RewardParams = Any  # the family's parameter pytree


class IRLState(NamedTuple):
    """The carried state of an IRL run (a pytree).

    Attributes:
      reward_params: current reward (the family's parameters).
      init_reward_params: the initial reward (anchor of the family's penalties and
        constraints, e.g. the learned widths' regulariser and bounds).
      opt_state: optax state of the reward update.
      ppo_state: the warm-started policy.
      hparams: traced hyperparameters.
      key: PRNG key for the next epoch.
      epoch: ``[]`` int32 epochs done.
    """

    reward_params: RewardParams
    init_reward_params: RewardParams
    opt_state: Any
    ppo_state: ppo.PPOState
    hparams: Hparams
    key: PRNGKey
    epoch: jax.Array


class Expert(NamedTuple):
    """The demonstrations as the IRL step reads them (a pytree).

    Attributes:
      obs: ``[N, d]`` the expert's pre-step states.
      live: ``[]`` the expert's ``jaxirl.losses.live_fraction`` over the IRL horizon
        (``jaxirl.demos.live_fraction``); read only with ``Hparams.absorbing``.
      actions: ``[N, ...]`` the expert's actions in those states, or None; read only
        by a reward of states and actions (``RewardFamily.inputs``).
      ends: ``[E, d]`` the states the terminated demonstrations end in, or None
        (none terminated); read only with ``StaticConfig.hold_ends``.
      held: ``[E]`` the steps each of ``ends`` is held for, to the IRL horizon.
    """

    obs: jax.Array
    live: jax.Array
    actions: jax.Array | None = None
    ends: jax.Array | None = None
    held: jax.Array | None = None


def as_expert(expert) -> Expert:
    """``expert`` as an ``Expert``: an ``[N, d]`` array is one with ``live`` 1 (every
    demonstration lasts the horizon)."""
    if isinstance(expert, Expert):
        return expert
    return Expert(jnp.asarray(expert), jnp.ones((), jnp.float32))


def _no_action(actions):
    """Zero actions like ``actions`` (a held state is not acted in), or None."""
    return None if actions is None else jnp.zeros_like(actions)


def expert_held(family: RewardFamily, expert: Expert):
    """``(inputs [N + E, ...], weights [N + E])``: the expert's states, then each
    terminated demonstration's last state counted once a step it is held for."""
    x = family.inputs(expert.obs, expert.actions)
    ones = jnp.ones(x.shape[:1], jnp.float32)
    if expert.ends is None:
        return x, ones
    ends = family.inputs(expert.ends, None if expert.actions is None
                         else _no_action(expert.actions[: expert.ends.shape[0]]))
    return jnp.concatenate([x, ends]), jnp.concatenate([ones, expert.held])


def policy_held(family: RewardFamily, traj, weights: jax.Array):
    """``(inputs [2T, B, ...], weights [2T, B])``: the rollout's first episodes,
    then the state each terminated one ended in, counted once a step left of the
    rollout's ``T`` (``StaticConfig.hold_ends``)."""
    t = weights.shape[0]
    left = (t - 1.0 - jnp.arange(t, dtype=jnp.float32))[:, None]
    held = traj.done * weights * left
    x = family.inputs(traj.obs, traj.action)
    ends = family.inputs(traj.next_obs, _no_action(traj.action))
    return jnp.concatenate([x, ends]), jnp.concatenate([weights, held])


def frozen(hp: Hparams) -> Hparams:
    """Hparams that leave the reward unchanged (policy training only)."""
    zero = jnp.zeros_like(hp.lr)
    return hp._replace(lr=zero, width_mask=zero, centre_mask=zero)


def make_optimizer(
    family: RewardFamily, params: RewardParams, hp: Hparams
) -> optax.GradientTransformation:
    """The reward optimiser; built from traced ``hp`` inside the step.

    Weights: SGD with a per-epoch decayed step (Algorithm 1). Shape parameters (e.g.
    log widths and centres): Adam, so their step size does not depend on the (tiny,
    arbitrary) scale of the weights that multiplies their gradient. The family's
    ``labels`` say which leaf is which.
    """
    return optax.multi_transform(
        {
            "weights": optax.chain(
                optax.scale_by_schedule(lambda t: hp.lr_decay**t),
                optax.scale(-hp.lr),
            ),
            "shape": optax.chain(optax.scale_by_adam(), optax.scale(-hp.width_lr)),
            "frozen": optax.set_to_zero(),
        },
        family.labels(params),
    )


def policy_live_fraction(traj, weights: jax.Array, hp: Hparams) -> jax.Array:
    """``[]`` the rollout's first episodes' ``live_fraction`` over the rollout's
    ``T`` steps with ``hp.absorbing``, else exactly 1."""
    live = live_fraction(weights.sum(0), (weights * traj.done).sum(0), weights.shape[0])
    return jnp.where(hp.absorbing > 0, live, 1.0)


def update_reward(
    family: RewardFamily,
    params: RewardParams,
    opt_state: Any,
    init_params: RewardParams,
    hp: Hparams,
    expert_obs: jax.Array,
    policy_obs: jax.Array,
    policy_weights: jax.Array,
    expert_live: jax.Array = 1.0,
    policy_live: jax.Array = 1.0,
    expert_weights: jax.Array | None = None,
) -> tuple[RewardParams, Any, jax.Array]:
    """One optax step on the feature-matching loss, rollouts held fixed.

    Args:
      family: the reward family.
      params: current reward parameters.
      opt_state: state of ``make_optimizer(family, params, hp)``.
      init_params: the initial reward (anchor of penalties and constraints).
      hp: hyperparameters (``width_mask``/``centre_mask`` gate the shape updates).
      expert_obs: ``[N, d]``; policy_obs: ``[T, B, d]``; policy_weights: ``[T, B]``.
      expert_live, policy_live: each side's live fraction (``jaxirl.losses``).
      expert_weights: ``[N]`` what each expert state counts (None: 1 each).

    Returns:
      ``(params, opt_state, loss)``, the new params projected by ``family.project``
      (RBF: log widths within ``init +- hp.log_width_range``).
    """
    loss, grads = jax.value_and_grad(
        lambda p: compute_feature_matching_loss(
            family, p, init_params, hp, expert_obs, policy_obs, policy_weights,
            expert_live, policy_live, expert_weights,
        )
    )(params)
    tx = make_optimizer(family, params, hp)
    updates, opt_state = tx.update(family.mask_grads(grads, hp), opt_state, params)
    new = family.project(optax.apply_updates(params, updates), init_params, hp)
    return new, opt_state, loss


def _reward_return(family: RewardFamily, params, policy_obs, weights) -> jax.Array:
    """``[]`` the mean return of a rollout's first episodes on ``params``' reward
    (``policy_obs [T, B, D]``, ``weights [T, B]``)."""
    r = family.reward(params, policy_obs.reshape(-1, policy_obs.shape[-1]))
    return (r.reshape(weights.shape) * weights).sum() / jnp.maximum(weights.shape[1], 1)


class IRL(NamedTuple):
    """The IRL step's pure functions, as ``make_irl`` builds them.

    Attributes:
      init: ``(key, reward_params, hparams, ppo_state=None) -> IRLState``.
      step: ``(state, expert) -> (state, metrics)``, one epoch (jittable, vmappable).
      cfg: the static configuration it closes over.
      family: the reward family.
      init_policy: ``key -> PPOState``, the initial policy ``init`` uses.
    """

    init: Callable[..., IRLState]
    step: Callable[[IRLState, jax.Array], tuple[IRLState, dict]]
    cfg: StaticConfig
    family: RewardFamily
    init_policy: Callable[[PRNGKey], ppo.PPOState]


def _expert_inputs(family: RewardFamily, expert: Expert, hold_ends: bool):
    """``(inputs, weights)`` of the expert's side: its states (and actions) as the
    family takes them, unweighted; with held ends each episode's last state held to
    the horizon (``expert_held``)."""
    if hold_ends:
        return expert_held(family, expert)
    return family.inputs(expert.obs, expert.actions), None


def _policy_inputs(family: RewardFamily, traj, weights: jax.Array, hold_ends: bool):
    """``(inputs, weights)`` of the rollout's side: its first episodes' steps
    (``weights``); with held ends each one's last state held to the horizon
    (``policy_held``)."""
    if hold_ends:
        return policy_held(family, traj, weights)
    return family.inputs(traj.obs, traj.action), weights


def make_irl(cfg: StaticConfig, family: RewardFamily) -> IRL:
    """Builds ``init`` and the pure epoch step ``irl_step(state, expert)``.

    Args:
      cfg: static configuration.
      family: the reward family (``jaxirl.families``: ``RBF``, ``POLY``, or your own).

    Returns:
      ``IRL(init, step, cfg, family, init_policy)``: ``init(key, reward_params,
      hparams, ppo_state=None) -> IRLState`` (the policy ``init_policy`` of the first
      of ``jax.random.split(key)``, unless ``ppo_state`` is that already: the same
      for every family, so a host can compile it once for several) and ``step(state,
      expert) -> (state, metrics)``, ``expert`` an ``Expert`` or the ``[N, d]`` expert
      states, where metrics hold ``gap`` (``||mu_E - mu_R||``, means over the live
      states, before the update; with ``hp.absorbing`` the live fractions are one more
      feature), ``live`` (the rollout's live fraction; 1 without absorbing states),
      ``loss``, ``rollout_return`` (mean true return of the rollout's first episodes,
      capped at ``rollout_steps``), ``reward_return`` (their mean return on the reward
      PPO trained on: what a fresh policy's stopping rule reads), ``ppo_return`` (mean
      true return of training episodes in the last PPO update), ``lr`` (the weights'
      step this epoch), ``reward_params`` (after the update) and the family's
      ``report`` (RBF: ``widths [K_max]``).
    """
    ppo_init, ppo_train = ppo.make_ppo(cfg.env_name, cfg.ppo, reward_fn=family.reward,
                                       reward_inputs=family.inputs,
                                       hold_ends=cfg.hold_ends)
    roll = ppo.make_rollout(cfg.env_name, cfg.ppo, cfg.rollout_envs, cfg.rollout_steps)

    def init(key: PRNGKey, reward_params: RewardParams, hp: Hparams,
             ppo_state: ppo.PPOState | None = None) -> IRLState:
        k_ppo, key = jax.random.split(key)
        return IRLState(
            reward_params=reward_params,
            init_reward_params=reward_params,
            opt_state=make_optimizer(family, reward_params, hp).init(reward_params),
            ppo_state=ppo_init(k_ppo) if ppo_state is None else ppo_state,
            hparams=hp,
            key=key,
            epoch=jnp.zeros((), jnp.int32),
        )

    def step(state: IRLState, expert) -> tuple[IRLState, dict]:
        hp, params = state.hparams, state.reward_params
        expert = as_expert(expert)
        expert_obs, expert_w = _expert_inputs(family, expert, cfg.hold_ends)
        expert_live = jnp.where(hp.absorbing > 0, expert.live, 1.0)
        key, k_roll = jax.random.split(state.key)
        ppo_state, ppo_metrics = ppo_train(state.ppo_state, params)
        traj = jax.lax.stop_gradient(roll(ppo_state, k_roll))
        weights = first_episode_weights(traj)
        policy_live = policy_live_fraction(traj, weights, hp)
        policy_obs, policy_w = _policy_inputs(family, traj, weights, cfg.hold_ends)
        mu_e, mu_p = feature_expectations(family, params, expert_obs, policy_obs,
                                          policy_w, expert_w)
        new, opt_state, loss = update_reward(
            family, params, state.opt_state, state.init_reward_params, hp, expert_obs,
            policy_obs, policy_w, expert_live, policy_live, expert_w,
        )
        # with absorbing states the live fraction is one more feature (the bias's)
        gap = jnp.linalg.norm(mu_e - mu_p)
        gap = jnp.where(hp.absorbing > 0, jnp.hypot(gap, expert_live - policy_live), gap)
        metrics = dict(
            gap=gap, live=policy_live, loss=loss,
            rollout_return=first_episodes_return(traj, weights),
            reward_return=_reward_return(family, params, policy_obs, policy_w),
            ppo_return=ppo_metrics["episode_return"][-1],
            lr=hp.lr * hp.lr_decay ** state.epoch.astype(jnp.float32),
            reward_params=new,
            **family.report(new),
        )
        new_state = state._replace(
            reward_params=new,
            opt_state=opt_state,
            ppo_state=ppo_state,
            key=key,
            epoch=state.epoch + 1,
        )
        return new_state, metrics

    return IRL(init=init, step=step, cfg=cfg, family=family, init_policy=ppo_init)
