"""Tests of jaxirl.features: closed forms, invariants, finiteness."""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from jaxirl.features import (
    STD_FLOOR,
    Standardiser,
    chol_factor,
    fit_standardiser,
    poly_dim,
    poly_features,
    poly_features_batch,
    poly_terms,
    rbf_features,
    rbf_features_batch,
    standardise,
)

K, D = 4, 3
_SETTINGS = settings(max_examples=25, deadline=None)
_rbf_jit = jax.jit(rbf_features)


def _floats(lo: float, hi: float, shape: tuple[int, ...]) -> st.SearchStrategy:
    return hnp.arrays(
        np.float32,
        shape,
        elements=st.floats(lo, hi, allow_nan=False, width=32),
    )


def _params(rng: np.random.Generator, k: int = K, d: int = D) -> tuple:
    centres = rng.normal(size=(k, d)).astype(np.float32)
    log_widths = rng.uniform(-0.5, 0.5, size=k).astype(np.float32)
    log_chol = (0.3 * rng.normal(size=(k, d, d))).astype(np.float32)
    mask = np.ones(k, np.float32)
    return centres, log_widths, log_chol, mask


def test_isotropic_closed_form() -> None:
    rng = np.random.default_rng(0)
    centres, log_widths, _, mask = _params(rng)
    z = rng.normal(size=D).astype(np.float32)
    phi = rbf_features(z, centres, log_widths, np.zeros((K, D, D)), mask)
    sigma = np.exp(log_widths)
    expected = np.exp(-np.sum((z - centres) ** 2, axis=1) / (2 * sigma**2))
    chex.assert_shape(phi, (K,))
    np.testing.assert_allclose(phi, expected, rtol=1e-5, atol=1e-7)


def test_covariance_closed_form() -> None:
    rng = np.random.default_rng(1)
    centres, log_widths, log_chol, mask = _params(rng)
    z = rng.normal(size=D).astype(np.float32)
    phi = rbf_features(z, centres, log_widths, log_chol, mask)
    chol = np.asarray(chol_factor(jnp.asarray(log_chol)), dtype=np.float64)
    expected = []
    for i in range(K):
        # Sigma_i = exp(2 lw_i) L_i L_i^T (module docstring).
        sigma = np.exp(2 * log_widths[i]) * chol[i] @ chol[i].T
        diff = z - centres[i]
        expected.append(np.exp(-0.5 * diff @ np.linalg.solve(sigma, diff)))
    np.testing.assert_allclose(phi, np.array(expected), rtol=1e-4, atol=1e-6)


def test_chol_factor_structure() -> None:
    log_chol = jnp.array([[0.5, 9.0], [2.0, -1.0]])
    chol = chol_factor(log_chol)
    np.testing.assert_allclose(
        chol, [[np.exp(0.5), 0.0], [2.0, np.exp(-1.0)]], rtol=1e-6
    )


def test_mask_zeroes_and_has_zero_gradients() -> None:
    rng = np.random.default_rng(2)
    centres, log_widths, log_chol, _ = _params(rng)
    mask = np.array([1.0, 0.0, 1.0, 0.0], np.float32)
    # Non-finite-prone dummies in the masked slots must not leak NaN.
    centres[1] = 1e30
    log_widths[3] = -1e4
    z = jnp.zeros(D)
    phi = rbf_features(z, centres, log_widths, log_chol, mask)
    assert phi[1] == 0.0 and phi[3] == 0.0
    grads = jax.grad(
        lambda c, lw, lc, zz: jnp.sum(rbf_features(zz, c, lw, lc, mask)),
        argnums=(0, 1, 2, 3),
    )(centres, log_widths, log_chol, z)
    grads = [np.asarray(g) for g in grads]
    for g in grads:
        assert np.all(np.isfinite(g))
    assert np.all(grads[0][[1, 3]] == 0.0)
    assert np.all(grads[1][[1, 3]] == 0.0)
    assert np.all(grads[2][[1, 3]] == 0.0)


@pytest.mark.parametrize("log_width", [-1e3, -50.0, -7.0, 7.0, 50.0, 1e3])
@pytest.mark.parametrize("scale", [0.0, 1e3, 1e12, 1e30])
def test_finite_values_and_gradients_extreme(log_width: float, scale: float) -> None:
    rng = np.random.default_rng(3)
    centres, _, log_chol, mask = _params(rng)
    log_widths = np.full(K, log_width, np.float32)
    log_chol = log_chol.copy()
    log_chol[:, np.arange(D), np.arange(D)] = log_width  # extreme shapes too
    z = jnp.full(D, scale, jnp.float32)

    def total(c, lw, lc, zz):
        return jnp.sum(rbf_features(zz, c, lw, lc, mask))

    val = total(centres, log_widths, log_chol, z)
    grads = jax.grad(total, argnums=(0, 1, 2, 3))(centres, log_widths, log_chol, z)
    assert np.isfinite(val) and 0.0 <= float(val) <= K
    for g in grads:
        assert np.all(np.isfinite(np.asarray(g)))


@_SETTINGS
@given(
    z=_floats(-1e4, 1e4, (D,)),
    centres=_floats(-10.0, 10.0, (K, D)),
    log_widths=_floats(-20.0, 20.0, (K,)),
    log_chol=_floats(-3.0, 3.0, (K, D, D)),
    mask=hnp.arrays(np.float32, (K,), elements=st.sampled_from([0.0, 1.0])),
)
def test_features_in_unit_interval(z, centres, log_widths, log_chol, mask) -> None:
    phi = np.asarray(_rbf_jit(z, centres, log_widths, log_chol, mask))
    assert np.all(np.isfinite(phi))
    assert np.all((phi >= 0.0) & (phi <= 1.0))
    assert np.all(phi[mask == 0] == 0.0)


@_SETTINGS
@given(
    z=_floats(-3.0, 3.0, (D,)),
    centres=_floats(-3.0, 3.0, (K, D)),
    log_widths=_floats(-2.0, 2.0, (K,)),
    slot=st.integers(0, K - 1),
    junk_centre=_floats(-1e6, 1e6, (D,)),
    junk_lw=st.floats(-1e3, 1e3, width=32),
)
def test_masked_centre_changes_nothing(
    z, centres, log_widths, slot, junk_centre, junk_lw
) -> None:
    log_chol = np.zeros((K, D, D), np.float32)
    mask = np.ones(K, np.float32)
    mask[slot] = 0.0
    base = _rbf_jit(z, centres, log_widths, log_chol, mask)
    c2, lw2, lc2 = centres.copy(), log_widths.copy(), log_chol.copy()
    c2[slot], lw2[slot], lc2[slot] = junk_centre, junk_lw, 5.0
    other = _rbf_jit(z, c2, lw2, lc2, mask)
    np.testing.assert_array_equal(np.asarray(base), np.asarray(other))


@_SETTINGS
@given(
    z=_floats(-3.0, 3.0, (D,)),
    centres=_floats(-3.0, 3.0, (K, D)),
    log_widths=_floats(-2.0, 2.0, (K,)),
    log_chol=_floats(-1.0, 1.0, (K, D, D)),
    perm=st.permutations(list(range(K))),
)
def test_permuting_centres_permutes_features(
    z, centres, log_widths, log_chol, perm
) -> None:
    perm = np.array(perm)
    mask = np.array([1.0, 1.0, 0.0, 1.0], np.float32)
    phi = _rbf_jit(z, centres, log_widths, log_chol, mask)
    phi_p = _rbf_jit(z, centres[perm], log_widths[perm], log_chol[perm], mask[perm])
    np.testing.assert_allclose(np.asarray(phi_p), np.asarray(phi)[perm], rtol=1e-6)


def test_jit_equals_nojit_and_vmap_equals_loop() -> None:
    rng = np.random.default_rng(4)
    centres, log_widths, log_chol, mask = _params(rng)
    zs = rng.normal(size=(6, D)).astype(np.float32)
    loop = np.stack([rbf_features(z, centres, log_widths, log_chol, mask) for z in zs])
    batch = jax.jit(rbf_features_batch)(zs, centres, log_widths, log_chol, mask)
    np.testing.assert_allclose(batch, loop, rtol=1e-6, atol=1e-7)
    single = jax.jit(rbf_features)(zs[0], centres, log_widths, log_chol, mask)
    np.testing.assert_allclose(single, loop[0], rtol=1e-6, atol=1e-7)
    ploop = np.stack([poly_features(z) for z in zs])
    np.testing.assert_allclose(jax.jit(poly_features_batch)(zs), ploop, rtol=1e-6)


def test_rbf_compiles_once_for_new_values() -> None:
    @jax.jit
    @chex.assert_max_traces(n=1)
    def f(z, c, lw, lc, m):
        return rbf_features(z, c, lw, lc, m)

    rng = np.random.default_rng(5)
    for _ in range(3):
        centres, log_widths, log_chol, mask = _params(rng)
        f(jnp.zeros(D), centres, log_widths, log_chol, mask)


def test_shape_assert() -> None:
    rng = np.random.default_rng(6)
    centres, log_widths, log_chol, mask = _params(rng)
    with pytest.raises(AssertionError):
        rbf_features(jnp.zeros(D + 1), centres, log_widths, log_chol, mask)
    with pytest.raises(AssertionError):
        rbf_features(jnp.zeros(D), centres, log_widths[:2], log_chol, mask)


def test_poly_features_order_and_values() -> None:
    z = jnp.array([2.0, 3.0, 5.0])
    phi = poly_features(z)
    # linear terms, then z_i z_j for i <= j row-major: 00 01 02 11 12 22.
    expected = [2, 3, 5, 4, 6, 10, 9, 15, 25]
    np.testing.assert_allclose(phi, expected)
    assert poly_dim(3) == 9 == len(poly_terms(3))
    assert poly_terms(2) == [(0,), (1,), (0, 0), (0, 1), (1, 1)]
    chex.assert_shape(poly_features(jnp.ones(1)), (2,))


def test_standardiser() -> None:
    x = np.array([[1.0, 5.0], [3.0, 5.0], [5.0, 5.0]])
    std = fit_standardiser(x)
    assert isinstance(std, Standardiser)
    np.testing.assert_allclose(std.mean, [3.0, 5.0])
    # population std of [1, 3, 5] is sqrt(8/3); constant column floored.
    np.testing.assert_allclose(std.std, [np.sqrt(8 / 3), STD_FLOOR])
    z = standardise(std, jnp.asarray(x))
    np.testing.assert_allclose(z[:, 0], np.array([-1, 0, 1]) / np.sqrt(8 / 3) * 2)
    assert np.all(np.isfinite(z))
    with pytest.raises(ValueError):
        fit_standardiser(np.zeros((0, 2)))


def test_unshaped_kernels_are_the_zero_shape_exactly() -> None:
    """``log_chol [K, 0, 0]`` (isotropic, O(d)) gives the same features as a zero
    ``log_chol [K, d, d]``, bit for bit, masked slots included, and the same gradients
    up to float32 rounding (the triangular solve's backward pass rounds in another
    order)."""
    rng = np.random.default_rng(3)
    d = 7
    centres, log_widths, _, mask = _params(rng, d=d)
    mask[-1] = 0.0
    zs = rng.normal(size=(16, d)).astype(np.float32)

    def total(lc, c, lw, z):
        return jnp.sum(rbf_features_batch(z, c, lw, lc, mask) ** 2)

    shaped = jnp.zeros((K, d, d), jnp.float32)
    flat = jnp.zeros((K, 0, 0), jnp.float32)
    for lc in (shaped, flat):
        np.testing.assert_array_equal(
            jax.jit(rbf_features_batch)(zs, centres, log_widths, lc, mask),
            jax.jit(rbf_features_batch)(zs, centres, log_widths, shaped, mask))
    g_shaped = jax.jit(jax.grad(total, argnums=(1, 2, 3)))(shaped, centres, log_widths, zs)
    g_flat = jax.jit(jax.grad(total, argnums=(1, 2, 3)))(flat, centres, log_widths, zs)
    for a, b in zip(g_flat, g_shaped):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-12)
    with pytest.raises(AssertionError):
        rbf_features(zs[0], centres, log_widths, jnp.zeros((K, 1, 1)), mask)


def test_unshaped_kernels_cost_linear_in_the_dimension() -> None:
    """The isotropic step's program grows linearly in d (the shaped one quadratically):
    operations of the jitted gradient of a batch's features, counted in its jaxpr."""
    def ops(d, shape_d):
        c = jnp.zeros((3, d))
        lc = jnp.zeros((3, shape_d, shape_d))

        def total(c, z):
            return rbf_features_batch(z, c, jnp.zeros(3), lc, jnp.ones(3)).sum()

        return len(jax.make_jaxpr(jax.grad(total))(c, jnp.zeros((5, d))).eqns)

    assert ops(64, 0) == ops(4, 0)  # no per-coordinate unrolling at all
    assert ops(16, 16) > 4 * ops(4, 4)
