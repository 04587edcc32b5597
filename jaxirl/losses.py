"""The feature-matching objective of the IRL loop (METHOD.md section 4).

With rollouts held fixed, one objective gives Algorithm 1's weight update and the
learned widths at once:

    L(theta) = E_rollouts[R_theta(s)] - E_expert[R_theta(s)] + penalties(theta)

with the reward family's penalties (``lambda ||w||^2``, and for learned kernel widths
``width_reg ||log sigma - log sigma_0||^2``).
Its gradient in ``w`` is ``mu_R - mu_E + 2 lambda w``, so gradient descent on L is
``w <- w + lr (mu_E - mu_R)``. Feature expectations are plain (undiscounted) means over
the states of the expert's episodes and of the policy's first episodes.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxirl.families.base import RewardFamily


def weighted_mean(x: jax.Array, weights: jax.Array) -> jax.Array:
    """Mean of ``x [..., F]`` over its leading axes with ``weights [...]``."""
    w = weights.reshape(weights.shape + (1,) * (x.ndim - weights.ndim))
    return (x * w).sum(tuple(range(weights.ndim))) / jnp.maximum(weights.sum(), 1.0)


def compute_feature_matching_loss(
    family: RewardFamily,
    params,
    init_params,
    hp,
    expert_obs: jax.Array,
    policy_obs: jax.Array,
    policy_weights: jax.Array,
) -> jax.Array:
    """``L(theta)`` above: the family's penalties added to the reward gap.

    Args:
      family: the reward family.
      params: its parameters (differentiated).
      init_params: their initial values (anchor of the penalties).
      hp: ``Hparams`` (``l2``, ``width_reg``, ... as the family reads them).
      expert_obs: ``[N, d]`` expert states.
      policy_obs: ``[T, B, d]`` rollout states (treated as data: stop-gradiented).
      policy_weights: ``[T, B]`` 0/1, which rollout states count.

    Returns:
      Scalar loss.
    """
    policy_obs = jax.lax.stop_gradient(policy_obs)
    r_policy = weighted_mean(
        family.reward(params, policy_obs)[..., None], policy_weights
    )[0]
    r_expert = family.reward(params, expert_obs).mean()
    loss = r_policy - r_expert
    for term in family.penalties(params, init_params, hp):
        loss = loss + term
    return loss


def feature_expectations(
    family: RewardFamily,
    params,
    expert_obs: jax.Array,
    policy_obs: jax.Array,
    policy_weights: jax.Array,
) -> tuple[jax.Array, jax.Array]:
    """``(mu_expert [F], mu_policy [F])`` (masked RBF slots zero)."""
    mu_e = family.features(params, expert_obs).mean(0)
    mu_p = weighted_mean(family.features(params, policy_obs), policy_weights)
    return mu_e, mu_p
