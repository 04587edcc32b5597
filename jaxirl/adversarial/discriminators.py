"""GAIL's and AIRL's discriminators as values, and the expert's transitions.

A ``Discriminator`` is what makes an adversarial method one method and not the other:
how its parameters start, its logit on a batch of transitions, its penalty, how the
policy's reward follows from the logit. ``GAIL`` and ``AIRL`` are the two values;
``jaxirl.adversarial.make_adversarial`` builds one epoch step for either (see the
package's docstring for the maths and the absorbing state).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxirl.families import mlp
from jaxirl.features import Standardiser, fit_standardiser, standardise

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
    # [..., 1] bias minus [...] absorbing logits: one per row of stacked params too
    bias = layers[head]["bias"] - params.absorbing[..., None]
    layers[head] = dict(layers[head], bias=bias)
    return params.g._replace(net={"params": layers})


class Batch(NamedTuple):
    """Flat transitions the discriminator sees (``[M, ...]``)."""

    obs: jax.Array
    actions: jax.Array
    next_obs: jax.Array
    terminated: jax.Array
    logp: jax.Array  # log pi(a|s) under the collecting policy (AIRL)


def _standardiser(x) -> Standardiser:
    """The float32 ``Standardiser`` of host rows ``x [N, F]``."""
    std = fit_standardiser(np.asarray(x))
    return Standardiser(jnp.asarray(std.mean, jnp.float32),
                        jnp.asarray(std.std, jnp.float32))


class Discriminator(NamedTuple):
    """One adversarial method's discriminator, as pure functions.

    Attributes:
      name: the method's name (``"gail"``, ``"airl"``).
      init_params: ``(key, expert, hidden_sizes, discrete, n_actions) -> params``
        (host statistics, Linen init).
      logits: ``(params, batch, discrete, gamma) -> [M]`` the logit of ``D``.
      penalty: ``(params, expert_batch, policy_batch, alpha, target, discrete) -> []``
        added to the cross entropy with the weight ``hparams.grad_penalty``.
      policy_reward: ``(logit, gail_reward) -> reward``, the reward PPO optimises.
      uses_logp: whether ``logits`` read ``log pi(a|s)`` of the expert's actions.
      grad_penalty: the penalty's default weight.
    """

    name: str
    init_params: Callable[..., Any]
    logits: Callable[..., jax.Array]
    penalty: Callable[..., jax.Array]
    policy_reward: Callable[[jax.Array, str], jax.Array]
    uses_logp: bool
    grad_penalty: float


# GAIL's policy rewards of the logit: ``-log(1 - D)`` (the original's) and the logit.
GAIL_REWARDS = {"softplus": jax.nn.softplus, "logit": lambda lg: lg}


def _gail_init(key, expert, hidden_sizes, discrete, n_actions) -> GAILParams:
    std = _standardiser(expert.obs)
    if discrete:
        act = Standardiser(jnp.zeros((n_actions,)), jnp.ones((n_actions,)))
    else:
        act = _standardiser(np.asarray(expert.actions).reshape(len(expert.obs), -1))
    n_act = n_actions if discrete else act.mean.shape[-1]
    k1, _ = jax.random.split(key)
    net = mlp.init_mlp(k1, std.mean.shape[-1] + n_act, hidden_sizes)
    return GAILParams(net, std, act, jnp.zeros((), jnp.float32))


def _gail_logits(params, b: Batch, discrete, gamma) -> jax.Array:
    x = gail_inputs(params, b.obs, b.actions, discrete)
    return gail_logits_of_inputs(params, x)


def _gail_penalty(params, e: Batch, p: Batch, alpha, target, discrete) -> jax.Array:
    xe = gail_inputs(params, e.obs, e.actions, discrete)
    xp = gail_inputs(params, p.obs, p.actions, discrete)
    d_of_x = lambda x: jax.nn.sigmoid(gail_logits_of_inputs(params, x))  # noqa: E731
    return gradient_penalty(d_of_x, xe, xp, alpha, target)


def _airl_init(key, expert, hidden_sizes, discrete, n_actions) -> AIRLParams:
    std = _standardiser(expert.obs)
    k1, k2 = jax.random.split(key)
    return AIRLParams(
        g=mlp.init_params(k1, std, hidden_sizes),
        h=mlp.init_mlp(k2, std.mean.shape[-1], hidden_sizes),
        absorbing=jnp.zeros((), jnp.float32),
    )


def _airl_logits(params, b: Batch, discrete, gamma) -> jax.Array:
    g_s, h_s, h_next = airl_terms(params, b.obs, b.next_obs)
    return airl_logits(g_s, h_s, h_next, b.terminated, b.logp, gamma)


GAIL = Discriminator(
    name="gail", init_params=_gail_init, logits=_gail_logits, penalty=_gail_penalty,
    policy_reward=lambda lg, form: GAIL_REWARDS[form](lg), uses_logp=False,
    grad_penalty=1.0,
)
AIRL = Discriminator(
    name="airl", init_params=_airl_init, logits=_airl_logits,
    penalty=lambda *_: jnp.zeros(()), policy_reward=lambda lg, form: lg,
    uses_logp=True, grad_penalty=0.0,
)
DISCRIMINATORS = {d.name: d for d in (GAIL, AIRL)}
