"""A reward family of your own: ``R(s) = w . tanh(A s + c) + b``, one value.

    python docs/examples/custom_family.py   # seconds on a CPU

The IRL step, the losses and the epoch loop read a family only through its
``RewardFamily`` value, so this file is all a new family needs. Here its one reward
update runs on fixed states (as the IRL step does after each epoch's rollout), and
``make_irl`` builds the unchanged step for it.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

import jaxirl
from jaxirl import irl
from jaxirl.families import RewardFamily, register_family


class TanhParams(NamedTuple):
    """The family's parameter pytree."""

    proj: jax.Array  # [F, d], a "shape" parameter: Adam moves it when widths learn
    offset: jax.Array  # [F], never moves
    weights: jax.Array  # [F], Algorithm 1's weights
    bias: jax.Array  # [], the reward's constant


def tanh_features(p: TanhParams, states: jax.Array) -> jax.Array:
    """``[..., F]`` features of raw states ``[..., d]``."""
    return jnp.tanh(jnp.asarray(states) @ p.proj.T + p.offset)


TANH = register_family(RewardFamily(  # registered: jaxirl.reward and load_reward know it
    name="tanh",
    params_type=TanhParams,
    reward=lambda p, s: tanh_features(p, s) @ p.weights + p.bias,
    features=tanh_features,
    labels=lambda p: TanhParams("shape", "frozen", "weights", "frozen"),
    mask_grads=lambda g, hp: g._replace(proj=g.proj * hp.width_mask),
    penalties=lambda p, p0, hp: (hp.width_reg * jnp.sum((p.proj - p0.proj) ** 2),),
    project=lambda p, p0, hp: p._replace(proj=jnp.clip(p.proj, -10.0, 10.0)),
    report=lambda p: {"proj_norm": jnp.linalg.norm(p.proj)},
    meta=lambda p: {"features": int(p.weights.shape[0]), "dim": int(p.proj.shape[1])},
    template=lambda m: TanhParams(jnp.zeros((m["features"], m["dim"])),
                                  jnp.zeros(m["features"]), jnp.zeros(m["features"]),
                                  jnp.zeros(())),
))

rng = np.random.default_rng(0)
expert = jnp.asarray(rng.normal(size=(500, 4)), jnp.float32)  # [N, d] "expert" states
policy = expert.reshape(25, 20, 4) + 0.5  # [T, B, d] "rollout" states, shifted
weights = jnp.ones((25, 20))  # [T, B]: every rollout state counts
p0 = TanhParams(jnp.asarray(rng.normal(size=(6, 4)), jnp.float32), jnp.zeros(6),
                jnp.zeros(6), jnp.zeros(()))
hp = jaxirl.make_hparams(lr=0.5, learn_widths=True)

# One optax step on the feature-matching loss: with w = 0 the weights move by exactly
# lr * (mu_E - mu_R), Algorithm 1 on these features.
opt_state = irl.make_optimizer(TANH, p0, hp).init(p0)
p1, opt_state, loss = jax.jit(irl.update_reward, static_argnums=0)(
    TANH, p0, opt_state, p0, hp, expert, policy, weights)
mu_e = tanh_features(p0, expert).mean(0)
mu_r = tanh_features(p0, policy).mean((0, 1))
assert np.allclose(p1.weights, 0.5 * (mu_e - mu_r), atol=1e-5)
print("weights after one step:", np.round(p1.weights, 3))
print("reward of two states:", jaxirl.reward(p1, expert[:2]))  # dispatches on TanhParams

# The unchanged IRL step for this family (compiled when first called, as RBF's is).
cfg = jaxirl.StaticConfig(env_name="CartPole-v1",
                          ppo=jaxirl.default_config("CartPole-v1", warm_start=True))
step = jaxirl.make_irl(cfg, TANH).step
