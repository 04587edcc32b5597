"""The reward as a pure function of raw states, whatever its family; a Linen wrapper.

``reward(params, states)`` and ``features(params, states)`` take RAW states (``[d]`` or
``[..., d]``) and dispatch, in Python at trace time, to the family of ``params``
(``jaxirl.families``: ``RBFParams`` -> RBF, ``PolyParams`` -> polynomial features), so
one ``jax.jit`` / ``vmap`` / ``grad`` works for any. The IRL step does not dispatch: it
is built for one family.
"""

from __future__ import annotations

from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from jaxirl.families import family_of, on_states
from jaxirl.families.poly import PolyParams
from jaxirl.families.rbf import RBFParams, has_ard, pad_rbf, rbf_widths
from jaxirl.features import Standardiser

__all__ = [
    "PolyParams",
    "RBFParams",
    "RBFReward",
    "RewardParams",
    "features",
    "on_states",
    "pad_rbf",
    "rbf_widths",
    "reward",
    "state_dim",
]

RewardParams = Any  # a parameter pytree of a registered family


def state_dim(params: RewardParams) -> int:
    """State dimension ``d`` the params expect (static)."""
    return int(jnp.shape(params.standardiser.mean)[-1])


def features(params: RewardParams, states: jax.Array) -> jax.Array:
    """Feature vectors of raw states.

    Args:
        params: a family's parameters (``RBFParams``, ``PolyParams``, ...).
        states: ``[d]`` or ``[..., d]`` raw (unstandardised) states.

    Returns:
        ``[..., K_max]`` RBF features or ``[..., F]`` polynomial features.

    Raises:
        ValueError: if ``states``' last dim differs from the params' ``d``.
        TypeError: if ``params`` belongs to no registered family.
    """
    return family_of(params).features(params, states)


def reward(params: RewardParams, states: jax.Array) -> jax.Array:
    """Reward of raw states, e.g. ``weights . phi(standardise(s)) + bias``.

    Args:
        params: a family's parameters (``RBFParams``, ``PolyParams``, ...).
        states: ``[d]`` or ``[..., d]`` raw (unstandardised) states.

    Returns:
        ``[...]`` rewards (a scalar for a single ``[d]`` state).

    Raises:
        ValueError: if ``states``' last dim differs from the params' ``d``.
        TypeError: if ``params`` belongs to no registered family.
    """
    return family_of(params).reward(params, states)


_TRAINABLE = ("centres", "log_widths", "log_chol", "weights", "outside")
_CONSTANTS = ("bias", "mask", "mean", "std")


class RBFReward(nn.Module):
    """Linen wrapper around :func:`reward` for RBF parameters.

    Variables (plain dict pytrees, created without any RNG):

    * ``"params"``: ``centres [K_max, d]``, ``log_widths [K_max]``,
      ``log_chol [K_max, d, d]``, ``weights [K_max]``, ``outside []`` and, with a
      learned metric (``ard``), ``log_scales [d]``: what an optimiser trains.
    * ``"constants"``: ``bias []``, ``mask [K_max]``, ``mean [d]``, ``std [d]``:
      fixed by the host initialiser; never trained.

    Initial values come from ``init_params`` (an :class:`RBFParams`, e.g. from
    :func:`jaxirl.widths.init_rbf`); without it: centres 0, widths 1, isotropic,
    weights, bias and outside weight 0, all slots live, identity standardiser.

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
        covariance: whether ``log_chol`` is ``[k_max, dim, dim]`` (shaped kernels, the
          ``covariance`` width method's) or ``[k_max, 0, 0]`` (isotropic, what
          ``init_rbf`` gives every other width method); None: as ``init_params`` has
          it, shaped without them.
        ard: whether the kernels share a learned metric, ``log_scales [dim]``
          (``jaxirl.families.rbf.with_ard``); None: as ``init_params`` has it, none
          without them.
    """

    k_max: int
    dim: int
    init_params: RBFParams | None = None
    covariance: bool | None = None
    ard: bool | None = None

    def _ard(self) -> bool:
        if self.ard is None:
            return self.init_params is not None and has_ard(self.init_params)
        return self.ard

    def _chol_size(self) -> int:
        cov = self.covariance
        if cov is None:
            cov = self.init_params is None or jnp.shape(self.init_params.log_chol)[-1] > 0
        return self.dim if cov else 0

    @staticmethod
    def variables_from(params: RBFParams) -> dict[str, dict[str, Any]]:
        """Variables dict ``{"params": ..., "constants": ...}`` from ``params``."""
        metric = ("log_scales",) if has_ard(params) else ()
        return {
            "params": {name: jnp.asarray(getattr(params, name))
                       for name in _TRAINABLE + metric},
            "constants": {
                "bias": jnp.asarray(params.bias),
                "mask": jnp.asarray(params.mask),
                "mean": jnp.asarray(params.standardiser.mean),
                "std": jnp.asarray(params.standardiser.std),
                **({} if params.standardiser.basis is None
                   else {"basis": jnp.asarray(params.standardiser.basis)}),
            },
        }

    @classmethod
    def from_params(
        cls, params: RBFParams
    ) -> tuple[RBFReward, dict[str, dict[str, Any]]]:
        """A module sized for ``params`` and its variables dict."""
        k_max, dim = jnp.shape(params.centres)
        shaped = jnp.shape(params.log_chol)[-1] > 0
        return (cls(k_max=int(k_max), dim=int(dim), covariance=bool(shaped),
                    ard=has_ard(params)),
                cls.variables_from(params))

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
            outside=p["outside"],
            mask=c["mask"],
            standardiser=Standardiser(mean=c["mean"], std=c["std"],
                                      basis=c.get("basis")),
            **({"log_scales": p["log_scales"]} if "log_scales" in p else {}),
        )

    def _defaults(self) -> dict[str, dict[str, Any]]:
        if self.init_params is not None:
            return self.variables_from(self.init_params)
        k, d, c = self.k_max, self.dim, self._chol_size()
        return self.variables_from(
            RBFParams(
                centres=jnp.zeros((k, d)),
                log_widths=jnp.zeros((k,)),
                log_chol=jnp.zeros((k, c, c)),
                weights=jnp.zeros((k,)),
                bias=jnp.zeros(()),
                outside=jnp.zeros(()),
                mask=jnp.ones((k,)),
                standardiser=Standardiser(mean=jnp.zeros((d,)), std=jnp.ones((d,))),
                log_scales=jnp.zeros((d if self._ard() else 0,)),
            )
        )

    @nn.compact
    def __call__(self, states: jax.Array) -> jax.Array:
        """Reward of raw states ``[d]`` or ``[..., d]`` -> ``[...]``."""
        defaults = self._defaults()
        shapes = {
            "centres": (self.k_max, self.dim),
            "log_widths": (self.k_max,),
            "log_chol": (self.k_max, self._chol_size(), self._chol_size()),
            "weights": (self.k_max,),
            "bias": (),
            "outside": (),
            "mask": (self.k_max,),
            "mean": (self.dim,),
            "std": (self.dim,),
            "basis": (self.dim, self.dim),
            "log_scales": (self.dim,),
        }
        values: dict[str, dict[str, Any]] = {"params": {}, "constants": {}}
        basis = ()  # a standardiser's basis: in init_params, or in the variables given
        if "basis" in defaults["constants"] or self.has_variable("constants", "basis"):
            basis = ("basis",)
            defaults["constants"].setdefault("basis", jnp.eye(self.dim))
        metric = ("log_scales",) if self._ard() else ()
        for col, names in (("params", _TRAINABLE + metric),
                           ("constants", _CONSTANTS + basis)):
            for name in names:
                if name not in defaults[col]:
                    raise ValueError(f"RBFReward(ard=True) needs init_params with a "
                                     f"metric (with_ard), or none; {name} is missing")
                init = defaults[col][name]
                if init.shape != shapes[name]:
                    raise ValueError(
                        f"RBFReward init_params.{name} has shape {init.shape}; "
                        f"expected {shapes[name]} for k_max={self.k_max}, "
                        f"dim={self.dim}"
                    )
                values[col][name] = self.variable(col, name, lambda v=init: v).value
        return reward(self.to_params(values), states)
