"""Pure-JAX PPO (PureJaxRL style) with an injectable reward.

One PPO for the discrete (categorical: CartPole-v1, seals/CartPole-v0) and continuous
(Gaussian with a state-independent log-std, no tanh squashing; the environment clips
the action: Pendulum-v1) environments of ``envs``. A whole run of ``config.num_updates``
updates is one ``lax.scan``, so it jits, vmaps over seeds and over reward parameters::

    init, train = make_ppo("CartPole-v1", default_config("CartPole-v1"))
    state = jax.jit(init)(jax.random.key(0))
    state, metrics = jax.jit(train)(state, None)       # true reward
    # seeds x rewards in one compiled call:
    states = jax.vmap(init)(jax.random.split(jax.random.key(0), 4))
    states, metrics = jax.jit(jax.vmap(train))(states, stacked_reward_params)

The reward the policy optimises is ``reward_fn(reward_params, obs)`` evaluated on the
raw (unnormalised) pre-step observation ``s_t`` of every transition
``(s_t, a_t, s_{t+1})``, or the environment's true reward when ``reward_fn`` is None.
Episode metrics always report the *true* return.

Warm start: ``train(state, ...)`` continues from ``state`` (parameters, optimiser
moments, environments, observation statistics, update counter). The learning-rate
schedule is a function of the optimiser's own step count, so a second call continues
the schedule where the first stopped: with ``anneal_lr=True`` the rate falls linearly
from ``lr`` to ``lr * anneal_floor`` over ``anneal_horizon`` updates (default
``num_updates``, i.e. one ``train`` call) and then stays at the floor. For repeated
warm-started calls (the IRL loop) use ``anneal_lr=False`` (``default_config(...,
warm_start=True)``) or an ``anneal_horizon`` that covers all calls.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
from brax.envs.base import State as EnvState

import envs
from jaxirl.types import PRNGKey, PyTree, Transition

RewardFn = Callable[[Any, jax.Array], jax.Array]

_LOG_2PI = float(np.log(2.0 * np.pi))


# --------------------------------------------------------------------------- config
@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """Static PPO settings (hashable: everything here fixes shapes or loop lengths).

    Attributes:
      num_envs: parallel training environments ``B``.
      num_steps: rollout length ``T`` per update (batch ``B * T`` transitions).
      num_updates: PPO updates per ``train`` call.
      update_epochs: passes over each rollout batch.
      num_minibatches: minibatches per epoch (must divide ``B * T``).
      gamma: discount.
      gae_lambda: GAE lambda.
      clip_eps: PPO ratio clip (also the value clip when ``clip_value``).
      clip_value: use the clipped value loss of PPO2 / PureJaxRL.
      ent_coef: entropy bonus coefficient.
      vf_coef: value loss coefficient.
      max_grad_norm: global gradient-norm clip.
      lr: Adam learning rate (at update 0 when annealed).
      anneal_lr: decay the rate linearly with the optimiser step count.
      anneal_horizon: updates over which the rate decays (None: ``num_updates``).
      anneal_floor: final rate as a fraction of ``lr``.
      adam_eps: Adam epsilon.
      hidden_sizes: hidden layer widths of the actor and of the critic (separate MLPs).
      activation: ``"tanh"`` or ``"relu"``.
      init_log_std: initial log standard deviation (continuous actions).
      normalize_obs: normalise network inputs with running mean/variance statistics
        kept in ``PPOState.obs_norm`` (updated after each rollout).
      obs_clip: clip normalised observations to ``[-obs_clip, obs_clip]``.
      reward_scale: multiply the optimised reward by this before GAE.
      normalize_reward: divide the (scaled) reward by the running standard deviation
        of the discounted return (SB3 ``VecNormalize``), clipped to
        ``[-reward_clip, reward_clip]``; makes PPO insensitive to the scale of an
        injected reward (statistics in ``PPOState.return_norm``).
      reward_clip: clip of the normalised reward.
    """

    num_envs: int = 4
    num_steps: int = 128
    num_updates: int = 100
    update_epochs: int = 4
    num_minibatches: int = 4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_eps: float = 0.2
    clip_value: bool = True
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    lr: float = 2.5e-4
    anneal_lr: bool = True
    anneal_horizon: int | None = None
    anneal_floor: float = 0.0
    adam_eps: float = 1e-5
    hidden_sizes: tuple[int, ...] = (64, 64)
    activation: str = "tanh"
    init_log_std: float = 0.0
    normalize_obs: bool = False
    obs_clip: float = 10.0
    reward_scale: float = 1.0
    normalize_reward: bool = False
    reward_clip: float = 10.0

    def __post_init__(self):
        for name in ("num_envs", "num_steps", "num_updates", "update_epochs"):
            if int(getattr(self, name)) < 1:
                raise ValueError(
                    f"PPOConfig.{name} must be >= 1, got {getattr(self, name)}"
                )
        batch = self.num_envs * self.num_steps
        if self.num_minibatches < 1 or batch % self.num_minibatches:
            raise ValueError(
                f"PPOConfig.num_minibatches ({self.num_minibatches}) must divide "
                f"num_envs * num_steps ({batch})"
            )
        if self.activation not in ("tanh", "relu"):
            raise ValueError(
                f"PPOConfig.activation must be 'tanh' or 'relu', got "
                f"{self.activation!r}"
            )
        if self.anneal_horizon is not None and self.anneal_horizon < 1:
            raise ValueError("PPOConfig.anneal_horizon must be >= 1 or None")
        # Sequences (e.g. lists from a CLI) would make the config unhashable.
        object.__setattr__(
            self, "hidden_sizes", tuple(int(h) for h in self.hidden_sizes)
        )

    @property
    def batch_size(self) -> int:
        """Transitions per update, ``num_envs * num_steps``."""
        return self.num_envs * self.num_steps

    @property
    def total_steps(self) -> int:
        """Environment steps per ``train`` call."""
        return self.batch_size * self.num_updates


_CARTPOLE = PPOConfig(
    num_envs=8,
    num_steps=128,
    num_updates=300,
    update_epochs=4,
    num_minibatches=2,
    gamma=0.99,
    gae_lambda=0.95,
    clip_eps=0.2,
    ent_coef=0.01,
    lr=2.5e-3,
    anneal_lr=True,
)
_PENDULUM = PPOConfig(
    num_envs=16,
    num_steps=256,
    num_updates=200,
    update_epochs=10,
    num_minibatches=8,
    gamma=0.97,
    gae_lambda=0.95,
    clip_eps=0.2,
    ent_coef=0.01,
    lr=1e-3,
    anneal_lr=True,
    normalize_obs=True,
    reward_scale=0.1,
)
_DEFAULTS = {
    "CartPole-v1": _CARTPOLE,
    # Not normalised: after a fall seals' state drifts without bound and running
    # statistics would squash the upright region (mean return 22 with, 500 without).
    "seals/CartPole-v0": _CARTPOLE,
    "Pendulum-v1": _PENDULUM,
}


def default_config(
    env_name: str, *, warm_start: bool = False, **overrides
) -> PPOConfig:
    """Tuned PPO defaults for ``env_name`` (one ``train`` call trains an expert).

    - CartPole-v1 and seals/CartPole-v0: 8 envs x 128 steps x 300 updates (3.1e5
      steps), 4 epochs of 2 minibatches, lr 2.5e-3 annealed, entropy 0.01, raw
      observations: 500 (greedy) for every seed tried.
    - Pendulum-v1: 16 envs x 256 steps x 200 updates (8.2e5 steps), 10 epochs of 8
      minibatches, gamma 0.97 (rl-zoo: 0.9; longer horizons plan better swing-ups),
      lr 1e-3 annealed, entropy 0.01 (without it some seeds collapse their std in a
      -600 basin), reward x 0.1, observation normalisation: about -150 (value
      iteration on a fine grid gives about -137 over random starts).

    For an injected reward of unknown scale (IRL) consider ``normalize_reward=True``
    (and ``reward_scale=1``) instead of Pendulum's fixed ``reward_scale``.

    Args:
      env_name: one of ``envs.ENV_NAMES``.
      warm_start: settings for repeated warm-started ``train`` calls (the IRL loop):
        no learning-rate annealing.
      **overrides: ``PPOConfig`` fields to replace.

    Returns:
      A ``PPOConfig``.
    """
    if env_name not in _DEFAULTS:
        raise ValueError(
            f"unknown environment {env_name!r}; known: {', '.join(envs.ENV_NAMES)}"
        )
    cfg = _DEFAULTS[env_name]
    if warm_start:
        cfg = dataclasses.replace(cfg, anneal_lr=False)
    return dataclasses.replace(cfg, **overrides)


# --------------------------------------------------------------------------- state
class RunningStats(NamedTuple):
    """Running mean/variance of observations (parallel Welford merge).

    Attributes:
      mean: ``[d]``.
      var: ``[d]`` population variance.
      count: ``[]`` float32 number of samples seen (starts at a tiny epsilon).
    """

    mean: jax.Array
    var: jax.Array
    count: jax.Array


class PolicyParams(NamedTuple):
    """What a policy needs: network parameters and observation statistics."""

    params: PyTree
    obs_norm: RunningStats


class PPOState(NamedTuple):
    """Everything ``train`` carries; a pytree (stack it to vmap over seeds).

    Attributes:
      params: flax parameters of the actor-critic.
      opt_state: optax state (its step count drives the learning-rate schedule).
      env_state: brax ``State`` of the ``num_envs`` training environments.
      obs_norm: running observation statistics (``RunningStats``, ``[d]``).
      return_norm: running statistics of the discounted return (``[1]``), for
        ``normalize_reward``.
      discounted_return: ``[num_envs]`` discounted return of each env's current
        episode so far, for ``return_norm``.
      key: PRNG key for the next update.
      update_step: ``[]`` int32 number of PPO updates done so far.
    """

    params: PyTree
    opt_state: optax.OptState
    env_state: EnvState
    obs_norm: RunningStats
    return_norm: RunningStats
    discounted_return: jax.Array
    key: PRNGKey
    update_step: jax.Array

    @property
    def policy_params(self) -> PolicyParams:
        return PolicyParams(self.params, self.obs_norm)


def init_stats(obs_size: int) -> RunningStats:
    """Empty statistics: mean 0, variance 1, count 1e-4 (SB3's ``RunningMeanStd``)."""
    return RunningStats(
        jnp.zeros((obs_size,), jnp.float32),
        jnp.ones((obs_size,), jnp.float32),
        jnp.asarray(1e-4, jnp.float32),
    )


def update_stats(stats: RunningStats, x: jax.Array) -> RunningStats:
    """Merges a batch ``x [N, d]`` into ``stats`` (Chan et al. parallel update)."""
    x = x.reshape(-1, stats.mean.shape[-1]).astype(jnp.float32)
    b_count = jnp.asarray(x.shape[0], jnp.float32)
    b_mean, b_var = x.mean(0), x.var(0)
    delta = b_mean - stats.mean
    total = stats.count + b_count
    mean = stats.mean + delta * b_count / total
    m2 = (
        stats.var * stats.count
        + b_var * b_count
        + delta**2 * stats.count * b_count / total
    )
    return RunningStats(mean, m2 / total, total)


def normalize_obs(config: PPOConfig, stats: RunningStats, obs: jax.Array) -> jax.Array:
    """Network input for raw ``obs [..., d]`` (identity if not ``normalize_obs``)."""
    obs = obs.astype(jnp.float32)
    if not config.normalize_obs:
        return obs
    z = (obs - stats.mean) / jnp.sqrt(stats.var + 1e-8)
    return jnp.clip(z, -config.obs_clip, config.obs_clip)


# --------------------------------------------------------------------------- network
@jax.jit
def _gram_schmidt(a: jax.Array) -> jax.Array:
    """Q of the QR decomposition of a tall ``a [m, n]`` (positive ``diag(R)``).

    Jitted at module level: an eager ``init`` (one per run, and per configuration in
    a sweep) then compiles its loop once per shape, not once per call.

    Classical Gram-Schmidt, orthogonalised twice per column, in plain matmuls: no
    LAPACK call, so a vmapped ``init`` (seeds stacked) never reaches jaxlib's batched
    QR kernel, whose ``ParallelBatchMap`` has been seen to deadlock XLA's two-thread
    CPU pool when two such kernels run at once.
    """
    n = a.shape[1]

    def column(j, q):  # orthonormalise column j against columns < j
        v = jax.lax.dynamic_index_in_dim(a, j, axis=1, keepdims=False)
        q_prev = q * (jnp.arange(n) < j)
        for _ in range(2):
            v = v - q_prev @ (q_prev.T @ v)
        return jax.lax.dynamic_update_index_in_dim(q, v / jnp.linalg.norm(v), j, 1)

    return jax.lax.fori_loop(0, n, column, jnp.zeros_like(a))


def orthogonal(scale: float = 1.0) -> Callable:
    """``nn.initializers.orthogonal(scale)`` for 2-D kernels, without LAPACK.

    Draws the same normal matrix as flax / ``jax.nn.initializers.orthogonal`` and
    returns the same matrix up to float error (``Q * sign(diag R)``).
    """

    def init(key: PRNGKey, shape: Sequence[int], dtype=jnp.float32) -> jax.Array:
        n_rows, n_cols = shape
        tall = (n_cols, n_rows) if n_rows < n_cols else (n_rows, n_cols)
        q = _gram_schmidt(jax.random.normal(key, tall, jnp.float32))
        if n_rows < n_cols:
            q = q.T
        return (scale * q).astype(dtype)

    return init


class ActorCritic(nn.Module):
    """Separate actor and critic MLPs, orthogonal init as in PureJaxRL (``orthogonal``).

    ``__call__(obs [..., d]) -> (pi, value [...])``: ``pi`` is the logits
    ``[..., n]`` for discrete actions, else ``(mean [..., a], log_std [a])``.
    """

    action_size: int
    discrete: bool
    hidden_sizes: Sequence[int] = (64, 64)
    activation: str = "tanh"
    init_log_std: float = 0.0

    @nn.compact
    def __call__(self, obs: jax.Array):
        act = nn.tanh if self.activation == "tanh" else nn.relu
        hidden = orthogonal(np.sqrt(2.0))
        zeros = nn.initializers.zeros

        a = obs
        for i, h in enumerate(self.hidden_sizes):
            a = act(
                nn.Dense(h, kernel_init=hidden, bias_init=zeros, name=f"actor_{i}")(a)
            )
        head = nn.Dense(
            self.action_size,
            kernel_init=orthogonal(0.01),
            bias_init=zeros,
            name="actor_out",
        )(a)
        c = obs
        for i, h in enumerate(self.hidden_sizes):
            c = act(
                nn.Dense(h, kernel_init=hidden, bias_init=zeros, name=f"critic_{i}")(c)
            )
        value = nn.Dense(
            1,
            kernel_init=orthogonal(1.0),
            bias_init=zeros,
            name="critic_out",
        )(c)[..., 0]
        if self.discrete:
            return head, value
        log_std = self.param(
            "log_std", nn.initializers.constant(self.init_log_std), (self.action_size,)
        )
        return (head, log_std), value


def _make_network(env_name: str, config: PPOConfig) -> tuple[ActorCritic, Any]:
    base = envs.make(env_name)
    net = ActorCritic(
        action_size=base.action_size,
        discrete=bool(base.discrete_actions),
        hidden_sizes=config.hidden_sizes,
        activation=config.activation,
        init_log_std=config.init_log_std,
    )
    return net, base


def _sample(discrete: bool, key: PRNGKey, pi) -> jax.Array:
    if discrete:
        return jax.random.categorical(key, pi).astype(jnp.int32)
    mean, log_std = pi
    return mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape, mean.dtype)


def _mode(discrete: bool, pi) -> jax.Array:
    if discrete:
        return jnp.argmax(pi, axis=-1).astype(jnp.int32)
    return pi[0]


def _log_prob(discrete: bool, pi, action: jax.Array) -> jax.Array:
    if discrete:
        logp = jax.nn.log_softmax(pi)
        return jnp.take_along_axis(logp, action[..., None], axis=-1)[..., 0]
    mean, log_std = pi
    z = (action - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z**2 - log_std - 0.5 * _LOG_2PI, axis=-1)


def _entropy(discrete: bool, pi) -> jax.Array:
    if discrete:
        logp = jax.nn.log_softmax(pi)
        return -jnp.sum(jnp.exp(logp) * logp, axis=-1)
    mean, log_std = pi
    ent = jnp.sum(log_std + 0.5 + 0.5 * _LOG_2PI)
    return jnp.broadcast_to(ent, mean.shape[:-1])


def _lr_schedule(config: PPOConfig) -> optax.Schedule | float:
    if not config.anneal_lr:
        return config.lr
    horizon = config.anneal_horizon or config.num_updates
    steps_per_update = config.update_epochs * config.num_minibatches
    return optax.linear_schedule(
        config.lr, config.lr * config.anneal_floor, horizon * steps_per_update
    )


def make_optimizer(config: PPOConfig) -> optax.GradientTransformation:
    """``chain(clip_by_global_norm, adam)`` with the configured schedule."""
    return optax.chain(
        optax.clip_by_global_norm(config.max_grad_norm),
        optax.adam(_lr_schedule(config), eps=config.adam_eps),
    )


def learning_rate(config: PPOConfig, update_step: jax.Array) -> jax.Array:
    """The learning rate in force at PPO update ``update_step`` (for metrics)."""
    sched = _lr_schedule(config)
    if callable(sched):
        return sched(update_step * config.update_epochs * config.num_minibatches)
    return jnp.asarray(sched, jnp.float32)


# --------------------------------------------------------------------------- training
class _Step(NamedTuple):
    obs: jax.Array  # [B, d] raw s_t
    obs_in: jax.Array  # [B, d] network input for s_t
    action: jax.Array
    logp: jax.Array  # [B]
    value: jax.Array  # [B]
    true_reward: jax.Array  # [B]
    terminated: jax.Array  # [B]
    episode_done: jax.Array  # [B] terminated or truncated
    final_obs: jax.Array  # [B, d] s_{t+1} before any reset
    episode_return: jax.Array  # [B] true return so far (complete where episode_done)


class _Batch(NamedTuple):
    obs_in: jax.Array
    action: jax.Array
    logp: jax.Array
    value: jax.Array
    advantage: jax.Array
    target: jax.Array


def compute_gae(
    rewards: jax.Array,
    values: jax.Array,
    next_values: jax.Array,
    terminated: jax.Array,
    episode_done: jax.Array,
    gamma: float,
    gae_lambda: float,
) -> tuple[jax.Array, jax.Array]:
    """GAE with truncation bootstrapping.

    ``next_values[t]`` is the value of the state the step reached *before* any reset,
    so a truncated step bootstraps from it and a terminated one from zero; the
    recursion stops at every episode end.

    Args:
      rewards: ``[T, B]``.
      values: ``[T, B]`` V(s_t).
      next_values: ``[T, B]`` V(s_{t+1}) of the same episode.
      terminated: ``[T, B]`` 0/1.
      episode_done: ``[T, B]`` 0/1, terminated or truncated.
      gamma: discount.
      gae_lambda: GAE lambda.

    Returns:
      ``(advantages [T, B], value_targets [T, B])``.
    """
    deltas = rewards + gamma * next_values * (1.0 - terminated) - values

    def body(adv_next, x):  # one step of the backward GAE recursion
        delta, done = x
        adv = delta + gamma * gae_lambda * (1.0 - done) * adv_next
        return adv, adv

    _, adv = jax.lax.scan(
        body, jnp.zeros_like(deltas[0]), (deltas, episode_done), reverse=True
    )
    return adv, adv + values


def discounted_returns(
    running: jax.Array, rewards: jax.Array, episode_done: jax.Array, gamma: float
) -> tuple[jax.Array, jax.Array]:
    """Running discounted returns, as SB3's ``VecNormalize`` accumulates them.

    Args:
      running: ``[B]`` discounted return of each env's episode before this rollout.
      rewards: ``[T, B]``.
      episode_done: ``[T, B]`` 0/1; the accumulator restarts after an episode end.
      gamma: discount.

    Returns:
      ``(running [B] after the rollout, returns [T, B])``.
    """

    def body(ret, x):  # accumulate one step, restart after episode ends
        r, done = x
        ret = ret * gamma + r
        return ret * (1.0 - done), ret

    return jax.lax.scan(body, running, (rewards, episode_done))


def make_ppo(
    env_name: str, config: PPOConfig, reward_fn: RewardFn | None = None
) -> tuple[Callable[[PRNGKey], PPOState], Callable[[PPOState, Any], tuple]]:
    """Builds the pure ``init`` and ``train`` functions.

    Args:
      env_name: one of ``envs.ENV_NAMES``; trained in ``envs.make_training_env``.
      config: static settings.
      reward_fn: ``reward_fn(reward_params, obs [N, d]) -> [N]`` on raw pre-step
        observations; None: the environment's true reward.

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
    network, base = _make_network(env_name, config)
    discrete = bool(base.discrete_actions)
    obs_size = int(base.observation_size)
    env = envs.make_training_env(env_name, config.num_envs)
    tx = make_optimizer(config)
    num_mb = config.num_minibatches
    mb_size = config.batch_size // num_mb

    def init(key: PRNGKey) -> PPOState:
        k_net, k_env, key = jax.random.split(key, 3)
        params = network.init(k_net, jnp.zeros((1, obs_size), jnp.float32))
        return PPOState(
            params=params,
            opt_state=tx.init(params),
            env_state=env.reset(k_env),
            obs_norm=init_stats(obs_size),
            return_norm=init_stats(1),
            discounted_return=jnp.zeros((config.num_envs,), jnp.float32),
            key=key,
            update_step=jnp.zeros((), jnp.int32),
        )

    def loss_fn(params, mb: _Batch):
        pi, value = network.apply(params, mb.obs_in)
        logp = _log_prob(discrete, pi, mb.action)
        log_ratio = logp - mb.logp
        ratio = jnp.exp(log_ratio)
        adv = (mb.advantage - mb.advantage.mean()) / (mb.advantage.std() + 1e-8)
        clipped = jnp.clip(ratio, 1.0 - config.clip_eps, 1.0 + config.clip_eps)
        actor_loss = -jnp.mean(jnp.minimum(ratio * adv, clipped * adv))
        v_err = jnp.square(value - mb.target)
        if config.clip_value:
            v_clip = mb.value + jnp.clip(
                value - mb.value, -config.clip_eps, config.clip_eps
            )
            v_err = jnp.maximum(v_err, jnp.square(v_clip - mb.target))
        value_loss = 0.5 * jnp.mean(v_err)
        entropy = jnp.mean(_entropy(discrete, pi))
        total = actor_loss + config.vf_coef * value_loss - config.ent_coef * entropy
        aux = {
            "total_loss": total,
            "actor_loss": actor_loss,
            "value_loss": value_loss,
            "entropy": entropy,
            "approx_kl": jnp.mean((ratio - 1.0) - log_ratio),
            "clip_frac": jnp.mean(jnp.abs(ratio - 1.0) > config.clip_eps),
        }
        return total, aux

    grad_fn = jax.grad(loss_fn, has_aux=True)

    def train(ppo_state: PPOState, reward_params: Any) -> tuple[PPOState, dict]:
        def update(state: PPOState, _):  # one PPO update: rollout, GAE, epochs
            key, k_roll, k_epochs = jax.random.split(state.key, 3)
            params, stats = state.params, state.obs_norm

            def env_step(carry, _):  # one vectorised env step under the current policy
                env_state, key = carry
                key, k_act = jax.random.split(key)
                obs = env_state.obs
                obs_in = normalize_obs(config, stats, obs)
                pi, value = network.apply(params, obs_in)
                action = _sample(discrete, k_act, pi)
                nxt = env.step(env_state, action)
                trunc = nxt.info["truncation"]
                step = _Step(
                    obs=obs,
                    obs_in=obs_in,
                    action=action,
                    logp=_log_prob(discrete, pi, action),
                    value=value,
                    true_reward=nxt.reward,
                    terminated=nxt.done * (1.0 - trunc),
                    episode_done=nxt.done,
                    final_obs=nxt.info["final_obs"],
                    episode_return=nxt.info["episode_metrics"]["sum_reward"],
                )
                return (nxt, key), step

            (env_state, _), traj = jax.lax.scan(
                env_step, (state.env_state, k_roll), None, config.num_steps
            )
            _, next_values = network.apply(
                params, normalize_obs(config, stats, traj.final_obs)
            )
            if reward_fn is None:
                reward = traj.true_reward
            else:
                flat = traj.obs.reshape(-1, obs_size)
                reward = jnp.reshape(
                    reward_fn(reward_params, flat), traj.true_reward.shape
                ).astype(jnp.float32)
            scaled = reward * config.reward_scale
            ret_stats, disc_ret = state.return_norm, state.discounted_return
            if config.normalize_reward:
                disc_ret, rets = discounted_returns(
                    disc_ret, scaled, traj.episode_done, config.gamma
                )
                ret_stats = update_stats(ret_stats, rets[..., None])
                scaled = jnp.clip(
                    scaled / jnp.sqrt(ret_stats.var[0] + 1e-8),
                    -config.reward_clip,
                    config.reward_clip,
                )
            adv, target = compute_gae(
                scaled,
                traj.value,
                next_values,
                traj.terminated,
                traj.episode_done,
                config.gamma,
                config.gae_lambda,
            )
            batch = _Batch(traj.obs_in, traj.action, traj.logp, traj.value, adv, target)
            batch = jax.tree.map(
                lambda x: x.reshape((config.batch_size, *x.shape[2:])), batch
            )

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

                (params, opt_state), aux = jax.lax.scan(
                    minibatch, (params, opt_state), mbs
                )
                return (params, opt_state, key), aux

            (params, opt_state, _), aux = jax.lax.scan(
                epoch, (params, state.opt_state, k_epochs), None, config.update_epochs
            )
            if config.normalize_obs:
                stats = update_stats(stats, traj.obs)
            n_done = traj.episode_done.sum()
            metrics = {k: v.mean() for k, v in aux.items()}
            metrics.update(
                episode_return=(traj.episode_done * traj.episode_return).sum()
                / jnp.maximum(n_done, 1.0),
                episodes=n_done,
                reward=reward.mean(),
                true_reward=traj.true_reward.mean(),
                lr=learning_rate(config, state.update_step),
            )
            new_state = PPOState(
                params=params,
                opt_state=opt_state,
                env_state=env_state,
                obs_norm=stats,
                return_norm=ret_stats,
                discounted_return=disc_ret,
                key=key,
                update_step=state.update_step + 1,
            )
            return new_state, metrics

        return jax.lax.scan(update, ppo_state, None, config.num_updates)

    return init, train


# --------------------------------------------------------------------------- policies
def _as_policy_params(x: PPOState | PolicyParams) -> PolicyParams:
    if isinstance(x, PPOState):
        return x.policy_params
    if isinstance(x, PolicyParams):
        return x
    raise TypeError(f"expected a PPOState or PolicyParams, got {type(x).__name__}")


def make_policy(
    env_name: str, config: PPOConfig, deterministic: bool = True
) -> Callable[..., jax.Array]:
    """A pure policy ``policy(state_or_params, obs [..., d], key=None) -> actions``.

    Args:
      env_name: the environment the policy was trained on.
      config: its ``PPOConfig`` (network shape and observation normalisation).
      deterministic: greedy actions (argmax / Gaussian mean); else sampled, and
        ``key`` is required.

    Returns:
      ``policy``: observations ``[N, d]`` to actions ``[N]`` int32 (discrete) or
      ``[N, 1]`` float32 (Pendulum; unclipped, the env clips). Jittable.
    """
    network, base = _make_network(env_name, config)
    discrete = bool(base.discrete_actions)

    def policy(
        state_or_params: PPOState | PolicyParams,
        obs: jax.Array,
        key: PRNGKey | None = None,
    ) -> jax.Array:
        pp = _as_policy_params(state_or_params)
        pi, _ = network.apply(pp.params, normalize_obs(config, pp.obs_norm, obs))
        if deterministic:
            return _mode(discrete, pi)
        if key is None:
            raise ValueError("a stochastic policy needs a key")
        return _sample(discrete, key, pi)

    return policy


def as_numpy_policy(
    env_name: str,
    config: PPOConfig,
    state_or_params: PPOState | PolicyParams,
    deterministic: bool = True,
    seed: int = 0,
) -> Callable[[np.ndarray], np.ndarray]:
    """A host callable ``np [N, d] -> np actions`` for ``envs.gymnasium_adapter``.

    Compiled once per observation shape; a stochastic policy draws from its own key
    stream (seeded by ``seed``), split on the host at each call.
    """
    pp = jax.device_get(_as_policy_params(state_or_params))
    pp = jax.tree.map(jnp.asarray, pp)
    fn = jax.jit(make_policy(env_name, config, deterministic))
    key = [jax.random.key(seed)]

    def numpy_policy(obs: np.ndarray) -> np.ndarray:
        obs = jnp.asarray(np.asarray(obs, np.float32))
        if deterministic:
            return np.asarray(fn(pp, obs))
        key[0], sub = jax.random.split(key[0])
        return np.asarray(fn(pp, obs, sub))

    return numpy_policy


def rollout(
    env_name: str,
    config: PPOConfig,
    ppo_state: PPOState | PolicyParams,
    key: PRNGKey,
    num_envs: int,
    num_steps: int,
    deterministic: bool = False,
) -> Transition:
    """Runs the policy from fresh resets of ``num_envs`` auto-resetting envs.

    Pure and jittable with ``env_name``, ``config``, ``num_envs``, ``num_steps`` and
    ``deterministic`` static (e.g. ``jax.jit(partial(rollout, name, cfg,
    num_envs=64, num_steps=200))``); ``make_rollout`` does that binding.

    Args:
      env_name: environment name (gymnasium's time limit, random auto-reset).
      config: the policy's ``PPOConfig``.
      ppo_state: a ``PPOState`` or ``PolicyParams``.
      key: PRNG key (resets and action sampling).
      num_envs: parallel environments ``B``.
      num_steps: steps ``T``.
      deterministic: greedy actions.

    Returns:
      A ``Transition`` with ``[T, B, ...]`` fields.
    """
    pp = _as_policy_params(ppo_state)
    env = envs.make_training_env(env_name, num_envs)
    policy = make_policy(env_name, config, deterministic)
    k_reset, k_act = jax.random.split(key)

    def step(carry, k):  # one vectorised env step
        env_state = carry
        action = policy(pp, env_state.obs, k)
        nxt = env.step(env_state, action)
        trunc = nxt.info["truncation"]
        out = Transition(
            obs=env_state.obs,
            action=action,
            reward=nxt.reward,
            done=nxt.done * (1.0 - trunc),
            truncation=trunc,
            next_obs=nxt.info["final_obs"],
        )
        return nxt, out

    _, traj = jax.lax.scan(step, env.reset(k_reset), jax.random.split(k_act, num_steps))
    return traj


def make_rollout(
    env_name: str,
    config: PPOConfig,
    num_envs: int,
    num_steps: int,
    deterministic: bool = False,
) -> Callable[[PPOState | PolicyParams, PRNGKey], Transition]:
    """``rollout`` with its static arguments bound: ``fn(ppo_state, key)``."""

    def fn(ppo_state: PPOState | PolicyParams, key: PRNGKey) -> Transition:
        return rollout(
            env_name, config, ppo_state, key, num_envs, num_steps, deterministic
        )

    return fn


__all__ = [
    "ActorCritic",
    "PPOConfig",
    "PPOState",
    "PolicyParams",
    "RunningStats",
    "as_numpy_policy",
    "compute_gae",
    "default_config",
    "discounted_returns",
    "init_stats",
    "learning_rate",
    "make_optimizer",
    "make_policy",
    "make_ppo",
    "make_rollout",
    "normalize_obs",
    "orthogonal",
    "rollout",
    "update_stats",
]
