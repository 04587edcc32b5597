"""The feature-matching objective of the IRL loop (METHOD.md section 4).

With rollouts held fixed, one objective gives Algorithm 1's weight update and the
learned widths at once:

    L(theta) = E_rollouts[R_theta(s)] - E_expert[R_theta(s)] + lambda ||w||^2
               + width_reg ||log sigma - log sigma_0||^2

Its gradient in ``w`` is ``mu_R - mu_E + 2 lambda w``, so gradient descent on L is
``w <- w + lr (mu_E - mu_R)``. Feature expectations are plain (undiscounted) means over
the states of the expert's episodes and of the policy's first episodes.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxirl.reward import RBFParams, RewardParams, features, reward


def weighted_mean(x: jax.Array, weights: jax.Array) -> jax.Array:
    """Mean of ``x [..., F]`` over its leading axes with ``weights [...]``."""
    w = weights.reshape(weights.shape + (1,) * (x.ndim - weights.ndim))
    return (x * w).sum(tuple(range(weights.ndim))) / jnp.maximum(weights.sum(), 1.0)


def compute_feature_matching_loss(
    params: RewardParams,
    expert_obs: jax.Array,
    policy_obs: jax.Array,
    policy_weights: jax.Array,
    l2: jax.Array,
    width_reg: jax.Array,
    init_log_widths: jax.Array,
) -> jax.Array:
    """``L(theta)`` above.

    Args:
      params: reward parameters (RBF or polynomial).
      expert_obs: ``[N, d]`` expert states.
      policy_obs: ``[T, B, d]`` rollout states (treated as data: stop-gradiented).
      policy_weights: ``[T, B]`` 0/1, which rollout states count.
      l2: L2 coefficient on the weights.
      width_reg: pull of RBF log widths toward ``init_log_widths`` (ignored for poly).
      init_log_widths: ``[K_max]`` initial log widths (unused for poly).

    Returns:
      Scalar loss.
    """
    policy_obs = jax.lax.stop_gradient(policy_obs)
    r_policy = weighted_mean(reward(params, policy_obs)[..., None], policy_weights)[0]
    r_expert = reward(params, expert_obs).mean()
    loss = r_policy - r_expert + l2 * jnp.sum(params.weights**2)
    if isinstance(params, RBFParams):
        dev = (params.log_widths - init_log_widths) * params.mask
        loss = loss + width_reg * jnp.sum(dev**2)
    return loss


def feature_expectations(
    params: RewardParams,
    expert_obs: jax.Array,
    policy_obs: jax.Array,
    policy_weights: jax.Array,
) -> tuple[jax.Array, jax.Array]:
    """``(mu_expert [F], mu_policy [F])``, masked RBF slots zero."""
    mu_e = features(params, expert_obs).mean(0)
    mu_p = weighted_mean(features(params, policy_obs), policy_weights)
    return mu_e, mu_p
