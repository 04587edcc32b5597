"""Reward models: parameter pytrees, the pure ``reward`` function, a Linen wrapper.

``reward(params, states)`` takes RAW states (``[d]`` or ``[..., d]``),
standardises them with the expert standardiser stored in ``params`` and
returns ``weights . phi(z) + bias``. It dispatches on the params type in Python
at trace time (``RBFParams`` -> RBF features, ``PolyParams`` -> polynomial
features), so one ``jax.jit`` / ``vmap`` / ``grad`` works for either.

``bias`` is a constant offset the IRL loop never trains: the feature-matching
loss ``E_policy[R] - E_expert[R]`` has gradient ``1 - 1 = 0`` in it. It lets a
constant-reward control share shapes with a learned reward (weights 0,
bias 1).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp

from jaxirl.checks import is_int
from jaxirl.features import (
    LOG_SCALE_MAX,
    LOG_SCALE_MIN,
    Standardiser,
    poly_dim,
    poly_features,
    rbf_features,
    standardise,
)

__all__ = [
    "PolyParams",
    "RBFParams",
    "RBFReward",
    "RewardParams",
    "features",
    "pad_rbf",
    "rbf_widths",
    "reward",
    "state_dim",
]


class RBFParams(NamedTuple):
    """Parameters of an RBF reward (a pytree; every leaf an array).

    Attributes:
        centres: ``[K_max, d]`` centres in standardised units.
        log_widths: ``[K_max]`` log isotropic scales (clamped to ``[-7, 7]`` in
            use).
        log_chol: ``[K_max, d, d]`` Cholesky parametrisation of the kernel shape
            (see :mod:`jaxirl.features`); zeros for isotropic kernels.
        weights: ``[K_max]`` reward weights (unconstrained sign).
        bias: ``[]`` constant offset, never trained.
        mask: ``[K_max]`` 1 for live centres, 0 for padding.
        standardiser: expert :class:`~jaxirl.features.Standardiser`
            (``mean [d]``, ``std [d]``).
    """

    centres: jax.Array
    log_widths: jax.Array
    log_chol: jax.Array
    weights: jax.Array
    bias: jax.Array
    mask: jax.Array
    standardiser: Standardiser


class PolyParams(NamedTuple):
    """Parameters of the polynomial baseline reward (a pytree).

    Attributes:
        weights: ``[F]``, ``F = d + d(d+1)/2`` (order of
            :func:`jaxirl.features.poly_terms`).
        bias: ``[]`` constant offset, never trained.
        standardiser: expert standardiser (``mean [d]``, ``std [d]``).
    """

    weights: jax.Array
    bias: jax.Array
    standardiser: Standardiser


RewardParams = RBFParams | PolyParams


def state_dim(params: RewardParams) -> int:
    """State dimension ``d`` the params expect (static)."""
    return int(jnp.shape(params.standardiser.mean)[-1])


def _check_dims(params: RewardParams, states: jax.Array) -> None:
    if not isinstance(params, RBFParams | PolyParams):
        raise TypeError(
            f"params must be RBFParams or PolyParams; got {type(params).__name__}"
        )
    d = state_dim(params)
    if jnp.ndim(states) == 0:
        raise ValueError(f"states must have shape [d] or [..., d] with d={d}; got []")
    if jnp.shape(states)[-1] != d:
        raise ValueError(
            f"state dimension mismatch: params expect d={d} but states have shape "
            f"{jnp.shape(states)} (last dim {jnp.shape(states)[-1]})"
        )
    if isinstance(params, RBFParams) and jnp.shape(params.centres)[-1] != d:
        raise ValueError(
            f"RBFParams inconsistent: centres {jnp.shape(params.centres)} but "
            f"standardiser has d={d}"
        )
    if isinstance(params, PolyParams) and jnp.shape(params.weights)[-1] != poly_dim(d):
        raise ValueError(
            f"PolyParams inconsistent: weights {jnp.shape(params.weights)} but "
            f"d={d} needs F={poly_dim(d)}"
        )


def _features_one(params: RewardParams, z: jax.Array) -> jax.Array:
    if isinstance(params, RBFParams):
        return rbf_features(
            z, params.centres, params.log_widths, params.log_chol, params.mask
        )
    if isinstance(params, PolyParams):
        return poly_features(z)
    raise TypeError(
        f"params must be RBFParams or PolyParams; got {type(params).__name__}"
    )


def features(params: RewardParams, states: jax.Array) -> jax.Array:
    """Feature vectors of raw states.

    Args:
        params: ``RBFParams`` or ``PolyParams``.
        states: ``[d]`` or ``[..., d]`` raw (unstandardised) states.

    Returns:
        ``[..., K_max]`` RBF features or ``[..., F]`` polynomial features.

    Raises:
        ValueError: if ``states``' last dim differs from the params' ``d``.
    """
    _check_dims(params, states)
    states = jnp.asarray(states)
    lead = states.shape[:-1]
    z = standardise(params.standardiser, states.reshape((-1, states.shape[-1])))
    phi = jax.vmap(lambda zi: _features_one(params, zi))(z)
    return phi.reshape(lead + phi.shape[-1:])


def reward(params: RewardParams, states: jax.Array) -> jax.Array:
    """Reward of raw states: ``weights . phi(standardise(s)) + bias``.

    Args:
        params: ``RBFParams`` or ``PolyParams``.
        states: ``[d]`` or ``[..., d]`` raw (unstandardised) states.

    Returns:
        ``[...]`` rewards (a scalar for a single ``[d]`` state).

    Raises:
        ValueError: if ``states``' last dim differs from the params' ``d``.
    """
    phi = features(params, states)
    return phi @ params.weights + params.bias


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
    diag = jnp.clip(
        jnp.diagonal(params.log_chol, axis1=-2, axis2=-1), LOG_SCALE_MIN, LOG_SCALE_MAX
    )
    widths = jnp.exp(lw + diag.mean(axis=-1))
    return jnp.where(params.mask > 0, widths, 0.0)


_TRAINABLE = ("centres", "log_widths", "log_chol", "weights")
_CONSTANTS = ("bias", "mask", "mean", "std")


class RBFReward(nn.Module):
    """Linen wrapper around :func:`reward` for RBF parameters.

    Variables (plain dict pytrees, created without any RNG):

    * ``"params"``: ``centres [K_max, d]``, ``log_widths [K_max]``,
      ``log_chol [K_max, d, d]``, ``weights [K_max]``: what an optimiser trains.
    * ``"constants"``: ``bias []``, ``mask [K_max]``, ``mean [d]``, ``std [d]``:
      fixed by the host initialiser; never trained.

    Initial values come from ``init_params`` (an :class:`RBFParams`, e.g. from
    :func:`jaxirl.widths.init_rbf`); without it: centres 0, widths 1, isotropic,
    weights 0, bias 0, all slots live, identity standardiser.

    Standalone::

        module, variables = RBFReward.from_params(rbf_params)
        r = module.apply(variables, states)          # [...]

    Inside a bigger Flax model, declare it as a submodule and pass the
    ``"constants"`` collection along with ``"params"``::

        class Model(nn.Module):
            p0: RBFParams
            @nn.compact
            def __call__(self, s):
                r = RBFReward(k_max=K, dim=d, init_params=self.p0, name="reward")(s)
                return nn.Dense(1)(s)[..., 0] + r

        variables = Model(p0).init(jax.random.key(0), s)   # key only for Dense
        grads = jax.grad(lambda p: Model(p0).apply(
            {"params": p, "constants": variables["constants"]}, s).sum()
        )(variables["params"])

    To load other values into an existing tree use
    :meth:`RBFReward.variables_from`: ``v = RBFReward.variables_from(p)``, then
    ``variables["params"]["reward"] = v["params"]`` and
    ``variables["constants"]["reward"] = v["constants"]``;
    :meth:`RBFReward.to_params` maps a sub-tree back to ``RBFParams``.
    ``init_params`` holds arrays, so a module carrying it is not hashable: close
    over the module (``jax.jit(model.apply)``), don't pass it as a static arg.

    Attributes:
        k_max: number of centre slots ``K_max``.
        dim: state dimension ``d``.
        init_params: optional initial values (shapes ``[k_max, dim]`` etc.).
    """

    k_max: int
    dim: int
    init_params: RBFParams | None = None

    @staticmethod
    def variables_from(params: RBFParams) -> dict[str, dict[str, Any]]:
        """Variables dict ``{"params": ..., "constants": ...}`` from ``params``."""
        return {
            "params": {name: jnp.asarray(getattr(params, name)) for name in _TRAINABLE},
            "constants": {
                "bias": jnp.asarray(params.bias),
                "mask": jnp.asarray(params.mask),
                "mean": jnp.asarray(params.standardiser.mean),
                "std": jnp.asarray(params.standardiser.std),
            },
        }

    @classmethod
    def from_params(
        cls, params: RBFParams
    ) -> tuple[RBFReward, dict[str, dict[str, Any]]]:
        """A module sized for ``params`` and its variables dict."""
        k_max, dim = jnp.shape(params.centres)
        return cls(k_max=int(k_max), dim=int(dim)), cls.variables_from(params)

    @staticmethod
    def to_params(variables: dict[str, dict[str, Any]]) -> RBFParams:
        """Inverse of :meth:`variables_from`."""
        p, c = variables["params"], variables["constants"]
        return RBFParams(
            centres=p["centres"],
            log_widths=p["log_widths"],
            log_chol=p["log_chol"],
            weights=p["weights"],
            bias=c["bias"],
            mask=c["mask"],
            standardiser=Standardiser(mean=c["mean"], std=c["std"]),
        )

    def _defaults(self) -> dict[str, dict[str, Any]]:
        if self.init_params is not None:
            return self.variables_from(self.init_params)
        k, d = self.k_max, self.dim
        return self.variables_from(
            RBFParams(
                centres=jnp.zeros((k, d)),
                log_widths=jnp.zeros((k,)),
                log_chol=jnp.zeros((k, d, d)),
                weights=jnp.zeros((k,)),
                bias=jnp.zeros(()),
                mask=jnp.ones((k,)),
                standardiser=Standardiser(mean=jnp.zeros((d,)), std=jnp.ones((d,))),
            )
        )

    @nn.compact
    def __call__(self, states: jax.Array) -> jax.Array:
        """Reward of raw states ``[d]`` or ``[..., d]`` -> ``[...]``."""
        defaults = self._defaults()
        shapes = {
            "centres": (self.k_max, self.dim),
            "log_widths": (self.k_max,),
            "log_chol": (self.k_max, self.dim, self.dim),
            "weights": (self.k_max,),
            "bias": (),
            "mask": (self.k_max,),
            "mean": (self.dim,),
            "std": (self.dim,),
        }
        values: dict[str, dict[str, Any]] = {"params": {}, "constants": {}}
        for col, names in (("params", _TRAINABLE), ("constants", _CONSTANTS)):
            for name in names:
                init = defaults[col][name]
                if init.shape != shapes[name]:
                    raise ValueError(
                        f"RBFReward init_params.{name} has shape {init.shape}; "
                        f"expected {shapes[name]} for k_max={self.k_max}, "
                        f"dim={self.dim}"
                    )
                values[col][name] = self.variable(col, name, lambda v=init: v).value
        return reward(self.to_params(values), states)
