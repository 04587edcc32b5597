"""The RBF reward family: ``R(s) = w . phi(z) + b + o (1 - max_k phi_k(z))``, ``z`` the
standardised state (docs/method.md).

Isotropic and covariance-aware kernels share one parametrisation (see
``jaxirl.features``); K is padded to ``K_max`` with a mask, so one compiled step serves
every K and width method. ``bias`` is a constant offset, trained with the weights only
with absorbing states (``Hparams.absorbing``; without them the feature-matching loss
has gradient ``1 - 1 = 0`` in it); it also lets a constant-reward control share shapes
with a learned reward (weights 0, bias 1).

``outside`` weighs one more feature, ``1 - max_k phi_k``: 0 at a centre, 1 far from
every kernel. Without it a state outside every kernel's reach earns the bias whatever
the weights learned, which is more than the states near a centre of negative weight:
a fresh policy was then paid to leave the expert's states (on a balanced pole, to drop
it). Its weight learns by feature matching like the others (``Hparams.outside``), and
falls while the policy's states lie further from the kernels than the expert's. With
absorbing states it stays 0 by default: the learned constant already prices leaving
(by ending the episode), and the two together paid a policy to end its episodes or
never explore (MountainCar-v0, whose expert ends its episodes at the goal).

``log_scales`` (``[d]``, or ``[0]``: none) is a metric every kernel shares: the
standardised coordinate ``j`` is divided by ``exp(log_scales_j)`` before any distance
is taken (automatic relevance determination). Learned with the centres and widths by
the same gradient (``with_ard``; ``--ard``), a coordinate along which the expert and the
policy differ shrinks and one along which both spread alike (a joint angle when the
reward is the fingertip's distance to a target) stretches, so that the kernels become
functions of the coordinates the demonstrations single out.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxirl.checks import is_int
from jaxirl.families.base import RewardFamily, standardised_rows
from jaxirl.features import (LOG_SCALE_MAX, LOG_SCALE_MIN, Standardiser, basis_meta,
                             rbf_features, template_standardiser)


class RBFParams(NamedTuple):
    """Parameters of an RBF reward (a pytree; every leaf an array).

    Attributes:
        centres: ``[K_max, d]`` centres in standardised units.
        log_widths: ``[K_max]`` log isotropic scales (clamped to ``[-7, 7]`` in
            use).
        log_chol: ``[K_max, d, d]`` Cholesky parametrisation of the kernel shape
            (see :mod:`jaxirl.features`), or ``[K_max, 0, 0]``: isotropic kernels,
            O(d) a state (``jaxirl.widths.init_rbf``'s ``covariance``).
        weights: ``[K_max]`` reward weights (unconstrained sign).
        bias: ``[]`` constant offset (trained only with ``Hparams.absorbing``).
        outside: ``[]`` weight of the outside feature ``1 - max_k phi_k`` (trained only
            with ``Hparams.outside``).
        mask: ``[K_max]`` 1 for live centres, 0 for padding.
        standardiser: expert :class:`~jaxirl.features.Standardiser`
            (``mean [d]``, ``std [d]``).
        log_scales: ``[d]`` log scales of the standardised coordinates, shared by
            every kernel (``with_ard``; clamped to ``+- ARD_LOG_RANGE``), or ``[0]``
            (the default): none.
    """

    centres: jax.Array
    log_widths: jax.Array
    log_chol: jax.Array
    weights: jax.Array
    bias: jax.Array
    outside: jax.Array
    mask: jax.Array
    standardiser: Standardiser
    log_scales: Any = np.zeros((0,), np.float32)


# A coordinate's scale stays within 1/20 and 20 times the standardised unit: as far as
# the expert geometry stretches what no action moves (jaxirl.geometry).
ARD_LOG_RANGE = float(np.log(20.0))


def with_ard(params: RBFParams) -> RBFParams:
    """``params`` with a learned metric over the standardised coordinates, all scales
    1 (the same reward)."""
    d = jnp.shape(params.centres)[-1]
    return params._replace(log_scales=jnp.zeros((d,), jnp.float32))


def has_ard(params: RBFParams) -> bool:
    """Whether ``params`` carry a learned metric (``with_ard``)."""
    return bool(jnp.shape(params.log_scales)[-1])


def features(params: RBFParams, states: jax.Array) -> jax.Array:
    """``[..., K_max]`` RBF features of raw states ``[d]`` or ``[..., d]``."""
    z, lead = standardised_rows(params.standardiser, states)
    if jnp.shape(params.centres)[-1] != z.shape[-1]:
        raise ValueError(
            f"RBFParams inconsistent: centres {jnp.shape(params.centres)} but "
            f"standardiser has d={z.shape[-1]}"
        )
    centres = params.centres
    if has_ard(params):
        inv = jnp.exp(-jnp.clip(params.log_scales, -ARD_LOG_RANGE, ARD_LOG_RANGE))
        z, centres = z * inv, centres * inv
    phi = jax.vmap(
        lambda zi: rbf_features(
            zi, centres, params.log_widths, params.log_chol, params.mask
        )
    )(z)
    return phi.reshape(lead + phi.shape[-1:])


def reward(params: RBFParams, states: jax.Array) -> jax.Array:
    """``[...]`` reward ``weights . phi + bias + outside (1 - max phi)`` of raw states
    ``[..., d]`` (masked slots' features are 0, so the max is over live centres)."""
    phi = features(params, states)
    return (phi @ params.weights + params.bias
            + params.outside * (1.0 - phi.max(-1, initial=0.0)))


def pad_rbf(params: RBFParams, k_max: int) -> RBFParams:
    """Pad an RBF reward from ``K`` to ``k_max`` centres.

    Padded slots get mask 0, weight 0 and finite dummies (centre 0, log-width 0,
    log_chol 0); the reward is unchanged.

    Args:
        params: ``RBFParams`` with ``K`` slots.
        k_max: target number of slots, ``>= K``.

    Returns:
        ``RBFParams`` with ``K_max = k_max`` slots.
    """
    k = jnp.shape(params.centres)[0]
    if not is_int(k_max) or k_max < k:
        raise ValueError(f"k_max must be an int >= K={k}; got {k_max!r}")
    extra = int(k_max) - k

    def pad(x: jax.Array) -> jax.Array:
        x = jnp.asarray(x)
        widths = [(0, extra)] + [(0, 0)] * (x.ndim - 1)
        return jnp.pad(x, widths)

    return params._replace(
        centres=pad(params.centres),
        log_widths=pad(params.log_widths),
        log_chol=pad(params.log_chol),
        weights=pad(params.weights),
        mask=pad(params.mask),
    )


def rbf_widths(params: RBFParams) -> jax.Array:
    """Effective isotropic width of each centre, for reports.

    ``sigma_eff_i = det(Sigma_i)^(1 / (2d)) = exp(log_width_i) * det(L_i)^(1/d)``,
    the geometric mean of the kernel's principal standard deviations, in
    standardised units, with the same clamps the features use. For isotropic
    kernels this is ``exp(log_width_i)``.

    Args:
        params: ``RBFParams``.

    Returns:
        ``[K_max]`` widths; 0 for masked slots.
    """
    lw = jnp.clip(params.log_widths, LOG_SCALE_MIN, LOG_SCALE_MAX)
    if jnp.shape(params.log_chol)[-1]:
        diag = jnp.clip(jnp.diagonal(params.log_chol, axis1=-2, axis2=-1),
                        LOG_SCALE_MIN, LOG_SCALE_MAX)
        lw = lw + diag.mean(axis=-1)
    widths = jnp.exp(lw)
    return jnp.where(params.mask > 0, widths, 0.0)


def _labels(params: RBFParams) -> RBFParams:
    """Weights (and the bias) by SGD, centres and log widths by Adam, the rest fixed."""
    return RBFParams(
        centres="shape",
        log_widths="shape",
        log_chol="frozen",
        weights="weights",
        bias="weights",
        outside="weights",
        mask="frozen",
        standardiser=jax.tree.map(lambda _: "frozen", params.standardiser),
        log_scales="shape",
    )


def _mask_grads(grads: RBFParams, hp) -> RBFParams:
    """Widths and the metric move only with ``hp.width_mask``, centres only with
    ``hp.centre_mask``, the bias only with ``hp.absorbing``, the outside weight only with
    ``hp.outside``."""
    grads = grads._replace(
        log_widths=grads.log_widths * hp.width_mask,
        centres=grads.centres * hp.centre_mask,
        bias=grads.bias * hp.absorbing,
        outside=grads.outside * hp.outside,
    )
    if has_ard(grads):
        grads = grads._replace(log_scales=grads.log_scales * hp.width_mask)
    return grads


def _penalties(params: RBFParams, init: RBFParams, hp):
    """``l2 ||w||^2`` and ``width_reg (||log sigma - log sigma_0||^2 + ||log s||^2)``
    (live slots; ``log s`` the metric's scales, none without one)."""
    dev = (params.log_widths - init.log_widths) * params.mask
    widths = jnp.sum(dev**2)
    if has_ard(params):
        widths = widths + jnp.sum(params.log_scales**2)
    return (hp.l2 * jnp.sum(params.weights**2), hp.width_reg * widths)


def _project(params: RBFParams, init: RBFParams, hp) -> RBFParams:
    """Log widths stay within ``log sigma_0 +- hp.log_width_range``, the metric's log
    scales within ``+- ARD_LOG_RANGE``."""
    lo = init.log_widths - hp.log_width_range
    hi = init.log_widths + hp.log_width_range
    params = params._replace(log_widths=jnp.clip(params.log_widths, lo, hi))
    if has_ard(params):
        params = params._replace(
            log_scales=jnp.clip(params.log_scales, -ARD_LOG_RANGE, ARD_LOG_RANGE))
    return params


def _meta(params: RBFParams) -> dict:
    k_max, d = jnp.shape(params.centres)
    return {"state_dim": int(d), "k_max": int(k_max),
            "covariance": int(jnp.shape(params.log_chol)[-1] > 0),
            **basis_meta(params.standardiser),
            **({"ard": 1} if has_ard(params) else {})}


def _template(meta: dict) -> RBFParams:
    k, d, f32 = int(meta["k_max"]), int(meta["state_dim"]), jnp.float32
    shape_d = d if meta.get("covariance", 1) else 0  # saved before: always shaped
    return RBFParams(
        centres=jnp.zeros((k, d), f32),
        log_widths=jnp.zeros((k,), f32),
        log_chol=jnp.zeros((k, shape_d, shape_d), f32),
        weights=jnp.zeros((k,), f32),
        bias=jnp.zeros((), f32),
        outside=jnp.zeros((), f32),
        mask=jnp.zeros((k,), f32),
        standardiser=template_standardiser(meta, d),
        log_scales=jnp.zeros((d if meta.get("ard") else 0,), f32),
    )


RBF = RewardFamily(
    name="rbf",
    params_type=RBFParams,
    reward=reward,
    features=features,
    labels=_labels,
    mask_grads=_mask_grads,
    penalties=_penalties,
    project=_project,
    offset=lambda p: p.bias,
    report=lambda p: {"widths": rbf_widths(p)},
    meta=_meta,
    template=_template,
)
