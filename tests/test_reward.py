"""Tests of jaxirl.reward: gradients, invariants, padding, the Linen wrapper."""

from __future__ import annotations

import chex
import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from jax.test_util import check_grads

from jaxirl.features import Standardiser, poly_dim
from jaxirl.reward import (
    PolyParams,
    RBFParams,
    RBFReward,
    features,
    pad_rbf,
    rbf_widths,
    reward,
)

K, D = 3, 2

# Jitted once per shape: eager op-by-op dispatch is slow on a shared CPU.
reward_jit = jax.jit(reward)
features_jit = jax.jit(features)


@jax.jit
def total_and_grads(p, s):
    """Sum of rewards and its gradients in params and states."""
    return jax.value_and_grad(lambda pp, ss: reward(pp, ss).sum(), argnums=(0, 1))(p, s)


def make_rbf(
    seed: int = 0, k: int = K, d: int = D, covariance: bool = True
) -> RBFParams:
    """Random RBF params with a non-trivial standardiser (default float dtype)."""
    rng = np.random.default_rng(seed)
    log_chol = 0.3 * rng.normal(size=(k, d, d)) if covariance else np.zeros((k, d, d))
    return RBFParams(
        centres=jnp.asarray(rng.normal(size=(k, d))),
        log_widths=jnp.asarray(rng.uniform(-0.3, 0.3, size=k)),
        log_chol=jnp.asarray(log_chol),
        weights=jnp.asarray(rng.normal(size=k)),
        bias=jnp.asarray(0.25),
        outside=jnp.asarray(-0.4),
        mask=jnp.ones(k),
        standardiser=Standardiser(
            mean=jnp.asarray(rng.normal(size=d)),
            std=jnp.asarray(rng.uniform(0.5, 2.0, size=d)),
        ),
    )


def make_poly(seed: int = 0, d: int = D) -> PolyParams:
    rng = np.random.default_rng(seed)
    return PolyParams(
        weights=jnp.asarray(rng.normal(size=poly_dim(d))),
        bias=jnp.asarray(-0.5),
        standardiser=Standardiser(
            mean=jnp.asarray(rng.normal(size=d)),
            std=jnp.asarray(rng.uniform(0.5, 2.0, size=d)),
        ),
    )


def _states(seed: int, n: int = 5, d: int = D) -> jax.Array:
    return jnp.asarray(np.random.default_rng(seed + 100).normal(size=(n, d)))


@pytest.mark.usefixtures("x64")
@pytest.mark.parametrize("covariance", [False, True], ids=["isotropic", "cov"])
@pytest.mark.parametrize(
    "name", ["centres", "log_widths", "log_chol", "weights", "outside", "states"]
)
def test_rbf_gradients_match_finite_differences(name: str, covariance: bool) -> None:
    params = make_rbf(covariance=covariance)
    states = _states(0)
    assert params.centres.dtype == jnp.float64
    if name == "states":
        check_grads(jax.jit(lambda s: reward(params, s)), (states,), order=1, eps=1e-6)
        return

    @jax.jit
    def f(v: jax.Array) -> jax.Array:
        return reward(params._replace(**{name: v}), states)

    check_grads(f, (getattr(params, name),), order=1, eps=1e-6)


@pytest.mark.usefixtures("x64")
@pytest.mark.parametrize("name", ["weights", "states"])
def test_poly_gradients_match_finite_differences(name: str) -> None:
    params = make_poly()
    states = _states(1)
    if name == "states":
        check_grads(jax.jit(lambda s: reward(params, s)), (states,), order=2, eps=1e-5)
    else:
        check_grads(
            jax.jit(lambda w: reward(params._replace(weights=w), states)),
            (params.weights,),
            order=1,
        )


@pytest.mark.usefixtures("x64")
def test_gradient_closed_forms() -> None:
    # One isotropic centre at the origin, sigma = 1, identity standardiser:
    # R(s) = w exp(-s^2/2) so dR/ds = -w s exp(-s^2/2),
    # dR/dlog_sigma = w s^2 exp(-s^2/2), dR/dw = exp(-s^2/2).
    params = RBFParams(
        centres=jnp.zeros((1, 1)),
        log_widths=jnp.zeros(1),
        log_chol=jnp.zeros((1, 1, 1)),
        weights=jnp.array([2.0]),
        bias=jnp.array(0.0),
        outside=jnp.array(0.0),
        mask=jnp.ones(1),
        standardiser=Standardiser(mean=jnp.zeros(1), std=jnp.ones(1)),
    )
    s = jnp.array([1.5])
    e = np.exp(-(1.5**2) / 2)
    g, g_s = jax.jit(jax.grad(reward, argnums=(0, 1)))(params, s)
    np.testing.assert_allclose(g_s, [-2 * 1.5 * e])
    np.testing.assert_allclose(g.log_widths, [2 * 1.5**2 * e])
    np.testing.assert_allclose(g.weights, [e])
    np.testing.assert_allclose(g.centres, [[2 * 1.5 * e]])
    assert float(g.bias) == 1.0
    np.testing.assert_allclose(g.outside, 1 - e)  # d/do of o (1 - max_k phi_k)


@pytest.mark.parametrize("log_width", [-1e3, -7.0, 7.0, 1e3])
@pytest.mark.parametrize("far", [1e4, 1e12, 1e30])
def test_reward_finite_with_extreme_widths_and_far_states(
    log_width: float, far: float
) -> None:
    params = make_rbf(seed=2)
    params = params._replace(log_widths=jnp.full(K, log_width, jnp.float32))
    states = jnp.asarray([[far, -far], [0.0, 0.0], [far, 0.0]], jnp.float32)

    val, (g_p, g_s) = total_and_grads(params, states)
    assert np.isfinite(val)
    for leaf in jax.tree.leaves((g_p, g_s)):
        assert np.all(np.isfinite(np.asarray(leaf)))


def test_bias_gradient_cancels_in_feature_matching_loss() -> None:
    params = make_rbf(seed=3)

    expert, policy = _states(1), _states(2)

    @jax.jit
    def loss(p: RBFParams) -> jax.Array:
        return reward(p, policy).mean() - reward(p, expert).mean()

    assert float(jax.grad(loss)(params).bias) == pytest.approx(0.0, abs=1e-6)


def test_shapes_and_features() -> None:
    params = make_rbf(seed=4)
    chex.assert_shape(jax.eval_shape(reward, params, jnp.zeros(D)), ())
    chex.assert_shape(jax.eval_shape(reward, params, jnp.zeros((2, 3, D))), (2, 3))
    chex.assert_shape(jax.eval_shape(features, params, jnp.zeros((2, 3, D))), (2, 3, K))
    chex.assert_shape(
        jax.eval_shape(features, make_poly(), jnp.zeros((4, D))), (4, poly_dim(D))
    )
    phi = features_jit(params, _states(0))
    np.testing.assert_allclose(
        reward_jit(params, _states(0)),
        phi @ params.weights + params.bias + params.outside * (1 - phi.max(-1)),
        rtol=1e-6, atol=1e-7,
    )
    # [d] and [..., d] agree with the flat batch.
    grid = _states(0).reshape(5, 1, D)
    np.testing.assert_allclose(
        reward_jit(params, grid)[:, 0], reward_jit(params, _states(0)), rtol=1e-6
    )
    np.testing.assert_allclose(
        reward_jit(params, _states(0)[0]), reward_jit(params, _states(0))[0], rtol=1e-6
    )


def test_dim_mismatch_raises() -> None:
    for params in (make_rbf(), make_poly()):
        with pytest.raises(ValueError, match="dimension mismatch"):
            reward(params, jnp.zeros((4, D + 1)))
        with pytest.raises(ValueError, match="dimension mismatch"):
            jax.jit(reward)(params, jnp.zeros(D + 1))
        with pytest.raises(ValueError):
            features(params, jnp.asarray(1.0))
    with pytest.raises(TypeError):
        reward({"weights": jnp.ones(3)}, jnp.zeros(D))  # type: ignore[arg-type]


@pytest.mark.parametrize("maker", [make_rbf, make_poly], ids=["rbf", "poly"])
def test_jit_equals_nojit_vmap_equals_loop(maker) -> None:
    params = maker(5)
    states = _states(5)
    eager = reward(params, states)  # no jit
    np.testing.assert_allclose(reward_jit(params, states), eager, rtol=1e-6)
    loop = jnp.stack([reward_jit(params, s) for s in states])
    vm = jax.jit(jax.vmap(reward, in_axes=(None, 0)))(params, states)
    np.testing.assert_allclose(vm, loop, rtol=1e-6)
    # vmap over a stack of params (a sweep) == loop over params.
    stack = [maker(s) for s in range(3)]
    stacked = jax.tree.map(lambda *xs: jnp.stack(xs), *stack)
    vp = jax.jit(jax.vmap(reward, in_axes=(0, None)))(stacked, states)
    np.testing.assert_allclose(
        vp, jnp.stack([reward_jit(p, states) for p in stack]), rtol=1e-5, atol=1e-6
    )


def test_no_retrace_for_new_values() -> None:
    @jax.jit
    @chex.assert_max_traces(n=1)
    def f(p: RBFParams, s: jax.Array) -> jax.Array:
        return reward(p, s)

    for seed in range(3):
        p = make_rbf(seed)
        f(jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), p), _states(seed))


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), extra=st.sampled_from([0, 2]), cov=st.booleans())
def test_padding_leaves_reward_unchanged(seed: int, extra: int, cov: bool) -> None:
    params = make_rbf(seed, covariance=cov)
    padded = pad_rbf(params, K + extra)
    chex.assert_shape(padded.centres, (K + extra, D))
    chex.assert_shape(padded.log_chol, (K + extra, D, D))
    np.testing.assert_array_equal(padded.mask[K:], 0.0)
    states = _states(seed)
    np.testing.assert_allclose(
        reward_jit(padded, states), reward_jit(params, states), rtol=1e-6, atol=1e-7
    )
    _, (g, _) = total_and_grads(padded, states)
    for leaf in (g.centres, g.log_widths, g.log_chol, g.weights):
        assert np.all(np.asarray(leaf)[K:] == 0.0)


def test_pad_rbf_rejects_small_k_max() -> None:
    with pytest.raises(ValueError, match="k_max"):
        pad_rbf(make_rbf(), K - 1)


def test_rbf_widths() -> None:
    params = pad_rbf(make_rbf(seed=6, covariance=False), K + 2)
    np.testing.assert_allclose(
        rbf_widths(params)[:K], np.exp(params.log_widths[:K]), rtol=1e-6
    )
    np.testing.assert_array_equal(rbf_widths(params)[K:], 0.0)
    # Elliptical: det(Sigma)^(1/2d) = exp(lw) * prod(diag L)^(1/d).
    cov = make_rbf(seed=6)
    diag = np.diagonal(np.asarray(cov.log_chol), axis1=1, axis2=2)
    np.testing.assert_allclose(
        rbf_widths(cov), np.exp(np.asarray(cov.log_widths) + diag.mean(1)), rtol=1e-5
    )


def test_linen_module_matches_reward_and_needs_no_rng() -> None:
    params = make_rbf(seed=7)
    states = _states(7)
    module, variables = RBFReward.from_params(params)
    np.testing.assert_allclose(
        module.apply(variables, states), reward(params, states), rtol=1e-6
    )
    # init without any RNG, from init_params; round trip to RBFParams.
    mod = RBFReward(k_max=K, dim=D, init_params=params)
    init_vars = mod.init({}, states)
    assert set(init_vars) == {"params", "constants"}
    chex.assert_trees_all_close(init_vars, variables)
    back = RBFReward.to_params(init_vars)
    chex.assert_trees_all_close(back, jax.tree.map(jnp.asarray, params))
    # default init (no init_params) is a zero reward.
    plain = RBFReward(k_max=K, dim=D)
    np.testing.assert_allclose(plain.apply(plain.init({}, states), states), 0.0)
    with pytest.raises(ValueError, match="shape"):
        RBFReward(k_max=K + 1, dim=D, init_params=params).init({}, states)


def test_linen_module_takes_isotropic_params() -> None:
    # init_rbf's params without the covariance method carry log_chol [K, 0, 0]: the
    # module sized by them (given, or inferred from init_params) computes the reward.
    from jaxirl.widths import init_rbf

    expert = np.asarray(_states(9, n=60))
    params = init_rbf(expert, 3, "cluster", seed=0)
    assert np.shape(params.log_chol) == (3, 0, 0)
    states = _states(10)
    for mod in (RBFReward(k_max=3, dim=D, init_params=params),
                RBFReward.from_params(params)[0].copy(init_params=params)):
        out = mod.apply(mod.init({}, states), states)
        np.testing.assert_allclose(out, reward(params, states), rtol=1e-6)
    with pytest.raises(ValueError, match="shape"):
        RBFReward(k_max=3, dim=D, init_params=params, covariance=True).init({}, states)


def test_linen_module_inside_bigger_model() -> None:
    p0 = make_rbf(seed=8)

    class Model(nn.Module):
        @nn.compact
        def __call__(self, s: jax.Array) -> jax.Array:
            r = RBFReward(k_max=K, dim=D, init_params=p0, name="reward")(s)
            return nn.Dense(1)(s)[..., 0] + r

    model = Model()
    s = _states(8)
    variables = jax.jit(model.init)(jax.random.key(0), s)
    out = jax.jit(model.apply)(variables, s)
    dense = variables["params"]["Dense_0"]
    np.testing.assert_allclose(
        out,
        s @ dense["kernel"][:, 0] + dense["bias"][0] + reward_jit(p0, s),
        rtol=1e-5,
        atol=1e-6,
    )

    def loss(p):
        return model.apply({"params": p, "constants": variables["constants"]}, s).sum()

    grads = jax.jit(jax.grad(loss))(variables["params"])
    assert set(grads["reward"]) == {"centres", "log_widths", "log_chol", "weights",
                                    "outside"}
    _, (expected, _) = total_and_grads(p0, s)
    chex.assert_trees_all_close(
        grads["reward"],
        {n: getattr(expected, n) for n in grads["reward"]},
        rtol=1e-5,
        atol=1e-6,
    )


@pytest.mark.parametrize("maker", [make_rbf, make_poly], ids=["rbf", "poly"])
def test_a_basis_is_applied_saved_and_loaded(maker, tmp_path) -> None:
    """A standardiser with a basis (``jaxirl.geometry``'s contrast) maps
    ``((x - mean) / std) @ basis``; gradients in the states match finite differences
    through it; the saved reward restores it (and one without a basis saves as
    before: no ``basis`` in its meta); the linen module carries it as a constant."""
    from jaxirl import checkpoint
    from jaxirl.features import standardise

    p = maker(seed=3)
    basis = jnp.asarray(np.random.default_rng(4).normal(size=(D, D)))
    q = p._replace(standardiser=p.standardiser._replace(basis=basis))
    s = _states(3)
    z = (s - p.standardiser.mean) / p.standardiser.std
    np.testing.assert_allclose(standardise(q.standardiser, s), z @ basis, rtol=1e-6)
    assert not np.allclose(reward(q, s), reward(p, s))
    check_grads(lambda x: reward(q, x), (s,), order=1, modes=["rev"], atol=5e-2,
                rtol=5e-2)
    (tmp_path / "b").mkdir()
    (tmp_path / "p").mkdir()
    checkpoint.save_reward(tmp_path / "b", q)
    np.testing.assert_allclose(checkpoint.load_reward(tmp_path / "b")(s), reward(q, s),
                               rtol=1e-5)
    checkpoint.save_reward(tmp_path / "p", p)
    assert "basis" not in (tmp_path / "p" / "reward.json").read_text()
    np.testing.assert_allclose(checkpoint.load_reward(tmp_path / "p")(s), reward(p, s),
                               rtol=1e-5)
    if maker is make_rbf:
        module, variables = RBFReward.from_params(q)
        assert "basis" in variables["constants"]
        np.testing.assert_allclose(module.apply(variables, s), reward(q, s), rtol=1e-6)


def test_a_reward_saved_before_the_basis_loads_and_saves_its_bytes(tmp_path) -> None:
    """A reward file written before ``Standardiser.basis``, ``RBFParams.outside`` and
    ``RBFParams.log_scales`` existed (a standardiser of two fields, no outside weight,
    no metric) restores (the outside weight 0, no metric), and saving the restored
    reward writes the same bytes; a learned outside weight is saved and restored."""
    from flax import serialization

    from jaxirl import checkpoint

    learned = make_rbf(seed=5)
    checkpoint.save_reward(tmp_path, learned)
    assert float(checkpoint.load_reward_params(tmp_path).outside) == pytest.approx(-0.4)
    p = learned._replace(outside=jnp.zeros_like(learned.outside))
    state = {f: np.asarray(getattr(p, f)) for f in p._fields
             if f not in ("standardiser", "outside", "log_scales")}
    state["standardiser"] = {"mean": np.asarray(p.standardiser.mean),
                             "std": np.asarray(p.standardiser.std)}
    old = serialization.msgpack_serialize(state, in_place=True)
    checkpoint.save_reward(tmp_path, p)  # the meta; then the old layout's bytes
    (tmp_path / checkpoint.REWARD_FILE).write_bytes(old)
    back = checkpoint.load_reward_params(tmp_path)
    assert back.standardiser.basis is None and float(back.outside) == 0.0
    assert back.log_scales.shape == (0,)
    s = _states(5)
    np.testing.assert_allclose(reward(back, s), reward(p, s), rtol=1e-6)
    assert checkpoint.to_bytes(back) == old
