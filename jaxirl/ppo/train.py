"""``make_ppo``: PPO's pure ``init`` and ``train``, a whole run in one ``lax.scan``.

One update is ``make_learner``'s two public pieces: ``collect`` (a rollout under the
current policy, ``rollout.collect``, and the critic's values after it), then
``learn`` on a given reward (scaled, optionally normalised, GAE by
``losses.compute_gae``, ``update_epochs`` shuffled passes of minibatch gradient steps
on ``losses.compute_ppo_loss``). ``make_ppo``'s reward is injected (a function of the
pre-step state) or the environment's; the adversarial methods call ``collect`` and
``learn`` themselves with a reward of whole transitions.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax

import envs
from envs.spec import EnvSpec, is_discrete
from jaxirl.ppo.config import PPOConfig, learning_rate, make_optimizer
from jaxirl.ppo.losses import (
    PPOBatch,
    compute_gae,
    compute_ppo_loss,
    discounted_returns,
)
from jaxirl.ppo.networks import make_network
from jaxirl.ppo.rollout import Step, collect, make_env_step
from jaxirl.ppo.state import PPOState
from jaxirl.ppo.stats import RunningStats, init_stats, normalize_obs, update_stats
from jaxirl.types import PRNGKey, PyTree

RewardFn = Callable[[Any, jax.Array], jax.Array]


def _optimised_reward(
    reward_fn: RewardFn | None, reward_params: Any, traj: Step,
    reward_inputs: Callable | None = None,
) -> jax.Array:
    """``[T, B]`` reward PPO optimises: ``reward_fn`` on raw ``s_t`` (or on
    ``reward_inputs(s_t, a_t)``), or the env's."""
    if reward_fn is None:
        return traj.true_reward
    return _reward_of(reward_fn, reward_params, traj.obs, traj.action, reward_inputs)


def _reward_of(reward_fn: RewardFn, reward_params: Any, obs: jax.Array,
               action: jax.Array, reward_inputs: Callable | None) -> jax.Array:
    """``[T, B]`` ``reward_fn`` on ``obs [T, B, d]`` (or ``reward_inputs(obs,
    action)``)."""
    x = obs if reward_inputs is None else reward_inputs(obs, action)
    flat = x.reshape(-1, x.shape[-1])
    return jnp.reshape(reward_fn(reward_params, flat), obs.shape[:2]).astype(jnp.float32)


def _normalise_reward(
    config: PPOConfig, scaled: jax.Array, episode_done: jax.Array, state: PPOState
) -> tuple[jax.Array, RunningStats, jax.Array]:
    """``(reward [T, B], return_norm, discounted_return)`` after ``normalize_reward``.

    Identity (and the state's statistics unchanged) unless ``normalize_reward``.
    """
    ret_stats, disc_ret = state.return_norm, state.discounted_return
    if config.normalize_reward:
        disc_ret, rets = discounted_returns(
            disc_ret, scaled, episode_done, config.gamma
        )
        ret_stats = update_stats(ret_stats, rets[..., None])
        scaled = jnp.clip(
            scaled / jnp.sqrt(ret_stats.var[0] + 1e-8),
            -config.reward_clip,
            config.reward_clip,
        )
    return scaled, ret_stats, disc_ret


def _held_reward(reward_fn: RewardFn, reward_params: Any, traj: Step,
                 reward_inputs: Callable | None = None) -> jax.Array:
    """``[T, B]`` the reward of holding each step's ``final_obs`` (no action)."""
    return _reward_of(reward_fn, reward_params, traj.final_obs,
                      jnp.zeros_like(traj.action), reward_inputs)


def _run_epochs(
    apply_fn: Callable,
    discrete: bool,
    tx: optax.GradientTransformation,
    config: PPOConfig,
    params: PyTree,
    opt_state: optax.OptState,
    key: PRNGKey,
    batch: PPOBatch,
) -> tuple[PyTree, optax.OptState, dict[str, jax.Array]]:
    """``update_epochs`` shuffled passes over ``batch [B*T, ...]``.

    Returns:
      ``(params, opt_state, aux)``: ``aux`` stacks ``compute_ppo_loss``'s
      auxiliaries, ``[update_epochs, num_minibatches]`` each.
    """
    num_mb = config.num_minibatches
    mb_size = config.batch_size // num_mb

    def loss_fn(params: PyTree, mb: PPOBatch):
        return compute_ppo_loss(apply_fn, params, mb, config, discrete)

    grad_fn = jax.grad(loss_fn, has_aux=True)

    def epoch(carry, _):  # one shuffled pass over the rollout batch
        params, opt_state, key = carry
        key, k_perm = jax.random.split(key)
        perm = jax.random.permutation(k_perm, config.batch_size)
        mbs = jax.tree.map(
            lambda x: x[perm].reshape((num_mb, mb_size, *x.shape[1:])), batch
        )

        def minibatch(carry, mb):  # one clipped-surrogate gradient step
            params, opt_state = carry
            grads, aux = grad_fn(params, mb)
            updates, opt_state = tx.update(grads, opt_state, params)
            return (optax.apply_updates(params, updates), opt_state), aux

        (params, opt_state), aux = jax.lax.scan(minibatch, (params, opt_state), mbs)
        return (params, opt_state, key), aux

    (params, opt_state, _), aux = jax.lax.scan(
        epoch, (params, opt_state, key), None, config.update_epochs
    )
    return params, opt_state, aux


def _metrics(
    config: PPOConfig,
    aux: dict[str, jax.Array],
    traj: Step,
    reward: jax.Array,
    update_step: jax.Array,
) -> dict[str, jax.Array]:
    """One update's metrics (see ``make_ppo``), each ``[]``."""
    n_done = traj.episode_done.sum()
    metrics = {k: v.mean() for k, v in aux.items()}
    metrics.update(
        episode_return=(traj.episode_done * traj.episode_return).sum()
        / jnp.maximum(n_done, 1.0),
        episodes=n_done,
        reward=reward.mean(),
        true_reward=traj.true_reward.mean(),
        lr=learning_rate(config, update_step),
    )
    return metrics


class Collected(NamedTuple):
    """One update's rollout under the current policy, before any learning.

    Attributes:
      traj: ``Step`` of ``[T, B, ...]`` arrays (``T = num_steps``, ``B = num_envs``).
      next_values: ``[T, B]`` the critic's values of ``traj.final_obs``.
      env_state: the training environments after the rollout.
      key: the state's key once this update is done.
      k_epochs: the key of the update's minibatch shuffles.
    """

    traj: Step
    next_values: jax.Array
    env_state: Any
    key: PRNGKey
    k_epochs: PRNGKey


class PPOLearner(NamedTuple):
    """PPO's public pieces, as brax exposes its training networks.

    ``collect(state) -> Collected`` rolls the training environments out under the
    current policy; ``learn(state, collected, reward [T, B]) -> (state, metrics)``
    is one update on that rollout for a given reward (scaled, optionally normalised,
    GAE, ``update_epochs`` passes). A method whose reward needs more than the
    pre-step state (GAIL's ``D(s, a)``, AIRL's ``f(s, a, s')``) computes it from
    ``collected.traj`` between the two.
    """

    init: Callable[[PRNGKey], PPOState]
    collect: Callable[[PPOState], Collected]
    learn: Callable[[PPOState, Collected, jax.Array], tuple[PPOState, dict]]
    network: Any
    discrete: bool
    config: PPOConfig
    env: Any  # the base environment (its observation and action sizes)


def make_learner(env: str | EnvSpec, config: PPOConfig) -> PPOLearner:
    """Builds ``PPOLearner`` (``init``, ``collect``, ``learn``) of ``env``.

    Args:
      env: a registered name or an ``EnvSpec``, trained in ``envs.make_training_env``.
      config: static settings.
    """
    network, base = make_network(env, config)
    discrete = is_discrete(base)
    obs_size = int(base.observation_size)
    train_env = envs.make_training_env(env, config.num_envs)
    tx = make_optimizer(config)
    env_step = make_env_step(train_env, network.apply, config, discrete)

    def init(key: PRNGKey) -> PPOState:
        k_net, k_env, key = jax.random.split(key, 3)
        params = network.init(k_net, jnp.zeros((1, obs_size), jnp.float32))
        return PPOState(
            params=params,
            opt_state=tx.init(params),
            env_state=train_env.reset(k_env),
            obs_norm=init_stats(obs_size),
            return_norm=init_stats(1),
            discounted_return=jnp.zeros((config.num_envs,), jnp.float32),
            key=key,
            update_step=jnp.zeros((), jnp.int32),
        )

    def collect_(state: PPOState) -> Collected:
        key, k_roll, k_epochs = jax.random.split(state.key, 3)
        pp = state.policy_params
        env_state, traj = collect(env_step, pp, state.env_state, k_roll,
                                  config.num_steps)
        _, next_values = network.apply(
            pp.params, normalize_obs(config, pp.obs_norm, traj.final_obs)
        )
        return Collected(traj, next_values, env_state, key, k_epochs)

    def learn(state: PPOState, c: Collected, reward: jax.Array):
        traj = c.traj
        scaled, ret_stats, disc_ret = _normalise_reward(
            config, reward * config.reward_scale, traj.episode_done, state
        )
        adv, target = compute_gae(
            scaled,
            traj.value,
            c.next_values,
            traj.terminated,
            traj.episode_done,
            config.gamma,
            config.gae_lambda,
        )
        batch = PPOBatch(traj.obs_in, traj.action, traj.logp, traj.value, adv, target)
        batch = jax.tree.map(lambda x: x.reshape((config.batch_size, *x.shape[2:])),
                             batch)
        params, opt_state, aux = _run_epochs(
            network.apply, discrete, tx, config, state.params, state.opt_state,
            c.k_epochs, batch,
        )
        obs_norm = state.obs_norm
        if config.normalize_obs:
            obs_norm = update_stats(obs_norm, traj.obs)
        new_state = state._replace(
            params=params,
            opt_state=opt_state,
            env_state=c.env_state,
            obs_norm=obs_norm,
            return_norm=ret_stats,
            discounted_return=disc_ret,
            key=c.key,
            update_step=state.update_step + 1,
        )
        return new_state, _metrics(config, aux, traj, reward, state.update_step)

    return PPOLearner(init, collect_, learn, network, discrete, config, base)


def make_ppo(
    env: str | EnvSpec, config: PPOConfig, reward_fn: RewardFn | None = None,
    reward_inputs: Callable[[jax.Array, jax.Array], jax.Array] | None = None,
    hold_ends: bool = False,
) -> tuple[Callable[[PRNGKey], PPOState], Callable[[PPOState, Any], tuple]]:
    """Builds the pure ``init`` and ``train`` functions.

    Args:
      env: a registered name (``envs.env_names()``) or an ``EnvSpec``; trained in
        ``envs.make_training_env``.
      config: static settings.
      reward_fn: ``reward_fn(reward_params, obs [N, d]) -> [N]`` on raw pre-step
        observations; None: the environment's true reward.
      reward_inputs: ``(obs [T, B, d], action [T, B, ...]) -> [T, B, D]``, what
        ``reward_fn`` reads of each transition instead of ``obs`` (a reward of states
        and actions: ``RewardFamily.inputs``); None: the observations.
      hold_ends: a terminated episode holds its last state: the terminated step
        earns, on top of its own reward, ``gamma / (1 - gamma)`` times ``reward_fn``
        there (no action), what holding it for ever would pay, discounted
        (``StaticConfig.hold_ends``; with ``reward_fn`` only). It is part of the
        step's reward, so ``normalize_reward`` scales and clips it as any other.

    Returns:
      ``(init, train)``: ``init(key) -> PPOState`` and
      ``train(ppo_state, reward_params) -> (ppo_state, metrics)`` running
      ``config.num_updates`` updates; ``metrics`` is a dict of ``[num_updates]``
      arrays: ``episode_return`` (mean true return of the episodes that ended in that
      update's rollout, 0 when none did), ``episodes`` (how many), ``reward`` (mean
      optimised reward, before ``reward_scale``), ``true_reward`` (mean env reward),
      ``total_loss``, ``actor_loss``, ``value_loss``, ``entropy``, ``approx_kl``,
      ``clip_frac``, ``lr``. Both are pure: wrap them in ``jax.jit`` / ``jax.vmap``.
    """
    learner = make_learner(env, config)

    def train(ppo_state: PPOState, reward_params: Any) -> tuple[PPOState, dict]:
        def body(state, _):  # one PPO update: rollout, the reward, GAE, epochs
            c = learner.collect(state)
            reward = _optimised_reward(reward_fn, reward_params, c.traj, reward_inputs)
            if hold_ends and reward_fn is not None:
                held = _held_reward(reward_fn, reward_params, c.traj, reward_inputs)
                reward = reward + (c.traj.terminated * held
                                   * (config.gamma / (1.0 - config.gamma)))
            return learner.learn(state, c, reward)

        return jax.lax.scan(body, ppo_state, None, config.num_updates)

    return learner.init, train
