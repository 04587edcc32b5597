"""Host-side initialisers of RBF and polynomial rewards (numpy + scikit-learn).

Not traced: this module touches scikit-learn and numpy RNGs and returns the
initial pytrees that the jitted IRL core consumes.

Pipeline of :func:`init_rbf` (docs/method.md, "Kernel widths")::

    z        = (states - mean) / std        # expert standardiser
    centres  = KMeans(K, n_init, seed).fit(z)   # jaxirl.clustering
    widths   = per width method (below), in standardised units
    weights  = 0, bias = 0, mask = 1 (then padded to k_max with mask 0)

Width methods (``WIDTH_METHODS``; their formulas are in ``jaxirl.width_rules``):

* ``fixed``: ``sigma_i = h`` for all i, ``h`` = median pairwise distance of a
  subsample of at most ``MEDIAN_SUBSAMPLE`` standardised states (median
  heuristic).
* ``density``: ``rho_i = k / (n V_d r_k(c_i)^d)`` (k-nearest-neighbour density at
  each centre, ``k = DENSITY_KNN``, ``V_d`` the unit d-ball volume),
  ``sigma_i ∝ rho_i^(-1/d)``, rescaled so ``mean_i sigma_i = h``. ``d`` is the
  intrinsic dimension: ``intrinsic_dim`` if given, else the TwoNN estimate of
  Facco et al. (2017, Sci. Rep. 7:12140) on the standardised states
  (``jaxirl.clustering``), rounded to an int in ``[1, D]``. (With a kNN estimate
  of matching dimension, ``rho^(-1/d) ∝ r_k``, so the widths follow the kNN
  radius at each centre.)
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
state ruins every method: when most expert states pile up at one point (a swing-up
expert holding its goal), the median heuristic and the resting cluster's width shrink
to a needle of a reward that a fresh PPO never finds. ``coverage=0`` gives the raw
definitions above.

Scale floor (``floored_standardiser``; ``RunConfig.scale_floor``, default 1, read by
``jaxirl.geometry``'s ``expert`` geometry): the standardiser's per-coordinate std is
raised to at least ``scale_floor`` times the std of the environment's start states. A
very steady demonstrator (a hand-written CartPole controller holds the pole far closer
to upright than CartPole's start states scatter it) otherwise makes kernels so narrow
in that coordinate that a fresh learner finds no reward to climb (CHANGELOG.md, "The
scale floor"). A coordinate whose floor is 0 keeps its proportion to the others
(scaled by their median factor): one the reset does not randomise (floored alone, a
regulation task's position would shrink against its velocity), and one the expert
leaves as it was drawn (a target, a distractor; ``jaxirl.geometry``).

:func:`init_rbf` returns only the :class:`~jaxirl.reward.RBFParams`;
:func:`init_rbf_info` returns an :class:`RBFInit` that also carries the KMeans
labels, the intrinsic dimension and the unpadded widths for reports.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import numpy as np

from jaxirl.checks import check_k, check_states, is_int, n_distinct_rows
from jaxirl.clustering import SKLEARN_THREADS, estimate_intrinsic_dim, kmeans_fit
from jaxirl.errors import UserError
from jaxirl.features import (
    LOG_SCALE_MAX,
    LOG_SCALE_MIN,
    Standardiser,
    fit_standardiser,
    poly_dim,
    standardise,
)
from jaxirl.reward import PolyParams, RBFParams
from jaxirl.width_rules import (
    DENSITY_KNN,
    MEDIAN_SUBSAMPLE,
    MIN_WIDTH,
    clamped_log_widths,
    cluster_widths,
    coverage_floors,
    median_heuristic,
    method_widths,
)

# The names from clustering and width_rules listed here are re-exported: callers
# reach them as ``widths.X``.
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

WIDTH_METHODS: tuple[str, ...] = ("fixed", "density", "cluster", "covariance", "learned")
COVERAGE: float = 0.5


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


def _device(a) -> jax.Array:
    """A host array on the device at JAX's default precision (``jnp.asarray``'s
    result, by a transfer: ``jnp.asarray`` compiles a program per shape)."""
    return jax.device_put(np.asarray(a))


def _check_method(width_method: str) -> str:
    if width_method not in WIDTH_METHODS:
        raise UserError(
            f"unknown width method {width_method!r}; valid: {', '.join(WIDTH_METHODS)}"
        )
    return width_method


def _check_rbf_args(
    x: np.ndarray,
    k: object,
    k_max: object,
    intrinsic_dim: object,
    coverage: object,
) -> tuple[int, int]:
    """Validates ``init_rbf_info``'s sizes and options; returns ``(k, k_max)``."""
    big_d = x.shape[1]
    k = check_k(k, n_distinct_rows(x))
    k_max = k if k_max is None else k_max
    if not is_int(k_max) or k_max < k:
        raise UserError(f"k_max must be an int >= K={k}; got {k_max!r}")
    if intrinsic_dim is not None and not (
        is_int(intrinsic_dim) and 1 <= intrinsic_dim <= big_d
    ):
        raise UserError(
            f"intrinsic_dim must be an int in [1, {big_d}]; got {intrinsic_dim!r}"
        )
    if not (isinstance(coverage, (int, float)) and 0.0 <= coverage < np.inf):
        raise UserError(f"coverage must be a finite number >= 0; got {coverage!r}")
    return k, k_max


def _standardiser_arrays(
    x: np.ndarray, standardiser: Standardiser | None
) -> tuple[np.ndarray, np.ndarray]:
    """``(mean [D], std [D])`` float64 of ``standardiser`` (fitted on ``x`` if None).

    Raises:
        ValueError: a dimension other than ``x``'s, a non-finite or non-positive std.
    """
    if standardiser is None:
        standardiser = fit_standardiser(x)
    mean = np.asarray(standardiser.mean, dtype=np.float64)
    std = np.asarray(standardiser.std, dtype=np.float64)
    big_d = x.shape[1]
    if mean.shape != (big_d,) or std.shape != (big_d,):
        raise UserError(
            f"standardiser has shapes mean {mean.shape}, std {std.shape}; states "
            f"have d={big_d}"
        )
    if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(std)) and np.all(std > 0)):
        raise UserError("standardiser must have finite mean and finite std > 0")
    return mean, std


def _padded_params(
    centres: np.ndarray,
    log_w: np.ndarray,
    log_chol: np.ndarray,
    units: Standardiser,
    k_max: int,
) -> RBFParams:
    """``RBFParams`` padded on the host (numpy) to ``k_max`` slots.

    Padded slots hold finite dummies (zeros) and mask 0, as ``pad_rbf`` pads; weights
    and bias start at 0.
    """
    k = centres.shape[0]
    extra = int(k_max) - k

    def padded(a: np.ndarray) -> jax.Array:  # device_put: a transfer, not a program
        return _device(np.pad(a, [(0, extra)] + [(0, 0)] * (a.ndim - 1)))

    return RBFParams(
        centres=padded(centres),
        log_widths=padded(log_w),
        log_chol=padded(log_chol),
        weights=padded(np.zeros(k)),
        bias=_device(np.float64(0.0)),
        outside=_device(np.float64(0.0)),
        mask=padded(np.ones(k)),
        standardiser=jax.tree.map(_device, units),
    )


def floored_standardiser(states: np.ndarray, floor_std: np.ndarray) -> Standardiser:
    """The expert standardiser with each std raised to at least ``floor_std [d]``.

    Equal to ``fit_standardiser(states)`` wherever the expert's own std is larger. A
    coordinate whose floor is 0 (one the reset does not randomise, a velocity that
    starts at rest; one the expert leaves as drawn, ``jaxirl.geometry``) is not
    floored: its std is scaled by the median factor ``max(std_j, floor_j) / std_j`` of
    the others, so the floor widens it with them instead of leaving it finer than they
    are (a point mass whose position is floored and whose velocity is not would be
    rewarded for standing still anywhere).
    """
    fit = fit_standardiser(states)
    floor = np.asarray(floor_std, np.float64)
    if floor.shape != fit.std.shape or not np.all(np.isfinite(floor)):
        raise UserError(f"floor_std must be finite, shape {fit.std.shape}; got {floor.shape}")
    std = np.maximum(fit.std, floor)
    floored = floor > 0
    if floored.any() and not floored.all():
        scale = np.median(std[floored] / fit.std[floored])
        std = np.where(floored, std, fit.std * scale)
    return fit._replace(std=std)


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
    covariance: bool | None = None,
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
        covariance: give the reward a full kernel shape, ``log_chol [K_max, D, D]``
            (O(D^2) memory and time a state), or none, ``log_chol [K_max, 0, 0]``:
            isotropic kernels at O(D). None: only for the ``covariance`` method. A
            sweep that stacks several methods with ``covariance`` passes True.

    Returns:
        :class:`RBFInit`; ``params`` holds jnp arrays of the default float dtype,
        weights 0, bias 0, mask 1 on the first ``k`` slots.

    Raises:
        ValueError: bad states, K out of range, unknown width method, bad
            ``k_max``, ``intrinsic_dim`` or standardiser dimension.
    """
    _check_method(width_method)
    x = check_states(states)
    k, k_max = _check_rbf_args(x, k, k_max, intrinsic_dim, coverage)
    units = Standardiser(*_standardiser_arrays(x, standardiser),
                         getattr(standardiser, "basis", None))
    z = np.asarray(standardise(units, x))

    centres, labels = kmeans_fit(z, k, seed, n_init=n_init)
    h = median_heuristic(z, seed=seed)
    sigma_cluster, counts = cluster_widths(z, centres, labels, h)
    floors = coverage_floors(centres, coverage)
    sigma_cluster = np.maximum(sigma_cluster, floors)

    if covariance is None:
        covariance = width_method == "covariance"
    elif width_method == "covariance" and not covariance:
        raise ValueError("the covariance width method needs covariance=True")
    shape_d = x.shape[1] if covariance else 0
    sigma, log_chol, dim_used, dim_source = method_widths(
        width_method, z, centres, labels, h, sigma_cluster, floors, shape_d,
        intrinsic_dim, seed, cov_eps)
    log_w = clamped_log_widths(sigma)
    diag = np.clip(
        np.diagonal(log_chol, axis1=1, axis2=2), LOG_SCALE_MIN, LOG_SCALE_MAX
    )
    shape_scale = diag.mean(axis=1) if shape_d else 0.0
    return RBFInit(
        params=_padded_params(centres, log_w, log_chol, units, k_max),
        labels=labels,
        intrinsic_dim=None if dim_used is None else int(dim_used),
        intrinsic_dim_source=dim_source,
        method=width_method,
        widths=np.exp(log_w + shape_scale),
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
    covariance: bool | None = None,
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
        covariance=covariance,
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
    mean = _device(standardiser.mean)
    std = _device(standardiser.std)
    if mean.shape != (x.shape[1],):
        raise UserError(f"standardiser has d={mean.shape}; states have d={x.shape[1]}")
    return PolyParams(
        weights=_device(np.zeros((poly_dim(x.shape[1]),), dtype=mean.dtype)),
        bias=_device(np.zeros((), dtype=mean.dtype)),
        standardiser=Standardiser(mean=mean, std=std),
    )
