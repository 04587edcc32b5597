"""Behavioural cloning: the PPO policy network fitted to the demonstrations directly.

Maximum likelihood of the expert's actions under the harness's actor (the PPO
``ActorCritic``: categorical logits, or a Gaussian with a learned state-independent
log-std), by Adam on minibatches drawn with replacement, as an epoch step of the
harness's shape::

    bc = make_bc(static_cfg, BCConfig(steps_per_epoch=600))
    state = bc.init(key, expert, make_bc_hparams())
    state, metrics = jax.jit(bc.step)(state, expert)        # one epoch of Adam steps
    states, metrics = jax.jit(jax.vmap(bc.step, (0, None)))(stacked, expert)

The loss is ``-mean log pi(a_E | s_E) - ent_weight * entropy + l2_weight * ||theta||^2``
(imitation's BC: entropy weight 1e-3, no L2). Where PPO normalises observations, the
policy's statistics are the expert's (fixed). The critic is never trained. The state has
the ``params``/``obs_norm`` fields of a policy, so ``jaxirl.scoring.evaluate_policies``
evaluates it as any PPO policy.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax

from jaxirl import ppo
from jaxirl.adversarial import ExpertData
from jaxirl.config import StaticConfig
from jaxirl.ppo.networks import entropy, log_prob
from jaxirl.ppo.rollout import first_episodes_return
from jaxirl.types import PRNGKey


@dataclasses.dataclass(frozen=True)
class BCConfig:
    """Static BC settings: Adam steps per epoch and the minibatch size."""

    steps_per_epoch: int = 600
    batch_size: int = 64

    def __post_init__(self):
        if self.steps_per_epoch < 1 or self.batch_size < 1:
            raise ValueError("BCConfig.steps_per_epoch and batch_size must be >= 1")


class BCHparams(NamedTuple):
    """Traced BC hyperparameters: Adam ``lr``, ``ent_weight``, ``l2_weight``."""

    lr: Any
    ent_weight: Any
    l2_weight: Any


def make_bc_hparams(lr: float = 1e-3, ent_weight: float = 1e-3,
                    l2_weight: float = 0.0) -> BCHparams:
    """``BCHparams`` as float32 scalars (Adam's ``lr``, the entropy bonus's and the L2
    term's weights)."""
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return BCHparams(f(lr), f(ent_weight), f(l2_weight))


class BCState(NamedTuple):
    """The carried state of BC (a pytree; ``params`` and ``obs_norm`` as a policy's).

    Attributes:
      params: the actor-critic's flax params.
      obs_norm: observation statistics (the expert's where PPO normalises).
      opt_state: Adam state.
      hparams: ``BCHparams``.
      key: PRNG key for the next epoch.
      epoch: ``[]`` int32 epochs done.
    """

    params: Any
    obs_norm: ppo.RunningStats
    opt_state: Any
    hparams: BCHparams
    key: PRNGKey
    epoch: jax.Array

    @property
    def ppo_state(self) -> ppo.PolicyParams:
        """The policy (what evaluation reads), as for the other methods' states."""
        return ppo.PolicyParams(self.params, self.obs_norm)


def _tx(hp: BCHparams) -> optax.GradientTransformation:
    return optax.chain(optax.scale_by_adam(), optax.scale(-hp.lr))


def expert_obs_stats(obs: jax.Array) -> ppo.RunningStats:
    """The expert's observation mean and variance as ``RunningStats``."""
    obs = jnp.asarray(obs, jnp.float32)
    return ppo.RunningStats(obs.mean(0), obs.var(0),
                            jnp.asarray(obs.shape[0], jnp.float32))


class BC(NamedTuple):
    """BC's pure functions, as ``make_bc`` builds them.

    Attributes:
      init: ``(key, expert, hparams) -> BCState``.
      step: ``(state, expert) -> (state, metrics)``, one epoch (jittable, vmappable).
      cfg: the harness's static configuration (the policy network's PPO settings).
      bc: the BC settings.
    """

    init: Callable[[PRNGKey, ExpertData, BCHparams], BCState]
    step: Callable[[BCState, ExpertData], tuple[BCState, dict]]
    cfg: StaticConfig
    bc: BCConfig


def compute_bc_loss(apply_fn, config: ppo.PPOConfig, discrete: bool, params,
                    obs_norm, obs, actions, hp: BCHparams):
    """``(loss [], aux)``: negative log-likelihood of ``actions`` at ``obs [M, d]``,
    minus the entropy bonus, plus the L2 term; ``aux``: ``nll``, ``entropy``,
    ``accuracy`` (discrete: greedy action equals the expert's; continuous: 0)."""
    pi, _ = apply_fn(params, ppo.normalize_obs(config, obs_norm, obs))
    nll = -jnp.mean(log_prob(discrete, pi, actions))
    ent = jnp.mean(entropy(discrete, pi))
    l2 = sum(jnp.sum(x**2) for x in jax.tree.leaves(params))
    acc = (jnp.mean(jnp.argmax(pi, -1) == actions) if discrete
           else jnp.zeros((), jnp.float32))
    loss = nll - hp.ent_weight * ent + hp.l2_weight * l2
    return loss, dict(nll=nll, entropy=ent, accuracy=acc)


def make_bc(cfg: StaticConfig, bc: BCConfig = BCConfig()) -> BC:
    """Builds BC's ``init(key, expert, hparams)`` and epoch ``step(state, expert)``.

    Returns:
      ``BC``; ``step``'s metrics: ``nll``, ``entropy``, ``accuracy`` (means over the
      epoch's minibatches), ``loss`` (on all the demonstrations, after the epoch) and
      ``rollout_return`` (the sampling policy from fresh resets, as ``make_irl``'s).
    """
    pcfg = cfg.ppo
    learner = ppo.make_learner(cfg.env_name, pcfg)
    network, discrete = learner.network, learner.discrete
    roll = ppo.make_rollout(cfg.env_name, pcfg, cfg.rollout_envs, cfg.rollout_steps)
    grad = jax.grad(
        lambda p, *a: compute_bc_loss(network.apply, pcfg, discrete, p, *a),
        has_aux=True,
    )

    def init(key: PRNGKey, expert: ExpertData, hp: BCHparams) -> BCState:
        k_net, key = jax.random.split(key)
        ps = learner.init(k_net)  # the PPO policy's own initialisation
        obs_norm = (expert_obs_stats(expert.obs) if pcfg.normalize_obs
                    else ps.obs_norm)
        return BCState(ps.params, obs_norm, _tx(hp).init(ps.params), hp, key,
                       jnp.zeros((), jnp.int32))

    def step(state: BCState, expert: ExpertData) -> tuple[BCState, dict]:
        key, k_steps, k_roll = jax.random.split(state.key, 3)
        obs, actions = jnp.asarray(expert.obs), jnp.asarray(expert.actions)
        hp = state.hparams

        def sgd_step(carry, k):  # one Adam step on a minibatch of expert pairs
            params, opt_state = carry
            i = jax.random.randint(k, (bc.batch_size,), 0, obs.shape[0])
            g, aux = grad(params, state.obs_norm, obs[i], actions[i], hp)
            updates, opt_state = _tx(hp).update(g, opt_state, params)
            return (optax.apply_updates(params, updates), opt_state), aux

        (params, opt_state), aux = jax.lax.scan(
            sgd_step, (state.params, state.opt_state),
            jax.random.split(k_steps, bc.steps_per_epoch),
        )
        new = state._replace(params=params, opt_state=opt_state, key=key,
                             epoch=state.epoch + 1)
        traj = jax.lax.stop_gradient(roll(new.ppo_state, k_roll))
        metrics = {k: v.mean() for k, v in aux.items()}
        loss, _ = compute_bc_loss(network.apply, pcfg, discrete, params,
                                  state.obs_norm, obs, actions, hp)
        metrics.update(loss=loss, rollout_return=first_episodes_return(traj))
        return new, metrics

    return BC(init=init, step=step, cfg=cfg, bc=bc)
