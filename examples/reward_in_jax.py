"""Use a jaxirl reward inside other JAX computations.

Shows, on synthetic Pendulum-like states ``[cos th, sin th, thdot]``:

1. host initialisation (KMeans centres, cluster widths) with ``init_rbf_info``;
2. ``jax.grad`` of the reward w.r.t. states and w.r.t. every parameter;
3. the same under ``jax.jit`` and ``jax.vmap`` (batch of states, and a sweep
   over a stack of parameters with different K via the mask);
4. the Linen ``RBFReward`` module inside a small Flax model, trained one step
   with optax.

Run from the repository root: ``python examples/reward_in_jax.py`` with jaxirl
installed, or ``PYTHONPATH=. python examples/reward_in_jax.py`` (a few seconds on
CPU).
"""

from __future__ import annotations

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxirl.reward import RBFParams, RBFReward, features, rbf_widths, reward
from jaxirl.widths import init_poly, init_rbf_info


def pendulum_like_states(n: int, seed: int) -> np.ndarray:
    """``[n, 3]`` states on the cylinder ``[cos th, sin th, thdot]``."""
    rng = np.random.default_rng(seed)
    th = rng.normal(0.0, 0.6, n)
    thdot = rng.normal(0.0, 2.0, n)
    return np.stack([np.cos(th), np.sin(th), thdot], axis=1)


def main() -> None:
    expert = pendulum_like_states(500, seed=0)
    policy = pendulum_like_states(500, seed=1) + np.array([0.0, 0.0, 1.0])

    # 1. Host-side init: K=3 centres padded to K_max=5, cluster widths.
    info = init_rbf_info(expert, 3, "cluster", seed=0, k_max=5)
    params = info.params._replace(weights=jnp.array([1.0, -0.5, 0.25, 0.0, 0.0]))
    print("cluster sizes", info.n_members, "widths", np.round(rbf_widths(params), 3))

    # 2. Gradients w.r.t. a state and w.r.t. params (a pytree like params).
    s0 = jnp.asarray(expert[0])
    value_and_dstate = jax.jit(jax.value_and_grad(reward, argnums=1))
    r0, dr_ds = value_and_dstate(params, s0)
    print("R(s0) =", float(r0), " dR/ds(s0) =", dr_ds)

    def feature_matching_loss(p: RBFParams) -> jax.Array:
        """E_policy[R] - E_expert[R]: its weight gradient is mu_policy - mu_expert."""
        return reward(p, policy).mean() - reward(p, expert).mean()

    g = jax.jit(jax.grad(feature_matching_loss))(params)
    phi = jax.jit(features)
    mu_gap = phi(params, policy).mean(0) - phi(params, expert).mean(0)
    assert np.allclose(g.weights, mu_gap, atol=1e-5)
    print("grad log_widths", g.log_widths, "grad bias (always 0)", float(g.bias))

    # 3. jit + vmap: per-state gradients of a batch, and a sweep over K.
    per_state = jax.jit(jax.vmap(jax.grad(reward, argnums=1), in_axes=(None, 0)))
    print("per-state grads", per_state(params, jnp.asarray(expert[:4])).shape)
    sweep = [
        params._replace(mask=jnp.array([1.0] * k + [0.0] * (5 - k))) for k in (2, 3)
    ]
    stacked = jax.tree.map(lambda *xs: jnp.stack(xs), *sweep)
    swept = jax.jit(jax.vmap(reward, in_axes=(0, None)))(stacked, jnp.asarray(expert))
    print("sweep over K in (2, 3): mean reward", swept.mean(axis=1))

    # The polynomial baseline goes through the same function.
    poly = init_poly(expert)
    poly = poly._replace(weights=jnp.ones_like(poly.weights))
    print("poly reward", jax.jit(reward)(poly, jnp.asarray(expert[:3])))

    # 4. RBFReward inside a bigger Flax model: reward + learned shaping term.
    class ShapedReward(nn.Module):
        p0: RBFParams

        @nn.compact
        def __call__(self, s: jax.Array) -> jax.Array:
            k_max, d = self.p0.centres.shape
            r = RBFReward(k_max=k_max, dim=d, init_params=self.p0, name="rbf")(s)
            shaping = nn.Dense(1)(nn.tanh(nn.Dense(8)(s)))[..., 0]
            return r + 0.1 * shaping

    model = ShapedReward(params)
    variables = jax.jit(model.init)(jax.random.key(0), jnp.asarray(expert[:2]))
    constants = variables["constants"]  # mask, bias, standardiser: not trained
    opt = optax.adam(1e-2)
    train_params = variables["params"]
    opt_state = opt.init(train_params)

    @jax.jit
    def step(tp, st):
        def loss(p):
            def r(x):
                return model.apply({"params": p, "constants": constants}, x)

            l2 = 1e-3 * jnp.sum(p["rbf"]["weights"] ** 2)
            return r(policy).mean() - r(expert).mean() + l2

        val, grads = jax.value_and_grad(loss)(tp)
        updates, st = opt.update(grads, st, tp)
        return optax.apply_updates(tp, updates), st, val

    for i in range(3):
        train_params, opt_state, val = step(train_params, opt_state)
        print(f"flax step {i}: loss {float(val):.4f}")
    learned = RBFReward.to_params(
        {"params": train_params["rbf"], "constants": constants["rbf"]}
    )
    print("learned RBF weights", np.round(learned.weights, 3))


if __name__ == "__main__":
    main()
