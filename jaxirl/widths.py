"""Host-side initialisers of RBF and polynomial rewards (numpy + scikit-learn).

Not traced: this module touches scikit-learn and numpy RNGs and returns the
initial pytrees that the jitted IRL core consumes.

Pipeline of :func:`init_rbf` (METHOD.md section 3)::

    z        = (states - mean) / std        # expert standardiser
    centres  = KMeans(K, n_init, seed).fit(z)
    widths   = per width method (below), in standardised units
    weights  = 0, bias = 0, mask = 1 (then padded to k_max with mask 0)

Width methods (``WIDTH_METHODS``):

* ``fixed``: ``sigma_i = h`` for all i, ``h`` = median pairwise distance of a
  subsample of at most ``MEDIAN_SUBSAMPLE`` standardised states (median
  heuristic).
* ``density``: ``rho_i = k / (n V_d r_k(c_i)^d)`` (k-nearest-neighbour density at
  each centre, ``k = DENSITY_KNN``, ``V_d`` the unit d-ball volume),
  ``sigma_i ∝ rho_i^(-1/d)``, rescaled so ``mean_i sigma_i = h``. ``d`` is the
  intrinsic dimension: ``intrinsic_dim`` if given, else the TwoNN estimate of
  Facco et al. (2017, Sci. Rep. 7:12140) on the standardised states, rounded
  to an int in ``[1, D]``. (With a kNN estimate of matching dimension,
  ``rho^(-1/d) ∝ r_k``, so the widths follow the kNN radius at each centre.)
* ``cluster``: ``sigma_i`` = median distance from cluster i's members to
  ``c_i``.
* ``covariance``: ``Sigma_i = Cov(X_i) + cov_eps I`` (unbiased covariance of the
  members, standardised units) written into ``log_chol`` with
  ``log_widths = 0``; a cluster with fewer than ``D + 1`` members falls back to
  its isotropic cluster width.
* ``learned``: initialised exactly as ``cluster``; the IRL loop later moves
  ``log_widths``.

A degenerate width (a singleton or all-duplicate cluster, zero kNN radius) falls
back to the median heuristic ``h``; every width is floored at ``MIN_WIDTH`` and
its log clamped to ``[LOG_SCALE_MIN, LOG_SCALE_MAX]``.

Coverage floor (``coverage``, default ``COVERAGE = 0.5``): after its method, each
kernel's width is raised to at least ``coverage * r_i``, ``r_i`` the distance from
``c_i`` to the nearest other centre (the nearest-neighbour rule of Moody & Darken,
1989); ``fixed`` takes the median of those floors, ``covariance`` floors the
eigenvalues of ``Sigma_i`` at ``floor_i^2``. Without it an expert that rests in one
state ruins every method: on Pendulum-v1 most expert states sit at the balanced
point, so the median heuristic is 0.01 and the upright cluster's width 0.04
standardised units, a needle of a reward that a fresh PPO never finds (mean return
-1630 against -151 with the floor). ``coverage=0`` gives the raw definitions above.

:func:`init_rbf` returns only the :class:`~jaxirl.reward.RBFParams`;
:func:`init_rbf_info` returns an :class:`RBFInit` that also carries the KMeans
labels, the intrinsic dimension and the unpadded widths for reports.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from sklearn.cluster import KMeans
from sklearn.metrics import pairwise_distances
from sklearn.neighbors import NearestNeighbors
from threadpoolctl import threadpool_limits

from jaxirl.checks import check_k, check_states, is_int, n_distinct_rows
from jaxirl.features import (
    LOG_SCALE_MAX,
    LOG_SCALE_MIN,
    Standardiser,
    fit_standardiser,
    poly_dim,
)
from jaxirl.reward import PolyParams, RBFParams

__all__ = [
    "COVERAGE",
    "DENSITY_KNN",
    "MEDIAN_SUBSAMPLE",
    "MIN_WIDTH",
    "SKLEARN_THREADS",
    "WIDTH_METHODS",
    "RBFInit",
    "coverage_floors",
    "estimate_intrinsic_dim",
    "init_poly",
    "init_rbf",
    "init_rbf_info",
    "kmeans_fit",
    "median_heuristic",
]

WIDTH_METHODS: tuple[str, ...] = (
    "fixed",
    "density",
    "cluster",
    "covariance",
    "learned",
)
MIN_WIDTH: float = 1e-3
COVERAGE: float = 0.5
MEDIAN_SUBSAMPLE: int = 1000
DENSITY_KNN: int = 10
_TWONN_SUBSAMPLE: int = 5000
# Threads for scikit-learn's OpenMP/BLAS pools. On a small shared CPU, OpenMP's
# busy-waiting threads make a 500-point KMeans take seconds instead of
# milliseconds; one thread is fast for the few-thousand-state data used here.
SKLEARN_THREADS: int | None = 1


def kmeans_fit(
    z: np.ndarray, k: int, seed: int, n_init: int = 10
) -> tuple[np.ndarray, np.ndarray]:
    """KMeans on the host with ``SKLEARN_THREADS`` threads.

    Args:
        z: ``[N, D]`` (standardised) states.
        k: number of clusters.
        seed: KMeans ``random_state``.
        n_init: restarts.

    Returns:
        ``(centres [k, D] float64, labels [N] int64)``.
    """
    with threadpool_limits(limits=SKLEARN_THREADS):
        km = KMeans(n_clusters=k, n_init=n_init, random_state=seed).fit(z)
    return (
        np.asarray(km.cluster_centers_, dtype=np.float64),
        np.asarray(km.labels_, dtype=np.int64),
    )


class RBFInit(NamedTuple):
    """Result of :func:`init_rbf_info`.

    Attributes:
        params: the initial ``RBFParams`` (padded to ``k_max``).
        labels: ``[N]`` int KMeans cluster label of each input state.
        intrinsic_dim: the ``d`` used by ``density`` (given or estimated);
            ``intrinsic_dim`` as passed (possibly ``None``) for other methods.
        intrinsic_dim_source: ``"given"``, ``"twonn"`` or ``None`` (not used).
        method: the width method.
        widths: ``[K]`` numpy effective isotropic widths (standardised units).
        median_width: the median-heuristic width ``h``.
        n_members: ``[K]`` cluster sizes.
    """

    params: RBFParams
    labels: np.ndarray
    intrinsic_dim: int | None
    intrinsic_dim_source: str | None
    method: str
    widths: np.ndarray
    median_width: float
    n_members: np.ndarray


def _check_method(width_method: str) -> str:
    if width_method not in WIDTH_METHODS:
        raise ValueError(
            f"unknown width method {width_method!r}; valid: {', '.join(WIDTH_METHODS)}"
        )
    return width_method


def median_heuristic(
    z: np.ndarray, seed: int = 0, subsample: int = MEDIAN_SUBSAMPLE
) -> float:
    """Median pairwise distance of (a subsample of) the rows of ``z``.

    Args:
        z: ``[N, D]`` standardised states.
        seed: seed of the subsample draw (without replacement).
        subsample: at most this many rows are used.

    Returns:
        The median over pairs ``i < j`` of ``||z_i - z_j||``, floored at
        ``MIN_WIDTH``.
    """
    rng = np.random.default_rng(seed)
    if z.shape[0] > subsample:
        z = z[rng.choice(z.shape[0], size=subsample, replace=False)]
    dist = pairwise_distances(z)
    iu = np.triu_indices(z.shape[0], k=1)
    if iu[0].size == 0:
        return 1.0
    return float(max(np.median(dist[iu]), MIN_WIDTH))


def estimate_intrinsic_dim(z: np.ndarray, seed: int = 0) -> int:
    """TwoNN intrinsic-dimension estimate (Facco et al. 2017).

    For each point, ``mu = r_2 / r_1`` (distances to its two nearest distinct
    neighbours) is Pareto with index ``d`` on a ``d``-manifold; the maximum
    likelihood estimate is ``d = n / sum(log mu)``.

    Args:
        z: ``[N, D]`` states (duplicates are dropped).
        seed: seed of the subsample (at most 5000 points).

    Returns:
        The estimate rounded to an int in ``[1, D]``.
    """
    big_d = z.shape[1]
    u = np.unique(z, axis=0)
    if u.shape[0] > _TWONN_SUBSAMPLE:
        rng = np.random.default_rng(seed)
        u = u[rng.choice(u.shape[0], size=_TWONN_SUBSAMPLE, replace=False)]
    if u.shape[0] < 3:
        return 1
    dist, _ = NearestNeighbors(n_neighbors=3).fit(u).kneighbors(u)
    r1, r2 = dist[:, 1], dist[:, 2]
    ok = (r1 > 0) & (r2 > r1)
    if not ok.any():
        return 1
    log_mu = np.log(r2[ok] / r1[ok])
    d_hat = ok.sum() / log_mu.sum()
    return int(np.clip(round(d_hat), 1, big_d))


def _log_ball_volume(d: int) -> float:
    return 0.5 * d * math.log(math.pi) - math.lgamma(0.5 * d + 1.0)


def _density_widths(z: np.ndarray, centres: np.ndarray, d: int, h: float) -> np.ndarray:
    n = z.shape[0]
    k = max(1, min(DENSITY_KNN, n))
    dist, _ = NearestNeighbors(n_neighbors=k).fit(z).kneighbors(centres)
    r_k = dist[:, -1]
    ok = r_k > MIN_WIDTH
    sigma = np.full(centres.shape[0], h)
    if not ok.any():
        return sigma
    # log rho_i = log k - log n - log V_d - d log r_k;  sigma_i ∝ rho_i^(-1/d).
    log_rho = math.log(k) - math.log(n) - _log_ball_volume(d) - d * np.log(r_k[ok])
    raw = np.exp(-(log_rho - log_rho.mean()) / d)
    sigma[ok] = raw * h / raw.mean()
    return sigma


def _cluster_widths(
    z: np.ndarray, centres: np.ndarray, labels: np.ndarray, h: float
) -> tuple[np.ndarray, np.ndarray]:
    k = centres.shape[0]
    sigma = np.full(k, h)
    counts = np.bincount(labels, minlength=k)
    for i in range(k):
        members = z[labels == i]
        if members.shape[0] >= 2:
            med = float(np.median(np.linalg.norm(members - centres[i], axis=1)))
            if med > MIN_WIDTH:
                sigma[i] = med
    return sigma, counts


def coverage_floors(centres: np.ndarray, coverage: float) -> np.ndarray:
    """``[K]`` floors ``coverage * (distance from c_i to the nearest other centre)``."""
    dist = pairwise_distances(centres)
    np.fill_diagonal(dist, np.inf)
    return coverage * dist.min(axis=1)


def _floor_covariance(cov: np.ndarray, floor: float) -> np.ndarray:
    """``cov`` with its eigenvalues raised to at least ``floor**2`` (host numpy)."""
    lam, vec = np.linalg.eigh(cov)
    return (vec * np.maximum(lam, floor**2)) @ vec.T


def _log_widths(sigma: np.ndarray) -> np.ndarray:
    return np.clip(np.log(np.maximum(sigma, MIN_WIDTH)), LOG_SCALE_MIN, LOG_SCALE_MAX)


def init_rbf_info(
    states: np.ndarray,
    k: int,
    width_method: str,
    seed: int,
    *,
    k_max: int | None = None,
    intrinsic_dim: int | None = None,
    standardiser: Standardiser | None = None,
    n_init: int = 10,
    cov_eps: float = 1e-4,
    coverage: float = COVERAGE,
) -> RBFInit:
    """Initialise an RBF reward and return it with its KMeans metadata.

    Args:
        states: ``[N, D]`` raw expert states (finite).
        k: number of centres, in ``[2, n_distinct - 1]``.
        width_method: one of ``WIDTH_METHODS``.
        seed: seed of KMeans and of the median-heuristic subsample.
        k_max: pad to this many slots (default ``k``).
        intrinsic_dim: intrinsic dimension for ``density``; estimated with
            TwoNN when ``None``.
        standardiser: expert standardiser; fitted on ``states`` when ``None``.
        n_init: KMeans restarts.
        cov_eps: ridge added to cluster covariances (standardised units).
        coverage: every width is at least ``coverage`` times the distance from its
            centre to the nearest other one (module docstring); 0 disables.

    Returns:
        :class:`RBFInit`; ``params`` holds jnp arrays of the default float dtype,
        weights 0, bias 0, mask 1 on the first ``k`` slots.

    Raises:
        ValueError: bad states, K out of range, unknown width method, bad
            ``k_max``, ``intrinsic_dim`` or standardiser dimension.
    """
    _check_method(width_method)
    x = check_states(states)
    big_d = x.shape[1]
    k = check_k(k, n_distinct_rows(x))
    k_max = k if k_max is None else k_max
    if not is_int(k_max) or k_max < k:
        raise ValueError(f"k_max must be an int >= K={k}; got {k_max!r}")
    if intrinsic_dim is not None and not (
        is_int(intrinsic_dim) and 1 <= intrinsic_dim <= big_d
    ):
        raise ValueError(
            f"intrinsic_dim must be an int in [1, {big_d}]; got {intrinsic_dim!r}"
        )
    if not (isinstance(coverage, (int, float)) and 0.0 <= coverage < np.inf):
        raise ValueError(f"coverage must be a finite number >= 0; got {coverage!r}")
    if standardiser is None:
        standardiser = fit_standardiser(x)
    mean = np.asarray(standardiser.mean, dtype=np.float64)
    std = np.asarray(standardiser.std, dtype=np.float64)
    if mean.shape != (big_d,) or std.shape != (big_d,):
        raise ValueError(
            f"standardiser has shapes mean {mean.shape}, std {std.shape}; states "
            f"have d={big_d}"
        )
    if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(std)) and np.all(std > 0)):
        raise ValueError("standardiser must have finite mean and finite std > 0")
    z = (x - mean) / std

    centres, labels = kmeans_fit(z, k, seed, n_init=n_init)
    h = median_heuristic(z, seed=seed)
    sigma_cluster, counts = _cluster_widths(z, centres, labels, h)
    floors = coverage_floors(centres, coverage)
    sigma_cluster = np.maximum(sigma_cluster, floors)

    log_chol = np.zeros((k, big_d, big_d))
    dim_used, dim_source = intrinsic_dim, None
    if width_method == "fixed":
        sigma = np.full(k, max(h, float(np.median(floors))))
    elif width_method == "density":
        if intrinsic_dim is None:
            dim_used, dim_source = estimate_intrinsic_dim(z, seed=seed), "twonn"
        else:
            dim_used, dim_source = int(intrinsic_dim), "given"
        sigma = np.maximum(_density_widths(z, centres, dim_used, h), floors)
    elif width_method in ("cluster", "learned"):
        sigma = sigma_cluster
    else:  # covariance
        sigma = sigma_cluster.copy()
        for i in range(k):
            members = z[labels == i]
            if members.shape[0] < big_d + 1:
                continue  # fallback: isotropic cluster width
            cov = np.atleast_2d(np.cov(members, rowvar=False)) + cov_eps * np.eye(big_d)
            cov = _floor_covariance(cov, floors[i])
            chol = np.linalg.cholesky(cov)
            log_chol[i] = np.tril(chol, -1) + np.diag(np.log(np.diag(chol)))
            sigma[i] = 1.0  # log_widths 0: the shape lives in log_chol
    log_w = _log_widths(sigma)
    diag = np.clip(
        np.diagonal(log_chol, axis1=1, axis2=2), LOG_SCALE_MIN, LOG_SCALE_MAX
    )
    eff_widths = np.exp(log_w + diag.mean(axis=1))

    # Pad on the host (numpy) to k_max: mask 0, finite dummies (as pad_rbf).
    extra = int(k_max) - k

    def padded(a: np.ndarray) -> jax.Array:
        return jnp.asarray(np.pad(a, [(0, extra)] + [(0, 0)] * (a.ndim - 1)))

    params = RBFParams(
        centres=padded(centres),
        log_widths=padded(log_w),
        log_chol=padded(log_chol),
        weights=padded(np.zeros(k)),
        bias=jnp.asarray(np.float64(0.0)),
        mask=padded(np.ones(k)),
        standardiser=Standardiser(mean=jnp.asarray(mean), std=jnp.asarray(std)),
    )
    return RBFInit(
        params=params,
        labels=labels,
        intrinsic_dim=None if dim_used is None else int(dim_used),
        intrinsic_dim_source=dim_source,
        method=width_method,
        widths=eff_widths,
        median_width=h,
        n_members=counts,
    )


def init_rbf(
    states: np.ndarray,
    k: int,
    width_method: str,
    seed: int,
    *,
    k_max: int | None = None,
    intrinsic_dim: int | None = None,
    standardiser: Standardiser | None = None,
    n_init: int = 10,
    cov_eps: float = 1e-4,
    coverage: float = COVERAGE,
) -> RBFParams:
    """Initial RBF reward parameters; see :func:`init_rbf_info` for arguments.

    Returns:
        ``RBFParams`` (``K_max = k_max or k``), weights 0, bias 0. Use
        :func:`init_rbf_info` for the KMeans labels and other metadata.
    """
    return init_rbf_info(
        states,
        k,
        width_method,
        seed,
        k_max=k_max,
        intrinsic_dim=intrinsic_dim,
        standardiser=standardiser,
        n_init=n_init,
        cov_eps=cov_eps,
        coverage=coverage,
    ).params


def init_poly(
    states: np.ndarray, *, standardiser: Standardiser | None = None
) -> PolyParams:
    """Initial polynomial-baseline reward parameters.

    Args:
        states: ``[N, D]`` raw expert states (finite).
        standardiser: expert standardiser; fitted on ``states`` when ``None``.

    Returns:
        ``PolyParams`` with weights ``0 [F]`` (``F = D + D(D+1)/2``), bias 0.
    """
    x = check_states(states)
    if standardiser is None:
        standardiser = fit_standardiser(x)
    mean = jnp.asarray(standardiser.mean)
    std = jnp.asarray(standardiser.std)
    if mean.shape != (x.shape[1],):
        raise ValueError(f"standardiser has d={mean.shape}; states have d={x.shape[1]}")
    return PolyParams(
        weights=jnp.zeros((poly_dim(x.shape[1]),), dtype=mean.dtype),
        bias=jnp.zeros((), dtype=mean.dtype),
        standardiser=Standardiser(mean=mean, std=std),
    )
