"""``gail`` and ``airl``: adversarial imitation (``jaxirl.adversarial``) as methods.

Their PPO is the harness's (``jaxirl.task_settings``: return normalisation, the
task's discount) with the learning rate annealed to a tenth over their own run
(``adversarial_ppo``; also for the fresh policy on AIRL's ``g``). They have no
stopping criterion of their own (``Method.stop_metric``): their epochs are twice the
task's fixed count (``epoch_scale``). AIRL's recovered reward ``g`` trains a fresh policy and has
controls (``g``'s head weights zeroed with its learned bias kept, that bias negated
where episodes terminate, and a freshly initialised ``g``); GAIL's
discriminator is a function of the learner's current state-action distribution, not a
reward meant to transfer: GAIL is scored by the policy trained against it.
"""

from __future__ import annotations

import functools

import jax

from jaxirl import adversarial, distributed, outputs
from jaxirl.adversarial import AIRL, GAIL, Discriminator
from jaxirl.families import MLP_REWARD
from jaxirl.families import mlp as mlp_family
from jaxirl.irl import make_irl
from jaxirl.methods.base import LearnedReward, Method, Setup
from jaxirl.methods.shared import initial_states
from jaxirl.pipeline import Machine, irl_init, jitted_init, shapes, static_config


def adversarial_ppo(cfg) -> dict:
    """The adversarial methods' overrides of the harness's PPO: return normalisation
    (a discriminator's reward has no fixed scale) and the learning rate annealed
    linearly to a tenth over the whole run (``epochs * ppo_updates`` updates), so the
    policy settles once the discriminator does."""
    return dict(normalize_reward=True, anneal_lr=True, anneal_floor=0.1,
                anneal_horizon=int(cfg.epochs) * int(cfg.ppo_updates))


def _overrides(cfg) -> tuple:
    return tuple(sorted(adversarial_ppo(cfg).items()))


def gail_reward(cfg) -> str:
    """GAIL's policy reward for ``cfg``: the logit ``log D - log(1 - D)`` where episodes
    terminate (``cfg.absorbing``, which also gives the discriminator its absorbing
    state, ``AdversarialConfig.absorbing``), ``-log(1 - D)`` (the original's) where
    they do not.

    ``-log(1 - D)`` is positive everywhere, so on a task that ends when it succeeds
    (Acrobot, the MountainCars) it pays the policy to keep the episode going, the
    survival bias of Kostrikov et al. (2019); the logit is negative where the
    discriminator sees the policy (on Acrobot-v1, 3 seeds: 0.528 +- 0.153 normalised
    with ``-log(1 - D)``, 0.985 +- 0.002 with the logit). Alone, the logit has the
    opposite bias where the expert never terminates (brax/inverted_pendulum with the
    spring backend: 0.224). Paying every step relative to the absorbing state's value
    (see ``jaxirl.adversarial``) lifts that to 0.569, and to 0.899 with brax's own
    discount; the original reward without absorbing states (``--no-absorbing``) still
    does better there (1.03). With the positional backend, the default there now, the
    logit scores 0.255, 1.000 and 1.000. On fixed-horizon tasks the original's reward
    stays (seals/CartPole-v0: 500 on every seed)."""
    return "logit" if cfg.absorbing else "softplus"


def adversarial_machine(cfg, disc: Discriminator) -> Machine:
    """The GAIL or AIRL ``Machine`` of ``cfg`` (``adversarial_ppo``, ``gail_reward``);
    memoised like ``pipeline.make_machine``."""
    return _adversarial(disc, gail_reward(cfg), bool(cfg.absorbing), _overrides(cfg),
                        *shapes(cfg))


@functools.lru_cache(maxsize=8)
def _adversarial(disc, reward, absorbing, overrides, *shapes) -> Machine:
    static = static_config(*shapes, **dict(overrides))
    adv = adversarial.make_adversarial(
        static, adversarial.AdversarialConfig(disc, gail_reward=reward,
                                              absorbing=absorbing))
    return Machine(adv, static, jitted_init(adv))


def mlp_machine(cfg) -> Machine:
    """The frozen-reward IRL step for fresh policies on an MLP reward (AIRL's ``g``),
    with the adversarial methods' PPO (``adversarial_ppo``)."""
    return _mlp(_overrides(cfg), *shapes(cfg))


@functools.lru_cache(maxsize=8)
def _mlp(overrides, *shapes) -> Machine:
    static = static_config(*shapes, **dict(overrides))
    irl = make_irl(static, MLP_REWARD)
    return Machine(irl, static, irl_init(irl))


def _setup(disc: Discriminator):
    def setup(cfg, data, seeds=None) -> Setup:
        m, expert = adversarial_machine(cfg, disc), adversarial.expert_data(data)
        hp = adversarial.make_adversarial_hparams(disc)

        def init(key):
            params = m.irl.init_params(jax.random.fold_in(key, 1), expert)
            return m.init(key, params, hp)

        return Setup(m, initial_states(init, cfg, seeds), expert)

    return setup


def airl_reward(cfg, s: Setup, final) -> LearnedReward:
    """AIRL's recovered rewards ``g`` (stacked) and the step that trains fresh
    policies on them."""
    params = distributed.fetch(final.reward_params)
    return LearnedReward(mlp_machine(cfg), adversarial.recovered_reward(params),
                         mlp_family.control_rewards)


def airl_figures(cfg, history, s: Setup, learned, data, baseline) -> None:
    """The recovered reward on the spec's slice at three epochs, against the true."""
    params = jax.device_get(s.state.reward_params)
    outputs.write_reward_figures(cfg.out, cfg.spec, cfg.epochs, history, params,
                                 data.expert_obs, adversarial.recovered_reward)


GAIL_METHOD = Method(
    name="gail", label="GAIL", short="GAIL", scored_policy="irl_policy",
    setup=_setup(GAIL), epoch_scale=2,
)
AIRL_METHOD = Method(
    name="airl", label="AIRL", short="AIRL", scored_policy="learned_reward_policy",
    setup=_setup(AIRL), learned_reward=airl_reward, figures=airl_figures,
    features="mlp", epoch_scale=2,
)
