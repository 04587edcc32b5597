"""Host-side clustering of expert states (numpy + scikit-learn; nothing here is traced).

* :func:`kmeans_fit`: KMeans with a pinned thread pool, used by the RBF initialisers
  (``jaxirl.widths``) and by the bandit's pulls (``jaxirl.bandit``).
* :func:`estimate_intrinsic_dim`: the TwoNN intrinsic-dimension estimate of Facco et
  al. (2017, Sci. Rep. 7:12140), the ``d`` of the ``density`` width method.
"""

from __future__ import annotations

import numpy as np
from sklearn.cluster import KMeans
from sklearn.neighbors import NearestNeighbors
from threadpoolctl import threadpool_limits

__all__ = ["SKLEARN_THREADS", "estimate_intrinsic_dim", "kmeans_fit"]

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
