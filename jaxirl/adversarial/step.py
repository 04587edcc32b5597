"""The adversarial epoch step: PPO's public update on a discriminator's reward.

``make_adversarial(static_cfg, AdversarialConfig(GAIL))`` builds ``init`` and the pure
epoch step of the package docstring; everything that tells GAIL from AIRL is the
``Discriminator`` value (``jaxirl.adversarial.discriminators``). One round is
``ppo.make_learner``'s ``collect``, ``disc_steps`` discriminator steps on that
rollout, then ``learn`` on the discriminator's reward.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax

from jaxirl import ppo
from jaxirl.adversarial.discriminators import (
    DISCRIMINATORS,
    GAIL_REWARDS,
    Batch,
    Discriminator,
    ExpertData,
    absorbing_logit,
)
from jaxirl.config import StaticConfig
from jaxirl.types import PRNGKey


# ------------------------------------------------------------------ configuration
@dataclasses.dataclass(frozen=True)
class AdversarialConfig:
    """Static settings of the adversarial step (hashable).

    Attributes:
      kind: the ``Discriminator`` (``GAIL``, ``AIRL``), or its name.
      hidden_sizes: ReLU layers of each discriminator MLP (GAIL's ``D``, AIRL's ``g``
        and ``h``); imitation's reward nets use (32, 32).
      disc_steps: discriminator Adam steps per PPO update.
      disc_batch: expert (and rollout) transitions per discriminator step; at most the
        rollout's ``num_envs * num_steps``.
      gail_reward: GAIL's policy reward, ``"softplus"`` (``-log(1 - D)``) or
        ``"logit"`` (``log D - log(1 - D)``); AIRL's is always the logit.
      shaping_gamma: AIRL's ``gamma`` in ``f``; None: PPO's discount.
      absorbing: treat termination as entering an absorbing state whose
        discriminator value is learned from how often each side reaches it (see the
        package docstring); False: the absorbing state is worth 0 to the policy.
    """

    kind: Discriminator | str = "gail"
    hidden_sizes: tuple[int, ...] = (32, 32)
    disc_steps: int = 4
    disc_batch: int = 512
    gail_reward: str = "softplus"
    shaping_gamma: float | None = None
    absorbing: bool = False

    def __post_init__(self):
        if isinstance(self.kind, str):
            if self.kind not in DISCRIMINATORS:
                raise ValueError(
                    f"AdversarialConfig.kind must be one of {tuple(DISCRIMINATORS)}")
            object.__setattr__(self, "kind", DISCRIMINATORS[self.kind])
        if self.gail_reward not in GAIL_REWARDS:
            raise ValueError(
                f"AdversarialConfig.gail_reward must be one of {tuple(GAIL_REWARDS)}")
        if self.disc_steps < 1 or self.disc_batch < 1:
            raise ValueError("disc_steps and disc_batch must be >= 1")
        sizes = tuple(int(h) for h in self.hidden_sizes)
        object.__setattr__(self, "hidden_sizes", sizes)


class AdversarialHparams(NamedTuple):
    """Traced hyperparameters of the discriminator (scalars; stack them to sweep).

    Attributes:
      lr: Adam step of the discriminator.
      grad_penalty: weight of the gradient penalty (GAIL; AIRL has none).
      gp_target: the penalty's target gradient norm.
    """

    lr: Any
    grad_penalty: Any
    gp_target: Any


def make_adversarial_hparams(kind: Discriminator | str = "gail", *, lr: float = 3e-4,
                             grad_penalty: float | None = None,
                             gp_target: float = 0.0) -> AdversarialHparams:
    """``AdversarialHparams`` as float32 scalars. ``grad_penalty`` defaults to the
    discriminator's (GAIL 1, AIRL 0; FLAIROx: ``grad_penalty=10, gp_target=0.4``)."""
    disc = DISCRIMINATORS[kind] if isinstance(kind, str) else kind
    if grad_penalty is None:
        grad_penalty = disc.grad_penalty
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return AdversarialHparams(f(lr), f(grad_penalty), f(gp_target))


# --------------------------------------------------------------------------- state
class AdversarialState(NamedTuple):
    """The carried state of a GAIL or AIRL run (a pytree).

    Attributes:
      reward_params: the discriminator (``GAILParams`` or ``AIRLParams``).
      opt_state: its optax (Adam) state.
      ppo_state: the warm-started policy.
      hparams: ``AdversarialHparams``.
      key: PRNG key for the next epoch.
      epoch: ``[]`` int32 epochs done.
      policy_counts: ``[2]`` float32, the rollout transitions and terminations seen so
        far (the policy's absorbing frequency, with absorbing states).
    """

    reward_params: Any
    opt_state: Any
    ppo_state: ppo.PPOState
    hparams: AdversarialHparams
    key: PRNGKey
    epoch: jax.Array
    policy_counts: jax.Array


def _disc_tx(hp: AdversarialHparams) -> optax.GradientTransformation:
    """Adam with a traced step (its state does not depend on the step)."""
    return optax.chain(optax.scale_by_adam(), optax.scale(-hp.lr))


class Adversarial(NamedTuple):
    """GAIL's or AIRL's pure functions, as ``make_adversarial`` builds them.

    Attributes:
      init: ``(key, params, hparams) -> AdversarialState``.
      step: ``(state, expert) -> (state, metrics)``, one epoch (jittable, vmappable).
      init_params: ``(key, expert) -> params``, the discriminator's initial
        parameters (host statistics, Linen init).
      policy_reward: the reward PPO is trained on, from the discriminator.
      cfg: the harness's static configuration.
      adv: the adversarial settings.
    """

    init: Callable[[PRNGKey, Any, AdversarialHparams], AdversarialState]
    step: Callable[[AdversarialState, ExpertData], tuple[AdversarialState, dict]]
    init_params: Callable[[PRNGKey, ExpertData], Any]
    policy_reward: Callable[..., jax.Array]
    cfg: StaticConfig
    adv: AdversarialConfig


_EPOCH_METRICS = ("disc_loss", "bce", "grad_penalty", "expert_d", "policy_d",
                  "disc_accuracy", "reward", "absorbing_logit")


def _make_policy_reward(disc: Discriminator, adv: AdversarialConfig, discrete: bool,
                        gamma) -> Callable[[Any, Batch], jax.Array]:
    """``policy_reward(params, batch) -> [M]``, the reward PPO optimises."""

    def policy_reward(params, b: Batch) -> jax.Array:
        r = disc.policy_reward(disc.logits(params, b, discrete, gamma), adv.gail_reward)
        if adv.absorbing:  # relative to the absorbing state's, which PPO counts as 0
            r = r - disc.policy_reward(params.absorbing, adv.gail_reward)
        return r

    return policy_reward


def _make_train_disc(disc: Discriminator, adv: AdversarialConfig,
                     learner: ppo.PPOLearner, gamma, n_batch: int) -> Callable:
    """``train_disc(params, opt_state, hp, policy_params, expert, policy_batch, key)
    -> (params, opt_state, aux)``: ``adv.disc_steps`` Adam steps, each on
    ``n_batch`` expert and rollout transitions drawn with replacement."""
    pcfg, network, discrete = learner.config, learner.network, learner.discrete

    def disc_loss(params, hp, e: Batch, p: Batch, alpha):
        le = disc.logits(params, e, discrete, gamma)
        lp = disc.logits(params, p, discrete, gamma)
        bce = jax.nn.softplus(-le).mean() + jax.nn.softplus(lp).mean()
        gp = disc.penalty(params, e, p, alpha, hp.gp_target, discrete)
        aux = dict(
            bce=bce,
            grad_penalty=gp,
            expert_d=jax.nn.sigmoid(le).mean(),
            policy_d=jax.nn.sigmoid(lp).mean(),
            disc_accuracy=0.5 * ((le > 0).mean() + (lp < 0).mean()),
        )
        return bce + hp.grad_penalty * gp, aux

    grad_disc = jax.grad(disc_loss, has_aux=True)

    def expert_logp(pp: ppo.PolicyParams, obs, actions):
        pi, _ = network.apply(pp.params, ppo.normalize_obs(pcfg, pp.obs_norm, obs))
        return ppo.log_prob(discrete, pi, actions)

    def train_disc(params, opt_state, hp, pp, expert: ExpertData, policy: Batch, key):
        n_e, n_p = expert.obs.shape[0], policy.obs.shape[0]

        def disc_step(carry, k):  # one Adam step on fresh expert and rollout samples
            params, opt_state = carry
            k_e, k_p, k_a = jax.random.split(k, 3)
            ie = jax.random.randint(k_e, (n_batch,), 0, n_e)
            ip = jax.random.randint(k_p, (n_batch,), 0, n_p)
            e_obs, e_act = expert.obs[ie], expert.actions[ie]
            logp_e = (expert_logp(pp, e_obs, e_act) if disc.uses_logp
                      else jnp.zeros((n_batch,)))
            e = Batch(e_obs, e_act, expert.next_obs[ie], expert.terminated[ie], logp_e)
            p = jax.tree.map(lambda x: x[ip], policy)
            alpha = jax.random.uniform(k_a, (n_batch,))
            grads, aux = grad_disc(params, hp, e, p, alpha)
            updates, opt_state = _disc_tx(hp).update(grads, opt_state, params)
            return (optax.apply_updates(params, updates), opt_state), aux

        keys = jax.random.split(key, adv.disc_steps)
        (params, opt_state), aux = jax.lax.scan(disc_step, (params, opt_state), keys)
        aux = {k: v.mean() for k, v in aux.items()}
        aux["disc_loss"] = aux["bce"] + hp.grad_penalty * aux["grad_penalty"]
        return params, opt_state, aux

    return train_disc


def _make_round(learner: ppo.PPOLearner, train_disc: Callable, policy_reward: Callable,
                absorbing: bool) -> Callable:
    """The scan body of an epoch: one PPO update whose rollout trains the
    discriminator first."""
    pcfg = learner.config

    def ppo_round(carry, k_disc):
        # one round: rollout, discriminator steps on it, PPO's update on its reward
        ps, params, opt_state, hp, expert, counts = carry
        c = learner.collect(ps)
        traj = c.traj
        flat = lambda x: x.reshape((pcfg.batch_size, *x.shape[2:]))  # noqa: E731
        policy = jax.tree.map(flat, Batch(traj.obs, traj.action, traj.final_obs,
                                          traj.terminated, traj.logp))
        policy = jax.lax.stop_gradient(policy)
        params, opt_state, d_aux = train_disc(params, opt_state, hp, ps.policy_params,
                                              expert, policy, k_disc)
        counts = counts + jnp.stack([jnp.float32(pcfg.batch_size),
                                     policy.terminated.sum()])
        if absorbing:
            params = params._replace(absorbing=absorbing_logit(
                expert.obs.shape[0], expert.terminated.sum(), counts[0], counts[1]))
        d_aux["absorbing_logit"] = params.absorbing
        reward = jax.lax.stop_gradient(policy_reward(params, policy)).reshape(
            traj.true_reward.shape
        )
        new_ps, m = learner.learn(ps, c, reward)
        m.update(d_aux)
        return (new_ps, params, opt_state, hp, expert, counts), m

    return ppo_round


def make_adversarial(cfg: StaticConfig, adv: AdversarialConfig) -> Adversarial:
    """Builds ``init``, ``init_params`` and the pure epoch step of GAIL or AIRL.

    Args:
      cfg: the harness's static configuration (environment, PPO settings of an epoch,
        the evaluation rollout's size).
      adv: the adversarial settings (``adv.kind`` the discriminator).

    Returns:
      ``Adversarial``: ``init_params(key, expert) -> params`` (host statistics, Linen
      init), ``init(key, params, hparams) -> AdversarialState``, ``step(state, expert)
      -> (state, metrics)`` where metrics hold ``disc_loss``, ``bce``,
      ``grad_penalty``, ``expert_d`` and ``policy_d`` (mean ``D`` on expert and rollout
      transitions), ``disc_accuracy``, ``reward`` (mean policy reward),
      ``absorbing_logit`` (``D``'s logit at the absorbing state), all means over
      the epoch's rounds, ``ppo_return`` (the last update's training episodes),
      ``rollout_return`` (as in ``make_irl``), ``reward_params`` (after the epoch);
      and ``policy_reward(params, batch)`` the reward PPO optimises.
    """
    pcfg, disc = cfg.ppo, adv.kind
    learner = ppo.make_learner(cfg.env_name, pcfg)
    discrete, n_actions = learner.discrete, int(learner.env.action_size)
    roll = ppo.make_rollout(cfg.env_name, pcfg, cfg.rollout_envs, cfg.rollout_steps)
    gamma = pcfg.gamma if adv.shaping_gamma is None else adv.shaping_gamma
    policy_reward = _make_policy_reward(disc, adv, discrete, gamma)
    train_disc = _make_train_disc(disc, adv, learner, gamma,
                                  min(adv.disc_batch, pcfg.batch_size))

    def init_params(key: PRNGKey, expert: ExpertData):
        return disc.init_params(key, expert, adv.hidden_sizes, discrete, n_actions)

    def init(key: PRNGKey, params, hp: AdversarialHparams) -> AdversarialState:
        k_ppo, key = jax.random.split(key)
        return AdversarialState(
            reward_params=params, opt_state=_disc_tx(hp).init(params),
            ppo_state=learner.init(k_ppo), hparams=hp, key=key,
            epoch=jnp.zeros((), jnp.int32), policy_counts=jnp.zeros((2,), jnp.float32),
        )

    ppo_round = _make_round(learner, train_disc, policy_reward, adv.absorbing)

    def step(state: AdversarialState, expert: ExpertData):
        key, k_rounds, k_roll = jax.random.split(state.key, 3)
        expert = ExpertData(*(jnp.asarray(x) for x in expert))
        carry = (state.ppo_state, state.reward_params, state.opt_state, state.hparams,
                 expert, state.policy_counts)
        (ps, params, opt_state, _, _, counts), m = jax.lax.scan(
            ppo_round, carry, jax.random.split(k_rounds, pcfg.num_updates)
        )
        traj = jax.lax.stop_gradient(roll(ps, k_roll))
        metrics = {k: m[k].mean() for k in _EPOCH_METRICS}
        metrics.update(
            rollout_return=ppo.first_episodes_return(traj),
            ppo_return=m["episode_return"][-1],
            reward_params=params,
        )
        new_state = state._replace(
            reward_params=params, opt_state=opt_state, ppo_state=ps, key=key,
            epoch=state.epoch + 1, policy_counts=counts,
        )
        return new_state, metrics

    return Adversarial(init=init, step=step, init_params=init_params,
                       policy_reward=policy_reward, cfg=cfg, adv=adv)
