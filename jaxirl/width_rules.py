"""The width formulas of ``jaxirl.widths``' methods (host numpy + scikit-learn).

Each function computes one method's widths ``sigma [K]`` in standardised units, as
the ``jaxirl.widths`` module docstring defines them: the median heuristic ``h``
(``fixed``, and the fallback of every degenerate width), the kNN-density widths
(``density``), the members' median distance (``cluster``, ``learned``), the floored
member covariances (``covariance``) and the nearest-centre coverage floors.
"""

from __future__ import annotations

import math

import numpy as np
from sklearn.metrics import pairwise_distances
from sklearn.neighbors import NearestNeighbors

from jaxirl.clustering import estimate_intrinsic_dim
from jaxirl.features import LOG_SCALE_MAX, LOG_SCALE_MIN

__all__ = [
    "DENSITY_KNN",
    "MEDIAN_SUBSAMPLE",
    "MIN_WIDTH",
    "clamped_log_widths",
    "cluster_widths",
    "covariance_widths",
    "coverage_floors",
    "density_dim",
    "density_widths",
    "median_heuristic",
    "method_widths",
]

MIN_WIDTH: float = 1e-3
MEDIAN_SUBSAMPLE: int = 1000
DENSITY_KNN: int = 10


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


def _log_ball_volume(d: int) -> float:
    """``log V_d``, the log volume of the unit ``d``-ball."""
    return 0.5 * d * math.log(math.pi) - math.lgamma(0.5 * d + 1.0)


def density_widths(z: np.ndarray, centres: np.ndarray, d: int, h: float) -> np.ndarray:
    """``density`` method: ``[K]`` widths ``∝ rho_i^(-1/d)``, with mean ``h``.

    ``rho_i`` is the ``DENSITY_KNN``-nearest-neighbour density of ``z [N, D]`` at
    ``centres [K, D]`` in intrinsic dimension ``d``; a centre whose kNN radius is at
    most ``MIN_WIDTH`` keeps ``h`` (all of them, when every radius is that small).
    """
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


def cluster_widths(
    z: np.ndarray, centres: np.ndarray, labels: np.ndarray, h: float
) -> tuple[np.ndarray, np.ndarray]:
    """``cluster`` method: ``(sigma [K], counts [K])``.

    ``sigma_i`` is the median distance from cluster ``i``'s members to ``c_i``; ``h``
    where the cluster has fewer than 2 members or that median is at most
    ``MIN_WIDTH``. ``counts`` are the cluster sizes.
    """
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


def clamped_log_widths(sigma: np.ndarray) -> np.ndarray:
    """``log(max(sigma, MIN_WIDTH))`` clipped to ``[LOG_SCALE_MIN, LOG_SCALE_MAX]``."""
    return np.clip(np.log(np.maximum(sigma, MIN_WIDTH)), LOG_SCALE_MIN, LOG_SCALE_MAX)


def covariance_widths(
    z: np.ndarray,
    labels: np.ndarray,
    sigma_cluster: np.ndarray,
    floors: np.ndarray,
    cov_eps: float,
) -> tuple[np.ndarray, np.ndarray]:
    """``covariance`` method: ``(sigma [K], log_chol [K, D, D])``, standardised units.

    A cluster with at least ``D + 1`` members gets the Cholesky factor of its floored,
    ridged covariance (and ``sigma_i = 1``, so ``log_widths`` is 0); a smaller one keeps
    its isotropic cluster width and a zero ``log_chol``.
    """
    k, big_d = sigma_cluster.shape[0], z.shape[1]
    log_chol = np.zeros((k, big_d, big_d))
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
    return sigma, log_chol


def density_dim(
    z: np.ndarray, intrinsic_dim: int | None, seed: int
) -> tuple[int, str]:
    """``density``'s ``(d, source)``: the given dimension, else TwoNN's estimate."""
    if intrinsic_dim is None:
        return estimate_intrinsic_dim(z, seed=seed), "twonn"
    return int(intrinsic_dim), "given"


def method_widths(width_method, z, centres, labels, h, sigma_cluster, floors,
                   shape_d, intrinsic_dim, seed, cov_eps):
    """``(sigma [K], log_chol [K, shape_d, shape_d], intrinsic dim, its source)`` of
    ``width_method`` (``jaxirl.widths``' docstring) on standardised states ``z`` and
    their KMeans ``centres``/``labels``, given the median heuristic ``h``, the floored
    cluster widths and the coverage ``floors``."""
    k = len(centres)
    log_chol = np.zeros((k, shape_d, shape_d))
    dim_used, dim_source = intrinsic_dim, None
    if width_method == "fixed":
        sigma = np.full(k, max(h, float(np.median(floors))))
    elif width_method == "density":
        dim_used, dim_source = density_dim(z, intrinsic_dim, seed)
        sigma = np.maximum(density_widths(z, centres, dim_used, h), floors)
    elif width_method in ("cluster", "learned"):
        sigma = sigma_cluster
    else:  # covariance
        sigma, log_chol = covariance_widths(z, labels, sigma_cluster, floors, cov_eps)
    return sigma, log_chol, dim_used, dim_source
