"""GAIL and AIRL: adversarial imitation as an IRL step of the harness's shape.

``make_adversarial(static_cfg, AdversarialConfig(kind))`` returns ``init`` and a pure,
jittable, vmappable epoch step, like ``jaxirl.irl.make_irl``::

    adv = make_adversarial(static_cfg, AdversarialConfig("gail"))
    params = adv.init_params(key, expert)           # Linen MLPs, expert statistics
    state = adv.init(key, params, make_adversarial_hparams("gail"))
    state, metrics = jax.jit(adv.step)(state, expert)           # one epoch
    states, metrics = jax.jit(jax.vmap(adv.step, (0, None)))(stacked, expert)

``expert`` is an ``ExpertData`` (the demonstrations' transitions). An epoch is
``static_cfg.ppo.num_updates`` rounds, each one PPO update of the warm-started policy
(the harness's PPO: its network, optimiser, environments and settings) whose rollout
also trains the discriminator: ``disc_steps`` Adam steps, each on ``disc_batch`` expert
transitions and as many of the rollout's (drawn with replacement), after which PPO
optimises the discriminator-derived reward on that rollout. Then, as in the IRL step,
the policy is rolled out from fresh resets for ``rollout_return``.

GAIL (Ho & Ermon 2016): ``D(s, a) = sigmoid(MLP([z(s), enc(a)]))`` (``enc``: one-hot
for discrete actions, standardised for continuous ones), trained by binary cross
entropy (expert 1, policy 0) plus ``grad_penalty * gradient_penalty`` as FLAIROx/jaxirl
does it: ``mean((||grad_x D(x_hat)|| - gp_target)^2)`` on interpolates ``x_hat = alpha
x_E + (1 - alpha) x_pi`` of the discriminator's inputs, ``alpha ~ U(0, 1)`` per pair
(WGAN-GP's penalty). FLAIROx's setting (target 0.4, weight 10) is
``make_adversarial_hparams(gp_target=0.4, grad_penalty=10)``; the default here is the
zero-centred penalty (target 0, weight 1, Thanh-Tung et al. 2019's GP-0 on
interpolates): on seals/CartPole-v0 with PPO's discount 0.99, FLAIROx's setting left
1 to 3 of 6 seeds on the initial plateau after 10 epochs, and GP-0 one below 95% of the
expert; with ``jaxirl.methods``' PPO (discount 0.95) GP-0 cleared 95% on all 12 seeds
tried. The policy's reward is
``-log(1 - D)`` (``softplus(logit)``, the original's) or ``log D - log(1 - D)`` (the
logit; ``jaxirl.methods`` picks it where episodes terminate, see ``methods.gail_reward``).
The discriminator is a function of the learner's current policy's state-action
distribution, not a reward meant to transfer: GAIL is evaluated by its policy.

Absorbing states (DAC, Kostrikov et al. 2019; ``AdversarialConfig(absorbing=True)``,
for tasks whose episodes terminate): an episode that terminates enters one absorbing
state, counted once per termination on each side, as DAC's buffer does. It is a single
point, so its discriminator value is not fitted by gradient steps but set to its
optimum, the log ratio of the two sides' absorbing frequencies (``absorbing_logit``,
with half a pseudo-count each side), after every round; the policy's frequency counts
every rollout of the run so far, as DAC's replay buffer keeps them. The reward the
policy sees is
then ``r(s, a) - r(abs)``: the absorbing state earns 0 (PPO's terminal value) and
every live step its reward relative to it, which shifts every infinite-horizon return
by the same constant and so keeps the optimal policy. An expert that ends its episodes
(Acrobot's swing-up) makes ending pay; one that never falls (a balancing task) makes
falling cost, without fixing the sign of the reward in advance. Its limit: the closed
form is calibrated, the live discriminator is not. Once a policy stops falling, its
absorbing frequency sinks toward the expert's prior and the logit toward 0, while live
policy states are still told apart (negative logits), so ending can pay again late in
a run (AIRL's ``g`` on CartPole-v1, README). DAC's own discriminator, which scores the
absorbing state with the network, shares the live states' confidence.

AIRL (Fu et al. 2018): ``D(s, a, s') = exp(f) / (exp(f) + pi(a|s))``, ``f(s, s') =
g(s) + gamma (1 - terminated) h(s') - h(s)``, so ``logit D = f - log pi(a|s)``; the
policy's reward is ``log D - log(1 - D) = f - log pi``. ``g`` is state-only (a
``jaxirl.families.mlp.MLPParams``), so it is a reward of the harness's kind: a fresh
policy is trained on it and it is compared with the true reward like any learned one.
With absorbing states ``h`` is 0 there and ``g`` at the absorbing state is its logit
above (``log pi = 0``: there is nothing to choose); the recovered reward is
``g - g(abs)`` (``recovered_reward``), so ending an episode is worth 0 to the fresh
policy, as PPO has it.

The PPO round mirrors ``jaxirl.ppo.train``'s update with one difference: the reward is
computed from whole transitions ``(s, a, s', log pi)``, where ``make_ppo``'s injected
reward sees only ``s``. It calls PPO's own pieces (collection, GAE, the minibatch
epochs, reward normalisation, metrics), so nothing of PPO is copied.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

import envs
from envs.spec import is_discrete
from jaxirl import ppo
from jaxirl.config import StaticConfig
from jaxirl.families import mlp
from jaxirl.features import Standardiser, fit_standardiser, standardise
from jaxirl.irl import first_episode_weights
from jaxirl.ppo.networks import _log_prob, _make_network
from jaxirl.ppo.rollout import collect, make_env_step
from jaxirl.ppo.train import _metrics, _normalise_reward, _run_epochs
from jaxirl.types import PRNGKey

KINDS = ("gail", "airl")
GAIL_REWARDS = ("softplus", "logit")


# --------------------------------------------------------------------------- data
class ExpertData(NamedTuple):
    """The demonstrations' transitions (a pytree; shared by every configuration).

    Attributes:
      obs: ``[N, d]`` float32 ``s_t``.
      actions: ``[N]`` int32 (discrete) or ``[N, a]`` float32.
      next_obs: ``[N, d]`` float32 ``s_{t+1}`` of the same episode.
      terminated: ``[N]`` float32 0/1, the episode terminated at this step.
    """

    obs: jax.Array
    actions: jax.Array
    next_obs: jax.Array
    terminated: jax.Array


def expert_data(run_data) -> ExpertData:
    """``ExpertData`` of a ``jaxirl.pipeline.RunData`` (host arrays)."""
    obs, actions, next_obs = run_data.transitions
    actions = np.asarray(actions)
    actions = (actions.astype(np.int32) if np.issubdtype(actions.dtype, np.integer)
               else actions.astype(np.float32))
    return ExpertData(
        obs=np.asarray(obs, np.float32),
        actions=actions,
        next_obs=np.asarray(next_obs, np.float32),
        terminated=np.asarray(run_data.demos.terminations, np.float32),
    )


# ------------------------------------------------------------------ configuration
@dataclasses.dataclass(frozen=True)
class AdversarialConfig:
    """Static settings of the adversarial step (hashable).

    Attributes:
      kind: ``"gail"`` or ``"airl"``.
      hidden_sizes: ReLU layers of each discriminator MLP (GAIL's ``D``, AIRL's ``g``
        and ``h``); imitation's reward nets use (32, 32).
      disc_steps: discriminator Adam steps per PPO update.
      disc_batch: expert (and rollout) transitions per discriminator step; at most the
        rollout's ``num_envs * num_steps``.
      gail_reward: GAIL's policy reward, ``"softplus"`` (``-log(1 - D)``) or
        ``"logit"`` (``log D - log(1 - D)``).
      shaping_gamma: AIRL's ``gamma`` in ``f``; None: PPO's discount.
      absorbing: treat termination as entering an absorbing state whose
        discriminator value is learned from how often each side reaches it (see the
        module docstring); False: the absorbing state is worth 0 to the policy.
    """

    kind: str = "gail"
    hidden_sizes: tuple[int, ...] = (32, 32)
    disc_steps: int = 4
    disc_batch: int = 512
    gail_reward: str = "softplus"
    shaping_gamma: float | None = None
    absorbing: bool = False

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"AdversarialConfig.kind must be one of {KINDS}")
        if self.gail_reward not in GAIL_REWARDS:
            raise ValueError(
                f"AdversarialConfig.gail_reward must be one of {GAIL_REWARDS}")
        if self.disc_steps < 1 or self.disc_batch < 1:
            raise ValueError("disc_steps and disc_batch must be >= 1")
        sizes = tuple(int(h) for h in self.hidden_sizes)
        object.__setattr__(self, "hidden_sizes", sizes)


class AdversarialHparams(NamedTuple):
    """Traced hyperparameters of the discriminator (scalars; stack them to sweep).

    Attributes:
      lr: Adam step of the discriminator.
      grad_penalty: weight of the gradient penalty (GAIL; AIRL ignores it).
      gp_target: the penalty's target gradient norm.
    """

    lr: Any
    grad_penalty: Any
    gp_target: Any


def make_adversarial_hparams(kind: str = "gail", *, lr: float = 3e-4,
                             grad_penalty: float | None = None,
                             gp_target: float = 0.0) -> AdversarialHparams:
    """``AdversarialHparams`` as float32 scalars. ``grad_penalty`` defaults to 1 for
    GAIL, 0 for AIRL (FLAIROx: ``grad_penalty=10, gp_target=0.4``)."""
    if grad_penalty is None:
        grad_penalty = 1.0 if kind == "gail" else 0.0
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return AdversarialHparams(f(lr), f(grad_penalty), f(gp_target))


# -------------------------------------------------------------- discriminators
class GAILParams(NamedTuple):
    """GAIL's discriminator: ``logit D(s, a) = MLP([z(s), enc(a)])``.

    Attributes:
      net: Linen params of ``jaxirl.families.mlp.MLP`` on ``[d + A]`` inputs.
      obs_norm: expert state standardiser ``[d]``.
      act_norm: expert action standardiser ``[A]`` (continuous), or the identity over
        the ``A`` one-hot slots (discrete).
      absorbing: ``[]`` the logit of ``D`` at the absorbing state (0 and unused
        without absorbing states).
    """

    net: Any
    obs_norm: Standardiser
    act_norm: Standardiser
    absorbing: jax.Array


class AIRLParams(NamedTuple):
    """AIRL's discriminator: the state reward ``g`` and the potential ``h``.

    Attributes:
      g: ``MLPParams`` (``g(s)``, the recovered reward; carries the standardiser).
      h: Linen params of the potential ``h(s)`` (an ``MLP`` on ``z(s)``, same
        standardiser).
      absorbing: ``[]`` ``g`` at the absorbing state (0 and unused without absorbing
        states; ``h`` is 0 there).
    """

    g: mlp.MLPParams
    h: Any
    absorbing: jax.Array


def _z(std: Standardiser, x: jax.Array) -> jax.Array:
    """Standardised, clipped inputs (constants: no gradient to the statistics)."""
    std = jax.lax.stop_gradient(std)
    return jnp.clip(standardise(std, x), -mlp.Z_CLIP, mlp.Z_CLIP)


def gail_inputs(params: GAILParams, obs: jax.Array, actions: jax.Array,
                discrete: bool) -> jax.Array:
    """``[N, d + A]`` discriminator inputs of ``obs [N, d]`` and ``actions``."""
    if discrete:
        n = params.act_norm.mean.shape[-1]
        enc = jax.nn.one_hot(actions, n, dtype=jnp.float32)
    else:
        enc = _z(params.act_norm, actions.reshape(actions.shape[0], -1))
    return jnp.concatenate([_z(params.obs_norm, obs), enc], axis=-1)


def gail_logits_of_inputs(params: GAILParams, x: jax.Array) -> jax.Array:
    """``[...]`` logit of ``D`` at inputs ``x [..., d + A]``."""
    return mlp.apply_mlp(params.net, x)[..., 0]


def gradient_penalty(fn: Callable[[jax.Array], jax.Array], x_expert: jax.Array,
                     x_policy: jax.Array, alpha: jax.Array, target) -> jax.Array:
    """WGAN-GP's penalty on interpolates, as FLAIROx/jaxirl applies it to GAIL.

    ``mean_i (||grad_x fn(x_hat_i)|| - target)^2``, ``x_hat_i = alpha_i x_expert_i +
    (1 - alpha_i) x_policy_i``.

    Args:
      fn: scalar function of one input ``[F] -> []`` (the discriminator's ``D``).
      x_expert, x_policy: ``[M, F]`` paired inputs.
      alpha: ``[M]`` interpolation weights in ``[0, 1]``.
      target: the target norm (FLAIROx: 0.4; WGAN-GP: 1).

    Returns:
      ``[]`` the penalty.
    """
    x_hat = alpha[:, None] * x_expert + (1.0 - alpha[:, None]) * x_policy
    grads = jax.vmap(jax.grad(fn))(x_hat)
    norm = jnp.sqrt(jnp.sum(grads**2, axis=-1) + 1e-12)
    return jnp.mean((norm - target) ** 2)


def airl_logits(g_s: jax.Array, h_s: jax.Array, h_next: jax.Array,
                terminated: jax.Array, logp: jax.Array, gamma) -> jax.Array:
    """``logit D = f - log pi(a|s)``, ``f = g(s) + gamma (1 - terminated) h(s') -
    h(s)``, so ``sigmoid(logit) = exp(f) / (exp(f) + pi(a|s))``; all ``[N]``."""
    f = g_s + gamma * (1.0 - terminated) * h_next - h_s
    return f - logp


def airl_terms(params: AIRLParams, obs: jax.Array, next_obs: jax.Array):
    """``(g(s), h(s), h(s'))``, each ``[N]``."""
    std = params.g.standardiser
    g_s = mlp.apply_mlp(params.g.net, _z(std, obs))[..., 0]
    h_s = mlp.apply_mlp(params.h, _z(std, obs))[..., 0]
    h_next = mlp.apply_mlp(params.h, _z(std, next_obs))[..., 0]
    return g_s, h_s, h_next


def absorbing_logit(n_expert, t_expert, n_policy, t_policy) -> jax.Array:
    """The optimal discriminator logit at the absorbing state (``[]``).

    Each side's absorbing frequency is its terminations over its transitions plus
    terminations, ``(t + 1/2) / (n + t + 1)`` with half a pseudo-count, and the logit is
    the log ratio of the expert's to the policy's: the value binary cross entropy is
    minimal at for a single point seen with those frequencies.

    Args:
      n_expert, t_expert: the expert's transitions and terminations.
      n_policy, t_policy: the rollout's.
    """
    def log_freq(n, t):
        n, t = jnp.asarray(n, jnp.float32), jnp.asarray(t, jnp.float32)
        return jnp.log(t + 0.5) - jnp.log(n + t + 1.0)

    return log_freq(n_expert, t_expert) - log_freq(n_policy, t_policy)


def recovered_reward(params: AIRLParams) -> mlp.MLPParams:
    """AIRL's state reward ``g - g(abs)`` (a ``jaxirl.families.mlp`` reward; ``g``
    itself without absorbing states, where ``params.absorbing`` is 0): the head's bias
    is shifted so that ending an episode is worth 0, as it is to PPO."""
    net = params.g.net
    head = f"Dense_{len(mlp.layer_sizes(net)) - 1}"
    layers = dict(net["params"])
    layers[head] = dict(layers[head], bias=layers[head]["bias"] - params.absorbing)
    return params.g._replace(net={"params": layers})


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


class _Batch(NamedTuple):
    """Flat transitions the discriminator sees (``[M, ...]``)."""

    obs: jax.Array
    actions: jax.Array
    next_obs: jax.Array
    terminated: jax.Array
    logp: jax.Array  # log pi(a|s) under the collecting policy (AIRL)


def _disc_tx(hp: AdversarialHparams) -> optax.GradientTransformation:
    """Adam with a traced step (its state does not depend on the step)."""
    return optax.chain(optax.scale_by_adam(), optax.scale(-hp.lr))


class Adversarial(NamedTuple):
    init: Callable[[PRNGKey, Any, AdversarialHparams], AdversarialState]
    step: Callable[[AdversarialState, ExpertData], tuple[AdversarialState, dict]]
    init_params: Callable[[PRNGKey, ExpertData], Any]
    policy_reward: Callable[..., jax.Array]
    cfg: StaticConfig
    adv: AdversarialConfig


def make_adversarial(cfg: StaticConfig, adv: AdversarialConfig) -> Adversarial:
    """Builds ``init``, ``init_params`` and the pure epoch step of GAIL or AIRL.

    Args:
      cfg: the harness's static configuration (environment, PPO settings of an epoch,
        the evaluation rollout's size).
      adv: the adversarial settings.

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
    pcfg = cfg.ppo
    network, base = _make_network(cfg.env_name, pcfg)
    discrete = is_discrete(base)
    n_actions = int(base.action_size)
    train_env = envs.make_training_env(cfg.env_name, pcfg.num_envs)
    env_step = make_env_step(train_env, network.apply, pcfg, discrete)
    tx = ppo.make_optimizer(pcfg)
    ppo_init, _ = ppo.make_ppo(cfg.env_name, pcfg)
    roll = ppo.make_rollout(cfg.env_name, pcfg, cfg.rollout_envs, cfg.rollout_steps)
    gamma = pcfg.gamma if adv.shaping_gamma is None else adv.shaping_gamma
    n_batch = min(adv.disc_batch, pcfg.batch_size)

    def init_params(key: PRNGKey, expert: ExpertData):
        std = fit_standardiser(np.asarray(expert.obs))
        std = Standardiser(jnp.asarray(std.mean, jnp.float32),
                           jnp.asarray(std.std, jnp.float32))
        k1, k2 = jax.random.split(key)
        if adv.kind == "airl":
            return AIRLParams(
                g=mlp.init_params(k1, std, adv.hidden_sizes),
                h=mlp.init_mlp(k2, std.mean.shape[-1], adv.hidden_sizes),
                absorbing=jnp.zeros((), jnp.float32),
            )
        if discrete:
            act = Standardiser(jnp.zeros((n_actions,)), jnp.ones((n_actions,)))
        else:
            acts = np.asarray(expert.actions).reshape(len(expert.obs), -1)
            a = fit_standardiser(acts)
            act = Standardiser(jnp.asarray(a.mean, jnp.float32),
                               jnp.asarray(a.std, jnp.float32))
        n_act = n_actions if discrete else act.mean.shape[-1]
        net = mlp.init_mlp(k1, std.mean.shape[-1] + n_act, adv.hidden_sizes)
        return GAILParams(net, std, act, jnp.zeros((), jnp.float32))

    def init(key: PRNGKey, params, hp: AdversarialHparams) -> AdversarialState:
        k_ppo, key = jax.random.split(key)
        return AdversarialState(
            reward_params=params,
            opt_state=_disc_tx(hp).init(params),
            ppo_state=ppo_init(k_ppo),
            hparams=hp,
            key=key,
            epoch=jnp.zeros((), jnp.int32),
            policy_counts=jnp.zeros((2,), jnp.float32),
        )

    def logits(params, b: _Batch) -> jax.Array:
        if adv.kind == "gail":
            return gail_logits_of_inputs(params, gail_inputs(params, b.obs, b.actions,
                                                             discrete))
        g_s, h_s, h_next = airl_terms(params, b.obs, b.next_obs)
        return airl_logits(g_s, h_s, h_next, b.terminated, b.logp, gamma)

    def reward_of_logit(lg):
        if adv.kind == "gail" and adv.gail_reward == "softplus":
            return jax.nn.softplus(lg)  # -log(1 - D)
        return lg  # log D - log(1 - D)

    def policy_reward(params, b: _Batch) -> jax.Array:
        r = reward_of_logit(logits(params, b))
        if adv.absorbing:  # relative to the absorbing state's, which PPO counts as 0
            r = r - reward_of_logit(params.absorbing)
        return r

    def disc_loss(params, hp, e: _Batch, p: _Batch, alpha):
        le, lp = logits(params, e), logits(params, p)
        bce = jax.nn.softplus(-le).mean() + jax.nn.softplus(lp).mean()
        gp = jnp.zeros(())
        if adv.kind == "gail":
            xe = gail_inputs(params, e.obs, e.actions, discrete)
            xp = gail_inputs(params, p.obs, p.actions, discrete)
            d_of_x = lambda x: jax.nn.sigmoid(gail_logits_of_inputs(params, x))  # noqa: E731
            gp = gradient_penalty(d_of_x, xe, xp, alpha, hp.gp_target)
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
        return _log_prob(discrete, pi, actions)

    def train_disc(params, opt_state, hp, pp, expert: ExpertData, policy: _Batch, key):
        n_e, n_p = expert.obs.shape[0], policy.obs.shape[0]

        def disc_step(carry, k):  # one Adam step on fresh expert and rollout samples
            params, opt_state = carry
            k_e, k_p, k_a = jax.random.split(k, 3)
            ie = jax.random.randint(k_e, (n_batch,), 0, n_e)
            ip = jax.random.randint(k_p, (n_batch,), 0, n_p)
            e_obs, e_act = expert.obs[ie], expert.actions[ie]
            logp_e = (expert_logp(pp, e_obs, e_act) if adv.kind == "airl"
                      else jnp.zeros((n_batch,)))
            e = _Batch(e_obs, e_act, expert.next_obs[ie], expert.terminated[ie], logp_e)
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

    def ppo_round(carry, k_disc):
        # one round: rollout, discriminator steps on it, PPO update on its reward
        ps, params, opt_state, hp, expert, counts = carry
        key, k_roll, k_epochs = jax.random.split(ps.key, 3)
        pp = ps.policy_params
        env_state, traj = collect(env_step, pp, ps.env_state, k_roll, pcfg.num_steps)
        _, next_values = network.apply(
            pp.params, ppo.normalize_obs(pcfg, pp.obs_norm, traj.final_obs)
        )
        flat = lambda x: x.reshape((pcfg.batch_size, *x.shape[2:]))  # noqa: E731
        policy = jax.tree.map(flat, _Batch(traj.obs, traj.action, traj.final_obs,
                                           traj.terminated, traj.logp))
        policy = jax.lax.stop_gradient(policy)
        params, opt_state, d_aux = train_disc(params, opt_state, hp, pp, expert, policy,
                                              k_disc)
        counts = counts + jnp.stack([jnp.float32(pcfg.batch_size),
                                     policy.terminated.sum()])
        if adv.absorbing:
            params = params._replace(absorbing=absorbing_logit(
                expert.obs.shape[0], expert.terminated.sum(), counts[0], counts[1]))
        d_aux["absorbing_logit"] = params.absorbing
        reward = jax.lax.stop_gradient(policy_reward(params, policy)).reshape(
            traj.true_reward.shape
        )
        scaled, ret_stats, disc_ret = _normalise_reward(
            pcfg, reward * pcfg.reward_scale, traj.episode_done, ps
        )
        adv_t, target = ppo.compute_gae(
            scaled, traj.value, next_values, traj.terminated, traj.episode_done,
            pcfg.gamma, pcfg.gae_lambda,
        )
        batch = ppo.PPOBatch(traj.obs_in, traj.action, traj.logp, traj.value, adv_t,
                             target)
        batch = jax.tree.map(flat, batch)
        net_params, ppo_opt, aux = _run_epochs(
            network.apply, discrete, tx, pcfg, pp.params, ps.opt_state, k_epochs, batch
        )
        obs_norm = pp.obs_norm
        if pcfg.normalize_obs:
            obs_norm = ppo.update_stats(obs_norm, traj.obs)
        new_ps = ps._replace(
            params=net_params, opt_state=ppo_opt, env_state=env_state,
            obs_norm=obs_norm, return_norm=ret_stats, discounted_return=disc_ret,
            key=key, update_step=ps.update_step + 1,
        )
        m = _metrics(pcfg, aux, traj, reward, ps.update_step)
        m.update(d_aux)
        return (new_ps, params, opt_state, hp, expert, counts), m

    def step(state: AdversarialState, expert: ExpertData):
        key, k_rounds, k_roll = jax.random.split(state.key, 3)
        expert = ExpertData(*(jnp.asarray(x) for x in expert))
        carry = (state.ppo_state, state.reward_params, state.opt_state, state.hparams,
                 expert, state.policy_counts)
        (ps, params, opt_state, _, _, counts), m = jax.lax.scan(
            ppo_round, carry, jax.random.split(k_rounds, pcfg.num_updates)
        )
        traj = jax.lax.stop_gradient(roll(ps, k_roll))
        weights = first_episode_weights(traj)
        n_eps = jnp.maximum(weights[0].size, 1)
        keys = ("disc_loss", "bce", "grad_penalty", "expert_d", "policy_d",
                "disc_accuracy", "reward", "absorbing_logit")
        metrics = {k: m[k].mean() for k in keys}
        metrics.update(
            rollout_return=(traj.reward * weights).sum() / n_eps,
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
