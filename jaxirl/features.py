"""Reward features: standardisation, radial basis functions, polynomials.

Everything here except :func:`fit_standardiser` is pure, jittable JAX that
handles ONE state; batch with ``jax.vmap`` (or use the ``*_batch`` helpers).

RBF parametrisation (one compiled function serves all five width methods)::

    Sigma_i = exp(2 * log_widths_i) * L_i L_i^T
    L_i     = tril(log_chol_i, -1) + diag(exp(diag(log_chol_i)))
    q_i(z)  = (z - c_i)^T Sigma_i^{-1} (z - c_i)
            = ||L_i^{-1} (z - c_i)||^2 / exp(2 * log_widths_i)
    phi_i   = exp(-q_i / 2)                      (0 for masked slots)

``log_chol = 0`` gives ``L = I``, the isotropic kernel
``exp(-||z - c||^2 / (2 sigma^2))`` with ``sigma = exp(log_width)``; the
covariance-aware kernel puts ``chol(Cov_i)`` (diagonal logged) into
``log_chol`` and ``log_widths = 0``. A ``log_chol`` of shape ``[K_max, 0, 0]`` is
the isotropic kernel with no shape at all: the same values, at O(d) a state and
centre instead of the triangular solve's O(d^2).

Numerical safety (values AND gradients finite for every finite input):

* ``log_widths`` and the diagonal of ``log_chol`` are clamped to
  ``[LOG_SCALE_MIN, LOG_SCALE_MAX] = [-7, 7]`` (a scale factor in
  ``[9.1e-4, 1.1e3]`` in standardised units), so a width can neither collapse to
  0 nor blow up. Outside the range the clamp's gradient is 0.
* Differences ``z - c`` are clipped to ``+-DIFF_MAX = 1e8``; beyond that every
  kernel is exactly 0 anyway, so the value is unchanged.
* ``q`` is clamped to ``Q_MAX = 2000``; ``exp(-1000)`` is exactly 0 even in
  float64, so the value is unchanged and far-away gradients are exactly 0.
* Masked slots get finite dummy parameters (centre 0, log-scales 0) before the
  maths and their ``phi`` is zeroed with ``jnp.where``: their gradients are
  exactly 0, never NaN.
"""

from __future__ import annotations

from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "DIFF_MAX",
    "LOG_SCALE_MAX",
    "LOG_SCALE_MIN",
    "Q_MAX",
    "STD_FLOOR",
    "Standardiser",
    "chol_factor",
    "fit_standardiser",
    "poly_dim",
    "poly_features",
    "poly_features_batch",
    "poly_terms",
    "rbf_features",
    "rbf_features_batch",
    "standardise",
]

LOG_SCALE_MIN: float = -7.0
LOG_SCALE_MAX: float = 7.0
DIFF_MAX: float = 1e8
Q_MAX: float = 2000.0
STD_FLOOR: float = 1e-6


class Standardiser(NamedTuple):
    """Affine map ``z = ((x - mean) / std) @ basis`` fitted on expert states.

    Attributes:
        mean: ``[d]`` expert state mean.
        std: ``[d]`` expert state standard deviation, floored at ``STD_FLOOR``.
        basis: ``[d, d]`` linear map of the standardised state (symmetric where a
            geometry makes it: ``jaxirl.geometry``), or None: the identity.
    """

    mean: jax.Array
    std: jax.Array
    basis: jax.Array | None = None


def fit_standardiser(states: np.ndarray) -> Standardiser:
    """Fit a :class:`Standardiser` on the host.

    Args:
        states: ``[N, d]`` raw (expert) states, finite.

    Returns:
        ``Standardiser`` holding numpy float64 arrays ``mean [d]`` and
        ``std [d]`` (population std, ``ddof=0``, floored at ``STD_FLOOR`` so a
        constant dimension does not divide by 0).
    """
    x = np.asarray(states, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] == 0:
        raise ValueError(f"states must be a non-empty [N, d] array; got {x.shape}")
    mean = x.mean(axis=0)
    std = np.maximum(x.std(axis=0), STD_FLOOR)
    return Standardiser(mean=mean, std=std)


def standardise(std: Standardiser, x: jax.Array) -> jax.Array:
    """Apply a standardiser.

    Args:
        std: the :class:`Standardiser` (``mean [d]``, ``std [d]``).
        x: ``[..., d]`` raw states.

    Returns:
        ``[..., d]`` standardised states ``(x - mean) / std`` (times ``basis``).
    """
    z = (x - std.mean) / std.std
    return z if std.basis is None else z @ std.basis


def basis_meta(std: Standardiser) -> dict:
    """What a saved reward's ``meta`` records of ``std``: ``{"basis": 1}`` where it
    has a basis, else nothing (the files of a reward without one stay as they were)."""
    return {} if std.basis is None else {"basis": 1}


def template_standardiser(meta: dict, d: int) -> Standardiser:
    """An identity ``Standardiser`` of ``d`` float32 coordinates shaped as a saved
    reward's ``meta`` says (``basis_meta``): what a checkpoint restores into."""
    f32 = jnp.float32
    basis = jnp.eye(d, dtype=f32) if meta.get("basis") else None
    return Standardiser(jnp.zeros((d,), f32), jnp.ones((d,), f32), basis)


def forward_substitution(lower: jax.Array, b: jax.Array) -> jax.Array:
    """Solves ``lower @ y = b`` for a lower-triangular ``[d, d]`` matrix, ``b [d]``.

    Written out row by row (d is the small state dimension) instead of
    ``jax.scipy.linalg.solve_triangular``: batched over thousands of states that lowers
    to XLA:CPU's batched triangular-solve kernel, and an IRL epoch over 40,000 expert
    states hung inside a computation using it on a 2-core CPU, as the batched QR
    kernel did (see ``envs/_process.py``).
    """
    d = b.shape[-1]
    ys = []
    for i in range(d):
        acc = b[i]
        for j in range(i):
            acc = acc - lower[i, j] * ys[j]
        ys.append(acc / lower[i, i])
    return jnp.stack(ys)


def chol_factor(log_chol: jax.Array) -> jax.Array:
    """Lower-triangular factor ``L`` from its unconstrained parametrisation.

    Args:
        log_chol: ``[..., d, d]``; strictly-lower part is ``L``'s strictly-lower
            part, diagonal is ``log`` of ``L``'s (positive) diagonal, upper part
            ignored. The log-diagonal is clamped to ``[LOG_SCALE_MIN,
            LOG_SCALE_MAX]``.

    Returns:
        ``[..., d, d]`` lower-triangular ``L`` with positive diagonal.
    """
    diag = jnp.clip(
        jnp.diagonal(log_chol, axis1=-2, axis2=-1), LOG_SCALE_MIN, LOG_SCALE_MAX
    )
    lower = jnp.tril(log_chol, -1)
    return lower + jnp.exp(diag)[..., :, None] * jnp.eye(log_chol.shape[-1])


def rbf_features(
    z: jax.Array,
    centres: jax.Array,
    log_widths: jax.Array,
    log_chol: jax.Array,
    mask: jax.Array,
) -> jax.Array:
    """RBF features of ONE standardised state.

    Args:
        z: ``[d]`` standardised state.
        centres: ``[K_max, d]`` centres (standardised units).
        log_widths: ``[K_max]`` log of the isotropic scale ``sigma_i``.
        log_chol: ``[K_max, d, d]`` unconstrained Cholesky parametrisation (see
            module docstring), or ``[K_max, 0, 0]`` for isotropic kernels.
        mask: ``[K_max]`` 1 for live centres, 0 for padding (float or bool).

    Returns:
        ``[K_max]`` features ``phi_i(z)`` in ``[0, 1]``; exactly 0 for masked
        slots.
    """
    k_max, d = centres.shape
    chex.assert_shape(z, (d,))
    chex.assert_shape(log_widths, (k_max,))
    shaped = log_chol.shape[-1] > 0
    chex.assert_shape(log_chol, (k_max, d, d) if shaped else (k_max, 0, 0))
    chex.assert_shape(mask, (k_max,))
    live = mask > 0
    # Finite dummies in masked slots, so the (discarded) maths stays finite.
    c = jnp.where(live[:, None], centres, 0.0)
    lw = jnp.where(live, log_widths, 0.0)
    lw = jnp.clip(lw, LOG_SCALE_MIN, LOG_SCALE_MAX)
    diff = jnp.clip(z[None, :] - c, -DIFF_MAX, DIFF_MAX)  # [K_max, d]
    if shaped:
        lc = jnp.where(live[:, None, None], log_chol, 0.0)
        diff = jax.vmap(forward_substitution)(chol_factor(lc), diff)  # L^-1 (z - c)
    y = diff * jnp.exp(-lw)[:, None]
    q = jnp.minimum(jnp.sum(y * y, axis=-1), Q_MAX)  # [K_max]
    phi = jnp.exp(-0.5 * q)
    return jnp.where(live, phi, 0.0)


def rbf_features_batch(
    z: jax.Array,
    centres: jax.Array,
    log_widths: jax.Array,
    log_chol: jax.Array,
    mask: jax.Array,
) -> jax.Array:
    """:func:`rbf_features` vmapped over a batch ``z [B, d] -> [B, K_max]``."""
    return jax.vmap(rbf_features, in_axes=(0, None, None, None, None))(
        z, centres, log_widths, log_chol, mask
    )


def poly_dim(d: int) -> int:
    """Number of degree-1 and degree-2 monomials in ``d`` variables."""
    return d + d * (d + 1) // 2


def poly_terms(d: int) -> list[tuple[int, ...]]:
    """Index tuples of :func:`poly_features`, in output order.

    ``[(0,), ..., (d-1,), (0, 0), (0, 1), ..., (0, d-1), (1, 1), ..., (d-1, d-1)]``:
    the linear terms, then the products ``z_i z_j`` with ``i <= j`` in row-major
    upper-triangle order.
    """
    rows, cols = np.triu_indices(d)
    return [(i,) for i in range(d)] + [(int(i), int(j)) for i, j in zip(rows, cols)]


def poly_features(z: jax.Array) -> jax.Array:
    """Polynomial features of ONE standardised state (Baimukashev et al.).

    Args:
        z: ``[d]`` standardised state.

    Returns:
        ``[F]`` with ``F = d + d(d+1)/2``: ``z_0..z_{d-1}`` then ``z_i z_j`` for
        ``i <= j`` in row-major order (see :func:`poly_terms`); no constant.
    """
    chex.assert_rank(z, 1)
    d = z.shape[0]
    rows, cols = np.triu_indices(d)
    return jnp.concatenate([z, z[rows] * z[cols]])


def poly_features_batch(z: jax.Array) -> jax.Array:
    """:func:`poly_features` vmapped over ``z [B, d] -> [B, F]``."""
    return jax.vmap(poly_features)(z)
