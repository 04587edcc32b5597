"""One IRL epoch as a pure, jitted, vmappable step (the report's Algorithm 1).

``make_irl(cfg)`` closes over a ``StaticConfig`` and returns ``init`` and ``irl_step``::

    irl = make_irl(cfg)
    state = irl.init(key, reward_params, hparams)
    state, metrics = jax.jit(irl.step)(state, expert_obs)      # one epoch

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
from jaxirl.features import Standardiser
from jaxirl.losses import compute_feature_matching_loss, feature_expectations
from jaxirl.reward import PolyParams, RBFParams, RewardParams, rbf_widths, reward
from jaxirl.types import PRNGKey


class IRLState(NamedTuple):
    """The carried state of an IRL run (a pytree).

    Attributes:
      reward_params: current reward (``RBFParams`` or ``PolyParams``).
      init_log_widths: ``[K_max]`` initial log widths (regulariser anchor and bounds;
        ``[1]`` zeros for the polynomial baseline).
      opt_state: optax state of the reward update.
      ppo_state: the warm-started policy.
      hparams: traced hyperparameters.
      key: PRNG key for the next epoch.
      epoch: ``[]`` int32 epochs done.
    """

    reward_params: RewardParams
    init_log_widths: jax.Array
    opt_state: Any
    ppo_state: ppo.PPOState
    hparams: Hparams
    key: PRNGKey
    epoch: jax.Array


def frozen(hp: Hparams) -> Hparams:
    """Hparams that leave the reward unchanged (policy training only)."""
    zero = jnp.zeros_like(hp.lr)
    return hp._replace(lr=zero, width_mask=zero, centre_mask=zero)


def _labels(params: RewardParams):
    """optax.multi_transform labels: weights by SGD, shape by Adam, the rest fixed."""
    std = Standardiser("frozen", "frozen")
    if isinstance(params, RBFParams):
        return RBFParams(
            centres="shape",
            log_widths="shape",
            log_chol="frozen",
            weights="weights",
            bias="frozen",
            mask="frozen",
            standardiser=std,
        )
    return PolyParams(weights="weights", bias="frozen", standardiser=std)


def make_optimizer(params: RewardParams, hp: Hparams) -> optax.GradientTransformation:
    """The reward optimiser; built from traced ``hp`` inside the step.

    Weights: SGD with a per-epoch decayed step (Algorithm 1). Log widths and centres:
    Adam, so their step size does not depend on the (tiny, arbitrary) scale of the
    weights that multiplies their gradient.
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
        _labels(params),
    )


def _mask_grads(grads: RewardParams, hp: Hparams) -> RewardParams:
    if isinstance(grads, RBFParams):
        return grads._replace(
            log_widths=grads.log_widths * hp.width_mask,
            centres=grads.centres * hp.centre_mask,
        )
    return grads


def first_episode_weights(traj) -> jax.Array:
    """``[T, B]`` 1 up to and including each env's first episode end, 0 after."""
    ended = jnp.maximum(traj.done, traj.truncation)
    before = jnp.cumsum(ended, axis=0) - ended  # episode ends strictly before t
    return (before == 0).astype(jnp.float32)


def update_reward(
    params: RewardParams,
    opt_state: Any,
    init_log_widths: jax.Array,
    hp: Hparams,
    expert_obs: jax.Array,
    policy_obs: jax.Array,
    policy_weights: jax.Array,
) -> tuple[RewardParams, Any, jax.Array]:
    """One optax step on the feature-matching loss, rollouts held fixed.

    Args:
      params: current reward parameters.
      opt_state: state of ``make_optimizer(params, hp)``.
      init_log_widths: ``[K_max]`` anchor and centre of the log-width bounds.
      hp: hyperparameters (``width_mask``/``centre_mask`` gate the shape updates).
      expert_obs: ``[N, d]``; policy_obs: ``[T, B, d]``; policy_weights: ``[T, B]``.

    Returns:
      ``(params, opt_state, loss)``; log widths stay within
      ``init_log_widths +- hp.log_width_range``.
    """
    loss, grads = jax.value_and_grad(compute_feature_matching_loss)(
        params, expert_obs, policy_obs, policy_weights, hp.l2, hp.width_reg,
        init_log_widths,
    )
    tx = make_optimizer(params, hp)
    updates, opt_state = tx.update(_mask_grads(grads, hp), opt_state, params)
    new = optax.apply_updates(params, updates)
    if isinstance(new, RBFParams):
        lo = init_log_widths - hp.log_width_range
        hi = init_log_widths + hp.log_width_range
        new = new._replace(log_widths=jnp.clip(new.log_widths, lo, hi))
    return new, opt_state, loss


class IRL(NamedTuple):
    init: Callable[[PRNGKey, RewardParams, Hparams], IRLState]
    step: Callable[[IRLState, jax.Array], tuple[IRLState, dict]]
    cfg: StaticConfig


def make_irl(cfg: StaticConfig) -> IRL:
    """Builds ``init`` and the pure epoch step ``irl_step(state, expert_obs)``.

    Args:
      cfg: static configuration.

    Returns:
      ``IRL(init, step, cfg)``: ``init(key, reward_params, hparams) -> IRLState`` and
      ``step(state, expert_obs [N, d]) -> (state, metrics)`` where metrics hold
      ``gap`` (``||mu_E - mu_R||``, before the update), ``loss``, ``rollout_return``
      (mean true return of the rollout's first episodes, capped at ``rollout_steps``),
      ``ppo_return`` (mean true return of training episodes in the last PPO update),
      ``widths [K_max]`` (after the update; ``[1]`` zeros for poly), ``weights`` and
      ``centres`` (after the update), ``lr`` (the weights' step this epoch).
    """
    ppo_init, ppo_train = ppo.make_ppo(cfg.env_name, cfg.ppo, reward_fn=reward)
    roll = ppo.make_rollout(cfg.env_name, cfg.ppo, cfg.rollout_envs, cfg.rollout_steps)

    def init(key: PRNGKey, reward_params: RewardParams, hp: Hparams) -> IRLState:
        k_ppo, key = jax.random.split(key)
        if isinstance(reward_params, RBFParams):
            init_lw = jnp.asarray(reward_params.log_widths)
        else:
            init_lw = jnp.zeros((1,), jnp.float32)
        return IRLState(
            reward_params=reward_params,
            init_log_widths=init_lw,
            opt_state=make_optimizer(reward_params, hp).init(reward_params),
            ppo_state=ppo_init(k_ppo),
            hparams=hp,
            key=key,
            epoch=jnp.zeros((), jnp.int32),
        )

    def step(state: IRLState, expert_obs: jax.Array) -> tuple[IRLState, dict]:
        hp, params = state.hparams, state.reward_params
        key, k_roll = jax.random.split(state.key)
        ppo_state, ppo_metrics = ppo_train(state.ppo_state, params)
        traj = jax.lax.stop_gradient(roll(ppo_state, k_roll))
        weights = first_episode_weights(traj)
        mu_e, mu_p = feature_expectations(params, expert_obs, traj.obs, weights)
        new, opt_state, loss = update_reward(
            params, state.opt_state, state.init_log_widths, hp, expert_obs, traj.obs,
            weights,
        )
        if isinstance(new, RBFParams):
            widths, centres = rbf_widths(new), new.centres
        else:
            widths, centres = jnp.zeros((1,)), jnp.zeros((1, expert_obs.shape[-1]))
        n_eps = jnp.maximum(weights[0].size, 1)
        metrics = dict(
            gap=jnp.linalg.norm(mu_e - mu_p),
            loss=loss,
            rollout_return=(traj.reward * weights).sum() / n_eps,
            ppo_return=ppo_metrics["episode_return"][-1],
            widths=widths,
            weights=new.weights,
            centres=centres,
            lr=hp.lr * hp.lr_decay ** state.epoch.astype(jnp.float32),
        )
        new_state = state._replace(
            reward_params=new,
            opt_state=opt_state,
            ppo_state=ppo_state,
            key=key,
            epoch=state.epoch + 1,
        )
        return new_state, metrics

    return IRL(init=init, step=step, cfg=cfg)
