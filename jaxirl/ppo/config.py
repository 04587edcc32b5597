"""PPO settings: ``PPOConfig``, per-environment defaults and the optimiser."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import optax

import envs
from jaxirl import task_settings
from envs.spec import EnvSpec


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
      obs_shift: with ``obs_scale``, a fixed standardisation of the network's input,
        ``(obs - obs_shift) / obs_scale`` (clipped to ``obs_clip``), instead of
        running statistics (``normalize_obs``): one float a coordinate (the harness's runs take the
        demonstrations' mean and spread, ``jaxirl.task_settings``).
      obs_scale: its scale, one positive float a coordinate.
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
    obs_shift: tuple[float, ...] | None = None
    obs_scale: tuple[float, ...] | None = None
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
        if (self.obs_shift is None) != (self.obs_scale is None):
            raise ValueError("PPOConfig.obs_shift and obs_scale go together")
        if self.obs_scale is not None and self.normalize_obs:
            raise ValueError("PPOConfig: a fixed standardisation (obs_scale) or "
                             "running statistics (normalize_obs), not both")
        for name in ("obs_shift", "obs_scale"):
            if getattr(self, name) is not None:
                object.__setattr__(
                    self, name, tuple(float(v) for v in getattr(self, name)))
        if self.obs_scale is not None and (
                len(self.obs_scale) != len(self.obs_shift)
                or min(self.obs_scale) <= 0):
            raise ValueError("PPOConfig.obs_scale needs one positive float for each "
                             "of obs_shift's")

    @property
    def batch_size(self) -> int:
        """Transitions per update, ``num_envs * num_steps``."""
        return self.num_envs * self.num_steps

    @property
    def total_steps(self) -> int:
        """Environment steps per ``train`` call."""
        return self.batch_size * self.num_updates


def default_config(env: str | EnvSpec, *, warm_start: bool = False, **overrides
                   ) -> PPOConfig:
    """PPO settings on ``env``: the PPO demonstrator's, or an IRL epoch's.

    ``PPOConfig()`` with the environment's demonstrator recipe (``EnvSpec.expert_ppo``;
    the spec's module says how it was tuned and what it reaches): one ``train`` call
    trains an expert. With ``warm_start``, the settings of one epoch of repeated
    warm-started calls on a learned reward (the IRL loop's, a fresh policy's),
    derived from the task (``jaxirl.task_settings``: its PPO fields and updates per
    epoch; the rate decays over the most epochs' updates); a run adds the
    demonstrations' standardisation of the input (``jaxirl.pipeline``).

    Args:
      env: a registered name (``envs.env_names()``) or an ``EnvSpec``.
      warm_start: an IRL epoch's settings instead of the demonstrator's.
      **overrides: ``PPOConfig`` fields to replace.

    Returns:
      A ``PPOConfig``.

    Raises:
      ValueError: ``env`` is not a registered name.
    """
    spec = envs.get_spec(env)
    if warm_start:
        derived = task_settings.derive(spec)
        fields = {**derived.ppo, "num_updates": derived.ppo_updates}
    else:
        fields = dict(spec.expert_ppo)
    return dataclasses.replace(PPOConfig(), **{**fields, **overrides})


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
