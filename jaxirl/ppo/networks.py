"""The actor-critic network, its action distributions and the pure policy.

Actions are discrete (categorical over logits) or continuous (Gaussian with a
state-independent log-std, no tanh squashing; the environment clips the action).
Initialisation is orthogonal as in PureJaxRL, computed without LAPACK (``orthogonal``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env

import envs
from envs.spec import EnvSpec, is_discrete
from jaxirl.ppo.config import PPOConfig
from jaxirl.ppo.state import PolicyParams, PPOState
from jaxirl.ppo.stats import normalize_obs
from jaxirl.types import PRNGKey


_LOG_2PI = float(np.log(2.0 * np.pi))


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

        def mlp(x, prefix, out_size, out_scale):  # hidden layers, then the head
            for i, h in enumerate(self.hidden_sizes):
                dense = nn.Dense(
                    h, kernel_init=hidden, bias_init=zeros, name=f"{prefix}_{i}"
                )
                x = act(dense(x))
            return nn.Dense(
                out_size,
                kernel_init=orthogonal(out_scale),
                bias_init=zeros,
                name=f"{prefix}_out",
            )(x)

        head = mlp(obs, "actor", self.action_size, 0.01)
        value = mlp(obs, "critic", 1, 1.0)[..., 0]
        if self.discrete:
            return head, value
        log_std = self.param(
            "log_std", nn.initializers.constant(self.init_log_std), (self.action_size,)
        )
        return (head, log_std), value


def make_network(env: str | EnvSpec, config: PPOConfig) -> tuple[ActorCritic, Env]:
    """The ``ActorCritic`` for ``env`` and the bare environment it was sized from."""
    base = envs.make(env)
    net = ActorCritic(
        action_size=base.action_size,
        discrete=is_discrete(base),
        hidden_sizes=config.hidden_sizes,
        activation=config.activation,
        init_log_std=config.init_log_std,
    )
    return net, base


# --------------------------------------------------------------------------- actions
# ``pi`` is the network's policy head: logits (discrete) or ``(mean, log_std)``.
def _sample(discrete: bool, key: PRNGKey, pi) -> jax.Array:
    if discrete:
        return jax.random.categorical(key, pi).astype(jnp.int32)
    mean, log_std = pi
    return mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape, mean.dtype)


def _mode(discrete: bool, pi) -> jax.Array:
    if discrete:
        return jnp.argmax(pi, axis=-1).astype(jnp.int32)
    return pi[0]


def log_prob(discrete: bool, pi, action: jax.Array) -> jax.Array:
    """Log-probability of ``action`` under the policy's distribution ``pi``.

    Args:
      discrete: whether ``pi`` is categorical logits ``[..., A]`` (actions ``[...]``
        int) or a diagonal Gaussian ``(mean [..., A], log_std [A])`` (actions
        ``[..., A]``, unclipped).
      pi: the actor's output.
      action: the action taken.

    Returns:
      ``[...]`` log-probabilities.
    """
    if discrete:
        logp = jax.nn.log_softmax(pi)
        return jnp.take_along_axis(logp, action[..., None], axis=-1)[..., 0]
    mean, log_std = pi
    z = (action - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z**2 - log_std - 0.5 * _LOG_2PI, axis=-1)


def entropy(discrete: bool, pi) -> jax.Array:
    """``[...]`` entropy of the policy's distribution ``pi`` (as in ``log_prob``)."""
    if discrete:
        logp = jax.nn.log_softmax(pi)
        return -jnp.sum(jnp.exp(logp) * logp, axis=-1)
    mean, log_std = pi
    ent = jnp.sum(log_std + 0.5 + 0.5 * _LOG_2PI)
    return jnp.broadcast_to(ent, mean.shape[:-1])


# --------------------------------------------------------------------------- policies
def as_policy_params(x: PPOState | PolicyParams) -> PolicyParams:
    """``x`` itself if ``PolicyParams``, else ``x.policy_params`` (a ``PPOState``)."""
    if isinstance(x, PolicyParams):
        return x
    pp = getattr(x, "policy_params", None)
    if isinstance(pp, PolicyParams):
        return pp
    raise TypeError(f"expected a PPOState or PolicyParams, got {type(x).__name__}")


def _act(
    apply_fn: Callable,
    config: PPOConfig,
    discrete: bool,
    deterministic: bool,
    pp: PolicyParams,
    obs: jax.Array,
    key: PRNGKey | None,
) -> tuple[jax.Array, Any, jax.Array, jax.Array]:
    """``(obs_in, pi, value, action)`` of the policy ``pp`` at raw ``obs [..., d]``.

    ``obs_in`` is the network input, ``pi`` the policy head, ``value [...]`` the
    critic's estimate; ``action`` is greedy if ``deterministic``, else drawn with
    ``key``.
    """
    obs_in = normalize_obs(config, pp.obs_norm, obs)
    pi, value = apply_fn(pp.params, obs_in)
    action = _mode(discrete, pi) if deterministic else _sample(discrete, key, pi)
    return obs_in, pi, value, action


def make_policy(
    env: str | EnvSpec, config: PPOConfig, deterministic: bool = True
) -> Callable[..., jax.Array]:
    """A pure policy ``policy(state_or_params, obs [..., d], key=None) -> actions``.

    Args:
      env: the environment the policy was trained on (a name or an ``EnvSpec``).
      config: its ``PPOConfig`` (network shape and observation normalisation).
      deterministic: greedy actions (argmax / Gaussian mean); else sampled, and
        ``key`` is required.

    Returns:
      ``policy``: ``state_or_params`` is a ``PPOState`` or ``PolicyParams``;
      observations ``[N, d]`` to actions ``[N]`` int32 (discrete) or ``[N, a]``
      float32 (continuous, clipped to the spec's ``action_bounds``, as the training
      env clips them). Jittable.
    """
    network, base = make_network(env, config)
    discrete = is_discrete(base)
    low, high = envs.get_spec(env).action_bounds

    def policy(
        state_or_params: PPOState | PolicyParams,
        obs: jax.Array,
        key: PRNGKey | None = None,
    ) -> jax.Array:
        if key is None and not deterministic:
            raise ValueError("a stochastic policy needs a key")
        pp = as_policy_params(state_or_params)
        action = _act(network.apply, config, discrete, deterministic, pp, obs, key)[-1]
        return action if discrete else jnp.clip(action, low, high)

    return policy
