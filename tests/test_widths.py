"""Tests of jaxirl.widths (host initialisers) and jaxirl.checks."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.stats import chi2

from jaxirl.checks import check_candidates, check_k, check_states
from jaxirl.features import chol_factor, poly_dim
from jaxirl.reward import PolyParams, RBFParams, features, rbf_widths
from jaxirl.widths import (
    COVERAGE,
    WIDTH_METHODS,
    coverage_floors,
    estimate_intrinsic_dim,
    init_poly,
    init_rbf,
    init_rbf_info,
    median_heuristic,
)


def axis_blobs(d: int, n: int, sigma: float, a: float, seed: int) -> np.ndarray:
    """2d isotropic blobs N(+-a e_j, sigma^2 I): every dim has variance a^2/d +
    sigma^2, so standardisation scales all dims alike and keeps blobs isotropic."""
    rng = np.random.default_rng(seed)
    means = np.concatenate([a * np.eye(d), -a * np.eye(d)])
    return np.concatenate([m + sigma * rng.normal(size=(n, d)) for m in means])


@pytest.mark.parametrize("d", [2, 4])
def test_cluster_widths_match_median_distance(d: int) -> None:
    sigma, a = 1.0, 10.0
    x = axis_blobs(d, n=600, sigma=sigma, a=a, seed=d)
    info = init_rbf_info(x, 2 * d, "cluster", seed=0, coverage=0.0)
    std = np.asarray(info.params.standardiser.std)
    # Equal per-dim std (design of axis_blobs): sqrt(a^2/d + sigma^2).
    np.testing.assert_allclose(std, np.sqrt(a**2 / d + sigma**2), rtol=0.1)
    # x - mu ~ N(0, sigma^2 I_d)  =>  ||x - mu||^2 / sigma^2 ~ chi2_d, and the
    # median commutes with the monotone map t -> sigma sqrt(t), so
    # median ||x - mu|| = sigma sqrt(median chi2_d) (d=2: sqrt(2 ln 2) sigma =
    # 1.177 sigma). Standardising divides distances by the per-dim std s.
    predicted = sigma * np.sqrt(chi2.median(d)) / std.mean()
    widths = np.exp(np.asarray(info.params.log_widths))
    np.testing.assert_allclose(widths, predicted, rtol=0.15)
    np.testing.assert_allclose(info.widths, widths, rtol=1e-5)
    assert np.all(np.asarray(info.params.log_chol) == 0.0)
    assert info.n_members.sum() == x.shape[0]
    assert info.labels.shape == (x.shape[0],)


def test_covariance_recovers_anisotropic_covariance() -> None:
    rng = np.random.default_rng(0)
    cov = np.array([[2.0, 0.9], [0.9, 0.6]])
    blob = rng.multivariate_normal([0.0, 0.0], cov, size=2000)
    others = [m + 0.7 * rng.normal(size=(300, 2)) for m in ([20.0, 0.0], [0.0, 20.0])]
    x = np.concatenate([blob, *others])
    info = init_rbf_info(x, 3, "covariance", seed=1, coverage=0.0)
    p = info.params
    std = np.asarray(p.standardiser.std)
    mean = np.asarray(p.standardiser.mean)
    centres_raw = np.asarray(p.centres) * std + mean
    i = int(np.argmin(np.linalg.norm(centres_raw, axis=1)))  # the anisotropic one
    chol = np.asarray(chol_factor(p.log_chol[i]), dtype=np.float64)
    sigma_z = np.exp(2 * float(p.log_widths[i])) * chol @ chol.T
    # Back to raw units: Sigma_raw = S Sigma_z S with S = diag(std).
    sigma_raw = std[:, None] * sigma_z * std[None, :]
    assert np.linalg.norm(sigma_raw - cov) / np.linalg.norm(cov) < 0.10
    np.testing.assert_allclose(np.diag(sigma_raw), np.diag(cov), rtol=0.10)
    np.testing.assert_allclose(sigma_raw[0, 1], cov[0, 1], rtol=0.10)
    assert float(p.log_widths[i]) == 0.0
    # rbf_widths reports det(Sigma_z)^(1/2d).
    np.testing.assert_allclose(
        rbf_widths(p)[i], np.linalg.det(sigma_z) ** 0.25, rtol=1e-4
    )


def test_covariance_falls_back_to_cluster_width_for_small_clusters() -> None:
    rng = np.random.default_rng(1)
    d = 3
    big = [m + rng.normal(size=(100, d)) for m in (np.zeros(d), 15 * np.ones(d))]
    tiny = np.array([[-30.0, 30.0, 0.0], [-30.0, 31.0, 0.0]])  # 2 < d + 1 members
    x = np.concatenate([*big, tiny])
    cov = init_rbf_info(x, 3, "covariance", seed=0)
    clu = init_rbf_info(x, 3, "cluster", seed=0)
    small = int(np.argmin(cov.n_members))
    assert cov.n_members[small] == 2
    assert np.all(np.asarray(cov.params.log_chol[small]) == 0.0)
    np.testing.assert_allclose(
        cov.params.log_widths[small], clu.params.log_widths[small], rtol=1e-6
    )
    big_ids = [i for i in range(3) if i != small]
    assert np.any(np.asarray(cov.params.log_chol)[big_ids] != 0.0)


def test_fixed_is_median_heuristic_and_learned_equals_cluster() -> None:
    x = axis_blobs(2, n=100, sigma=1.0, a=6.0, seed=3)
    fixed = init_rbf_info(x, 4, "fixed", seed=0, coverage=0.0)
    widths = np.exp(np.asarray(fixed.params.log_widths))
    np.testing.assert_allclose(widths, fixed.median_width, rtol=1e-5)
    learned = init_rbf(x, 4, "learned", seed=0)
    cluster = init_rbf(x, 4, "cluster", seed=0)
    for a, b in zip(jax.tree.leaves(learned), jax.tree.leaves(cluster)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def _resting_expert(seed: int = 0) -> np.ndarray:
    """A resting expert: most states pile up at one point, the rest swing far off."""
    rng = np.random.default_rng(seed)
    rest = 0.02 * rng.normal(size=(800, 2))
    swings = [m + rng.normal(size=(100, 2)) for m in ([-8.0, 4.0], [-8.0, -4.0])]
    return np.concatenate([rest, *swings])


@pytest.mark.parametrize("method", ["fixed", "density", "cluster", "covariance"])
def test_coverage_floor_widens_kernels_of_a_resting_expert(method: str) -> None:
    x = _resting_expert()
    raw = init_rbf_info(x, 3, method, seed=0, coverage=0.0)
    info = init_rbf_info(x, 3, method, seed=0)
    centres = np.asarray(info.params.centres)
    mean = np.asarray(info.params.standardiser.mean)
    std = np.asarray(info.params.standardiser.std)
    rest = int(np.argmin(np.linalg.norm(centres * std + mean, axis=1)))
    floors = coverage_floors(centres, COVERAGE)
    if method != "density":  # density rescales to the (degenerate) median heuristic
        assert raw.widths[rest] < 0.05 * floors[rest]  # the needle the floor fixes
    if method == "fixed":
        np.testing.assert_allclose(info.widths, np.median(floors), rtol=1e-5)
    else:
        assert np.all(info.widths >= floors * (1 - 1e-5))
    # The floored reward is felt between clusters: at the midpoint to a neighbour
    # the resting kernel is far from 0 (it is ~0 without the floor).
    nb = int(np.argsort(np.linalg.norm(centres - centres[rest], axis=1))[1])
    mid = (0.5 * (centres[rest] + centres[nb]))[None]
    mid_raw = mid * std + mean
    phi = np.asarray(features(info.params, jnp.asarray(mid_raw, jnp.float32)))[0]
    phi_raw = np.asarray(features(raw.params, jnp.asarray(mid_raw, jnp.float32)))[0]
    assert phi[rest] > 0.1 and phi_raw[rest] < 1e-3


def test_coverage_floor_is_the_nearest_centre_rule() -> None:
    c = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 10.0]])
    np.testing.assert_allclose(coverage_floors(c, 0.5), [1.5, 1.5, 5.0])
    with pytest.raises(ValueError, match="coverage"):
        init_rbf(_X, 3, "cluster", 0, coverage=-1.0)


def test_median_heuristic_small_case() -> None:
    # pairwise distances of {0, 1, 3}: 1, 3, 2 -> median 2.
    assert median_heuristic(np.array([[0.0], [1.0], [3.0]])) == pytest.approx(2.0)


def test_density_widths_scale_and_sparsity() -> None:
    rng = np.random.default_rng(4)
    tight = rng.normal(size=(300, 2)) * 0.3
    loose = np.array([12.0, 0.0]) + rng.normal(size=(300, 2)) * 2.0
    x = np.concatenate([tight, loose])
    info = init_rbf_info(x, 2, "density", seed=0, coverage=0.0)
    assert info.intrinsic_dim == 2 and info.intrinsic_dim_source == "twonn"
    widths = np.exp(np.asarray(info.params.log_widths))
    # Scaled so the mean width is the median heuristic.
    assert widths.mean() == pytest.approx(info.median_width, rel=1e-5)
    centres = np.asarray(info.params.centres)
    sparse = int(np.argmax(centres[:, 0]))  # the loose blob at x = 12
    assert widths[sparse] > 2 * widths[1 - sparse]
    given_dim = init_rbf_info(x, 2, "density", seed=0, intrinsic_dim=1)
    assert given_dim.intrinsic_dim == 1 and given_dim.intrinsic_dim_source == "given"


def test_intrinsic_dim_of_a_cylinder_is_two() -> None:
    # Pendulum-like [cos th, sin th, thdot] lies on a 2-D cylinder in R^3.
    rng = np.random.default_rng(5)
    th, thdot = rng.uniform(-np.pi, np.pi, 2000), rng.uniform(-8, 8, 2000)
    x = np.stack([np.cos(th), np.sin(th), thdot], axis=1)
    z = (x - x.mean(0)) / x.std(0)
    assert estimate_intrinsic_dim(z) == 2
    line = np.outer(rng.uniform(size=500), [1.0, 2.0, 3.0])
    assert estimate_intrinsic_dim(line) == 1


def test_padding_and_dtypes_and_determinism() -> None:
    x = axis_blobs(2, n=50, sigma=1.0, a=8.0, seed=6)
    info = init_rbf_info(x, 3, "covariance", seed=7, k_max=6)
    p = info.params
    assert isinstance(p, RBFParams)
    assert p.centres.shape == (6, 2) and p.log_chol.shape == (6, 2, 2)
    np.testing.assert_array_equal(p.mask, [1, 1, 1, 0, 0, 0])
    np.testing.assert_array_equal(p.weights, 0.0)
    assert float(p.bias) == 0.0
    assert info.method == "covariance" and info.widths.shape == (3,)
    q = init_rbf(x, 3, "covariance", seed=7, k_max=6)
    for a, b in zip(jax.tree.leaves(p), jax.tree.leaves(q)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert all(np.all(np.isfinite(np.asarray(v))) for v in np.asarray(p.log_chol))


def test_init_poly() -> None:
    x = axis_blobs(3, n=20, sigma=1.0, a=3.0, seed=8)
    p = init_poly(x)
    assert isinstance(p, PolyParams)
    assert p.weights.shape == (poly_dim(3),)
    np.testing.assert_array_equal(p.weights, 0.0)
    np.testing.assert_allclose(p.standardiser.mean, x.mean(0), rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="2-D"):
        init_poly(np.zeros(3))


_X = axis_blobs(2, n=10, sigma=1.0, a=5.0, seed=9)  # 40 distinct states


@pytest.mark.parametrize(
    ("states", "k", "method", "match"),
    [
        (np.zeros((0, 2)), 2, "cluster", "rows"),
        (np.zeros(5), 2, "cluster", "2-D"),
        (np.zeros((2, 2, 2)), 2, "cluster", "2-D"),
        (np.where(np.arange(80).reshape(40, 2) == 7, np.nan, _X), 2, "cluster", "NaN"),
        (np.where(np.arange(80).reshape(40, 2) == 9, np.inf, _X), 2, "cluster", "inf"),
        (_X, 1, "cluster", r"\[2, 39\]"),
        (_X, 40, "cluster", r"\[2, 39\]"),
        (_X, 2.0, "cluster", "integer"),
        (np.repeat(_X[:2], 5, axis=0), 2, "cluster", "3 distinct"),
        (_X, 2, "gaussian", "fixed, density, cluster, covariance, learned"),
        ([["a", "b"]], 2, "cluster", "numeric"),
    ],
)
def test_init_rbf_bad_inputs(states, k, method, match) -> None:
    with pytest.raises(ValueError, match=match):
        init_rbf(states, k, method, seed=0)


def test_init_rbf_bad_keywords() -> None:
    with pytest.raises(ValueError, match="k_max"):
        init_rbf(_X, 3, "cluster", 0, k_max=2)
    with pytest.raises(ValueError, match="intrinsic_dim"):
        init_rbf(_X, 3, "density", 0, intrinsic_dim=5)
    std = init_poly(np.zeros((3, 3)) + np.arange(3)).standardiser
    with pytest.raises(ValueError, match="standardiser"):
        init_rbf(_X, 3, "cluster", 0, standardiser=std)


def test_check_states_messages() -> None:
    x = np.ones((10, 2))
    x[3, 1] = np.nan
    x[7, 0] = np.inf
    with pytest.raises(ValueError, match=r"2 of 10 rows.*first bad row index 3"):
        check_states(x)
    with pytest.raises(ValueError, match="dimension 2.*3 was expected"):
        check_states(np.ones((4, 2)), dim=3)
    with pytest.raises(ValueError, match="demos has 1 rows"):
        check_states(np.ones((1, 2)), name="demos", min_rows=2)
    with pytest.raises(ValueError, match="zero columns"):
        check_states(np.ones((3, 0)))
    out = check_states([[1, 2], [3, 4]])
    assert out.dtype == np.float64 and out.shape == (2, 2)
    assert WIDTH_METHODS == ("fixed", "density", "cluster", "covariance", "learned")


def test_check_k_and_candidates() -> None:
    assert check_k(np.int64(3), 10) == 3
    for bad in (True, 3.0, "3", None):
        with pytest.raises(ValueError, match="integer"):
            check_k(bad, 10)
    with pytest.raises(ValueError, match=r"\[2, 9\]"):
        check_k(10, 10)
    assert check_candidates([2, 3, np.int32(5)]) == (2, 3, 5)
    assert check_candidates(np.array([2, 4])) == (2, 4)
    for bad in ([], [1, 2], [2, 2.5], "23", [2, 2], None, 3, [True, 3]):
        with pytest.raises(ValueError, match="candidates"):
            check_candidates(bad)


def test_clustering_and_width_helpers_are_reexported() -> None:
    from jaxirl import clustering, width_rules, widths

    for name in ("SKLEARN_THREADS", "estimate_intrinsic_dim", "kmeans_fit"):
        assert getattr(widths, name) == getattr(clustering, name)
    for name in ("DENSITY_KNN", "MEDIAN_SUBSAMPLE", "MIN_WIDTH", "coverage_floors"):
        assert getattr(widths, name) == getattr(width_rules, name)
    assert widths.median_heuristic is width_rules.median_heuristic
    assert set(widths.__all__) <= set(dir(widths))


def test_scale_floor_raises_only_the_narrow_coordinates() -> None:
    # A demonstrator that holds coordinate 1 within 0.005 against a learner that
    # starts with a spread of 0.03: that coordinate's std is floored, the wide one
    # keeps the expert's own (bit for bit), and the features see wider kernels.
    import envs
    from jaxirl.widths import fit_standardiser, floored_standardiser

    rng = np.random.default_rng(0)
    x = np.c_[rng.normal(0, 1.0, 500), rng.normal(0, 0.005, 500)]
    own = fit_standardiser(x)
    fl = floored_standardiser(x, np.array([0.5, 0.03]))
    assert fl.std[0] == own.std[0] and fl.std[1] == 0.03
    np.testing.assert_array_equal(fl.mean, own.mean)
    with pytest.raises(ValueError, match="floor_std"):
        floored_standardiser(x, np.array([0.1]))
    # The start states' spread: CartPole resets uniformly in [-0.05, 0.05] (std 0.0289).
    np.testing.assert_allclose(envs.start_obs_std("seals/CartPole-v0"), 0.05 / 3**0.5,
                               rtol=0.05)


def test_scale_floor_default_is_one_everywhere() -> None:
    # No environment's spec sets the reward's geometry: the floor is 1 wherever the run
    # is, an explicit value wins, and 0 gives the expert's own units.

    import envs
    from jaxirl import pipeline
    from jaxirl.run_config import RunConfig

    assert not hasattr(envs.get_spec("Pendulum-v1"), "scale_floor")
    for env in ("CartPole-v1", "seals/CartPole-v0", "Pendulum-v1", "reach/d8-r2"):
        assert RunConfig(env=env).resolved().scale_floor == 1.0
    off = RunConfig(env="Pendulum-v1", scale_floor=0.0).resolved()
    x = np.random.default_rng(0).normal(size=(50, 3))
    assert pipeline.reward_standardiser(off, x) is None
    on = RunConfig(env="CartPole-v1").resolved()
    narrow = np.random.default_rng(0).normal(0, 1e-3, size=(50, 4))
    std = pipeline.reward_standardiser(on, narrow).std
    np.testing.assert_allclose(std, 0.05 / 3**0.5, rtol=0.05)


def test_a_coordinate_the_reset_does_not_draw_keeps_its_proportion() -> None:
    # examples/custom_env.py's point mass: x drawn in [-1, 1] (std 0.58), v = 0 at
    # reset. Its demonstrator's x (std 0.19) is floored 3 times wider; v, which has no
    # spread of its own to be floored at, is scaled by the same factor, so the floor
    # does not shrink the position against the velocity (floored alone, the fresh
    # policy fell from 1.01 to 0.81: it was paid for standing still anywhere).
    from jaxirl.widths import fit_standardiser, floored_standardiser

    rng = np.random.default_rng(1)
    x = np.c_[rng.normal(0, 0.19, 400), rng.normal(0, 0.12, 400)]
    own = fit_standardiser(x).std
    fl = floored_standardiser(x, np.array([0.58, 0.0])).std
    assert fl[0] == 0.58
    np.testing.assert_allclose(fl[1] / own[1], 0.58 / own[0], rtol=1e-12)
    # every coordinate drawn, or none floored: the plain floor
    both = floored_standardiser(x, np.array([0.58, 0.01])).std
    np.testing.assert_array_equal(both, np.maximum(own, [0.58, 0.01]))
    np.testing.assert_array_equal(floored_standardiser(x, np.zeros(2)).std, own)
