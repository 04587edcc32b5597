"""The feature-matching objective of the IRL loop (docs/method.md, "The IRL loop").

With rollouts held fixed, one objective gives Algorithm 1's weight update and the
learned widths at once:

    L(theta) = E_rollouts[R_theta(s)] - E_expert[R_theta(s)] + penalties(theta)

with the reward family's penalties (``lambda ||w||^2``, and for learned kernel widths
``width_reg ||log sigma - log sigma_0||^2``).
Its gradient in ``w`` is ``mu_R - mu_E + 2 lambda w``, so gradient descent on L is
``w <- w + lr (mu_E - mu_R)``. Feature expectations are plain (undiscounted) means over
the states of the expert's episodes and of the policy's first episodes.

Episodes that *terminate* (a pole that falls, a car that reaches its goal) are shorter
than the horizon ``H`` of the comparison (the IRL rollout's length). With
``Hparams.absorbing`` a terminated episode enters an absorbing state of reward 0 for
the rest of ``H`` (DAC, Kostrikov et al. 2019, "Discriminator-Actor-Critic"), with
``live`` each side's fraction of its ``H``-step horizon spent alive
(``live_fraction``). The loss compares the two sides' state distributions and, apart
from them, how long each lives:

    L = E_rollouts[R] - E_expert[R] + (live_R - live_E) * b

with ``b`` the reward's constant (``RewardFamily.offset``). The state weights move by
``mu_E - mu_R``, means over each side's live states, whatever the live fractions; the
constant by ``live_E - live_R``: it rises when the policy dies sooner than the expert
(surviving pays) and falls when the expert ends its episodes sooner (reaching the goal
pays). Weighting each side's mean by its live fraction instead (the occupancy over the
whole horizon) shrinks the expert's features where its episodes are short: on a task
that ends at the goal every state weight then turned negative, and the best place
under the reward was away from every expert state. Without terminations ``live`` is
exactly 1 and the term is 0.

With ``StaticConfig.hold_ends`` (the default where episodes terminate; seals'
``AbsorbAfterDoneWrapper``) a terminated episode instead holds its last state for the
rest of ``H``: each side's means count that state once a step left (``weights`` on
it), the constant learns nothing (both sides spend all ``H`` steps somewhere), and the
policy is paid the reward of that state every step after (its terminal value in PPO,
``jaxirl.ppo``). On a task that ends at the goal the expert's means then sit mostly at
the goal, where its episodes end, rather than on the way there; on one that ends in
failure the policy's sit where it failed.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxirl.families.base import RewardFamily


def weighted_mean(x: jax.Array, weights: jax.Array) -> jax.Array:
    """Mean of ``x [..., F]`` over its leading axes with ``weights [...]``."""
    w = weights.reshape(weights.shape + (1,) * (x.ndim - weights.ndim))
    return (x * w).sum(tuple(range(weights.ndim))) / jnp.maximum(weights.sum(), 1.0)


def _mean(x: jax.Array, weights: jax.Array | None) -> jax.Array:
    """``x [N, F]``'s mean over its rows, weighted where ``weights`` is given."""
    return x.mean(0) if weights is None else weighted_mean(x, weights)


def live_fraction(lengths: jax.Array, terminated: jax.Array, horizon) -> jax.Array:
    """``[]`` fraction of ``E`` episodes' ``horizon`` steps spent in live states.

    An episode of ``lengths[i]`` states that terminated is absorbed for the
    ``horizon - lengths[i]`` steps left (none if it is longer); one that did not
    (truncated, or cut by the end of the recording) counts its own length only.
    Exactly 1 when nothing terminated before the horizon.

    Args:
      lengths: ``[E]`` live states per episode.
      terminated: ``[E]`` 0/1, the episode ended by termination.
      horizon: the comparison's horizon ``H``.
    """
    lengths = jnp.asarray(lengths, jnp.float32)
    absorbed = jnp.asarray(terminated, jnp.float32) * jnp.maximum(horizon - lengths, 0.0)
    live = lengths.sum()
    return live / jnp.maximum(live + absorbed.sum(), 1.0)


def compute_feature_matching_loss(
    family: RewardFamily,
    params,
    init_params,
    hp,
    expert_obs: jax.Array,
    policy_obs: jax.Array,
    policy_weights: jax.Array,
    expert_live: jax.Array = 1.0,
    policy_live: jax.Array = 1.0,
    expert_weights: jax.Array | None = None,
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
      expert_live, policy_live: ``[]`` each side's ``live_fraction`` (1: no absorbing
        states).
      expert_weights: ``[N]`` what each expert state counts (None: 1 each).

    Returns:
      Scalar loss.
    """
    policy_obs = jax.lax.stop_gradient(policy_obs)
    r_policy = weighted_mean(
        family.reward(params, policy_obs)[..., None], policy_weights
    )[0]
    r_expert = family.reward(params, expert_obs)
    r_expert = (r_expert.mean() if expert_weights is None
                else weighted_mean(r_expert[..., None], expert_weights)[0])
    # each side's state distribution, and apart from it how long each side lives
    loss = (r_policy - r_expert
            + (policy_live - expert_live) * family.offset(params))
    for term in family.penalties(params, init_params, hp):
        loss = loss + term
    return loss


def feature_expectations(
    family: RewardFamily,
    params,
    expert_obs: jax.Array,
    policy_obs: jax.Array,
    policy_weights: jax.Array,
    expert_weights: jax.Array | None = None,
) -> tuple[jax.Array, jax.Array]:
    """``(mu_expert [F], mu_policy [F])`` (masked RBF slots zero; ``expert_weights``
    ``[N]`` what each expert state counts, None: 1 each)."""
    mu_e = _mean(family.features(params, expert_obs), expert_weights)
    mu_p = weighted_mean(family.features(params, policy_obs), policy_weights)
    return mu_e, mu_p
