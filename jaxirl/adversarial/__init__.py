"""GAIL and AIRL: adversarial imitation as an IRL step of the harness's shape.

``make_adversarial(static_cfg, AdversarialConfig(kind))`` returns ``init`` and a pure,
jittable, vmappable epoch step, like ``jaxirl.irl.make_irl``::

    adv = make_adversarial(static_cfg, AdversarialConfig(GAIL))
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
logit; ``jaxirl.methods`` picks it where episodes terminate, see
``methods.gail_reward``).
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
a run (AIRL's ``g`` on CartPole-v1, CHANGELOG.md). DAC's own discriminator, which
scores the absorbing state with the network, shares the live states' confidence.

AIRL (Fu et al. 2018): ``D(s, a, s') = exp(f) / (exp(f) + pi(a|s))``, ``f(s, s') =
g(s) + gamma (1 - terminated) h(s') - h(s)``, so ``logit D = f - log pi(a|s)``; the
policy's reward is ``log D - log(1 - D) = f - log pi``. ``g`` is state-only (a
``jaxirl.families.mlp.MLPParams``), so it is a reward of the harness's kind: a fresh
policy is trained on it and it is compared with the true reward like any learned one.
With absorbing states ``h`` is 0 there and ``g`` at the absorbing state is its logit
above (``log pi = 0``: there is nothing to choose); the recovered reward is
``g - g(abs)`` (``recovered_reward``), so ending an episode is worth 0 to the fresh
policy, as PPO has it.

A round is PPO's own update (``jaxirl.ppo.make_learner``): ``collect``, the
discriminator's steps on that rollout, then ``learn`` on a reward computed from whole
transitions ``(s, a, s', log pi)``, where ``make_ppo``'s injected reward sees only
``s``. GAIL and AIRL are two ``Discriminator`` values (``discriminators.py``), one step
(``step.py``) serves both.
"""

from jaxirl.adversarial.discriminators import (
    AIRL,
    DISCRIMINATORS,
    GAIL,
    GAIL_REWARDS,
    AIRLParams,
    Batch,
    Discriminator,
    ExpertData,
    GAILParams,
    absorbing_logit,
    airl_logits,
    airl_terms,
    expert_data,
    gail_inputs,
    gail_logits_of_inputs,
    gradient_penalty,
    recovered_reward,
)
from jaxirl.adversarial.step import (
    Adversarial,
    AdversarialConfig,
    AdversarialHparams,
    AdversarialState,
    make_adversarial,
    make_adversarial_hparams,
)

KINDS = tuple(DISCRIMINATORS)

__all__ = [
    "AIRL", "AIRLParams", "Adversarial", "AdversarialConfig", "AdversarialHparams",
    "AdversarialState", "Batch", "DISCRIMINATORS", "Discriminator", "ExpertData",
    "GAIL", "GAILParams", "GAIL_REWARDS", "KINDS", "absorbing_logit", "airl_logits",
    "airl_terms", "expert_data", "gail_inputs", "gail_logits_of_inputs",
    "gradient_penalty", "make_adversarial", "make_adversarial_hparams",
    "recovered_reward",
]
