"""The polynomial baseline family (Baimukashev et al.): ``R(s) = w . psi(z) + b``.

``psi`` holds every monomial of the standardised state ``z`` up to degree 2, constant
excluded (``jaxirl.features.poly_features``): the first and second moments.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxirl.families.base import RewardFamily, standardised_rows
from jaxirl.features import (Standardiser, basis_meta, poly_dim, poly_features,
                             template_standardiser)


class PolyParams(NamedTuple):
    """Parameters of the polynomial baseline reward (a pytree).

    Attributes:
        weights: ``[F]``, ``F = d + d(d+1)/2`` (order of
            :func:`jaxirl.features.poly_terms`).
        bias: ``[]`` constant offset (trained only with ``Hparams.absorbing``).
        standardiser: expert standardiser (``mean [d]``, ``std [d]``).
    """

    weights: jax.Array
    bias: jax.Array
    standardiser: Standardiser


def features(params: PolyParams, states: jax.Array) -> jax.Array:
    """``[..., F]`` polynomial features of raw states ``[d]`` or ``[..., d]``."""
    z, lead = standardised_rows(params.standardiser, states)
    d = z.shape[-1]
    if jnp.shape(params.weights)[-1] != poly_dim(d):
        raise ValueError(
            f"PolyParams inconsistent: weights {jnp.shape(params.weights)} but "
            f"d={d} needs F={poly_dim(d)}"
        )
    phi = jax.vmap(poly_features)(z)
    return phi.reshape(lead + phi.shape[-1:])


def reward(params: PolyParams, states: jax.Array) -> jax.Array:
    """``[...]`` reward ``weights . psi + bias`` of raw states ``[..., d]``."""
    return features(params, states) @ params.weights + params.bias


def _template(meta: dict) -> PolyParams:
    d, f32 = int(meta["state_dim"]), jnp.float32
    return PolyParams(
        weights=jnp.zeros((poly_dim(d),), f32),
        bias=jnp.zeros((), f32),
        standardiser=template_standardiser(meta, d),
    )


POLY = RewardFamily(
    name="poly",
    params_type=PolyParams,
    reward=reward,
    features=features,
    labels=lambda p: PolyParams("weights", "weights",
                                jax.tree.map(lambda _: "frozen", p.standardiser)),
    mask_grads=lambda grads, hp: grads._replace(bias=grads.bias * hp.absorbing),
    penalties=lambda p, init, hp: (hp.l2 * jnp.sum(p.weights**2),),
    project=lambda p, init, hp: p,
    report=lambda p: {},
    meta=lambda p: {"state_dim": int(jnp.shape(p.standardiser.mean)[-1]),
                    **basis_meta(p.standardiser)},
    template=_template,
    offset=lambda p: p.bias,
)
