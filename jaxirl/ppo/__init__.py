"""Pure-JAX PPO (PureJaxRL style) with an injectable reward.

One PPO for every environment of ``envs``, with discrete (categorical) or continuous
(Gaussian with a state-independent log-std, no tanh squashing; the environment clips
the action) actions; ``env`` below is a registered name (``envs.env_names()``) or an
``EnvSpec``, whose ``ppo`` field holds its tuned defaults. A whole run of
``config.num_updates`` updates is one ``lax.scan``, so it jits, vmaps over seeds and
over reward parameters (``make_learner`` gives the pieces of one update, ``collect``
and ``learn(state, collected, reward)``, for a reward of whole transitions)::

    init, train = make_ppo(env, default_config(env))
    state = jax.jit(init)(jax.random.key(0))
    state, metrics = jax.jit(train)(state, None)       # true reward
    # seeds x rewards in one compiled call:
    states = jax.vmap(init)(jax.random.split(jax.random.key(0), 4))
    states, metrics = jax.jit(jax.vmap(train))(states, stacked_reward_params)

The reward the policy optimises is ``reward_fn(reward_params, obs)`` evaluated on the
raw (unnormalised) pre-step observation ``s_t`` of every transition
``(s_t, a_t, s_{t+1})`` (or on ``reward_inputs(s_t, a_t)``, a reward of states and
actions), or the environment's true reward when ``reward_fn`` is None.
Episode metrics always report the *true* return.

Warm start: ``train(state, ...)`` continues from ``state`` (parameters, optimiser
moments, environments, observation statistics, update counter). The learning-rate
schedule is a function of the optimiser's own step count, so a second call continues
the schedule where the first stopped: with ``anneal_lr=True`` the rate falls linearly
from ``lr`` to ``lr * anneal_floor`` over ``anneal_horizon`` updates (default
``num_updates``, i.e. one ``train`` call) and then stays at the floor. For repeated
warm-started calls (the IRL loop) use ``anneal_lr=False`` or an ``anneal_horizon``
that covers all calls (``jaxirl.task_settings``: the most epochs' updates).

Modules (brax's ``training/agents/ppo`` layout): ``config`` (``PPOConfig``, defaults,
optimiser), ``stats`` (running normalisation statistics), ``networks`` (actor-critic,
action distributions, ``make_policy``), ``losses`` (``compute_ppo_loss``,
``compute_gae``), ``rollout`` (the one env-step function, ``rollout``) and ``train``
(``PPOState``, ``make_ppo``). All pure JAX; a trained policy as a host callable for the
gymnasium originals is ``jaxirl.evaluation.as_numpy_policy``.
"""

from jaxirl.ppo.config import (
    PPOConfig,
    default_config,
    learning_rate,
    make_optimizer,
)
from jaxirl.ppo.losses import (
    PPOBatch,
    compute_gae,
    compute_ppo_loss,
    discounted_returns,
)
from jaxirl.ppo.networks import (
    ActorCritic,
    PolicyParams,
    entropy,
    log_prob,
    make_network,
    make_policy,
    orthogonal,
)
from jaxirl.ppo.rollout import (
    first_episode_weights,
    first_episodes_return,
    make_rollout,
    rollout,
)
from jaxirl.ppo.stats import RunningStats, init_stats, normalize_obs, update_stats
from jaxirl.ppo.train import (
    Collected,
    PPOLearner,
    PPOState,
    RewardFn,
    make_learner,
    make_ppo,
)

__all__ = [
    "ActorCritic",
    "Collected",
    "PPOBatch",
    "PPOConfig",
    "PPOLearner",
    "PPOState",
    "PolicyParams",
    "RewardFn",
    "RunningStats",
    "compute_gae",
    "compute_ppo_loss",
    "default_config",
    "discounted_returns",
    "entropy",
    "first_episode_weights",
    "first_episodes_return",
    "init_stats",
    "learning_rate",
    "log_prob",
    "make_learner",
    "make_network",
    "make_optimizer",
    "make_policy",
    "make_ppo",
    "make_rollout",
    "normalize_obs",
    "orthogonal",
    "rollout",
    "update_stats",
]
