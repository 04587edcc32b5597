"""A small MLP reward of the standardised state (AIRL's state-only ``g(s)``), a family.

``R(s) = MLP(clip(z))``, ``z = (s - mean) / std`` with the expert's statistics, a Linen
``MLP`` (``hidden_sizes`` ReLU layers, one linear output). AIRL
(``jaxirl.adversarial``) trains it; as a ``RewardFamily`` it is what a fresh policy is
trained on (the frozen IRL step of ``jaxirl.irl``, so evaluation, saved rewards,
``jaxirl.reward``, correlations and EPIC take it like any other family). The family
itself never moves it: every leaf is labelled ``"frozen"`` for the feature-matching
update, and its one "feature" is the reward itself (``gap = |E_expert R - E_policy
R|``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp

from jaxirl.families.base import RewardFamily, standardised_rows
from jaxirl.features import Standardiser

# Standardised inputs are clipped to +-Z_CLIP: a fallen seals CartPole drifts without
# bound, and an MLP extrapolates linearly.
Z_CLIP = 10.0


class MLP(nn.Module):
    """``hidden_sizes`` ReLU layers, then a linear head of ``out_size``."""

    hidden_sizes: Sequence[int] = (32, 32)
    out_size: int = 1

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for h in self.hidden_sizes:
            x = nn.relu(nn.Dense(h)(x))
        return nn.Dense(self.out_size)(x)


def layer_sizes(net: Any) -> tuple[int, ...]:
    """Output width of every ``Dense`` layer of an ``MLP``'s params (static shapes)."""
    layers = net["params"]
    return tuple(int(layers[f"Dense_{i}"]["kernel"].shape[1])
                 for i in range(len(layers)))


def apply_mlp(net: Any, x: jax.Array) -> jax.Array:
    """``MLP(x)`` with the architecture read from ``net``'s shapes: ``[..., out]``."""
    sizes = layer_sizes(net)
    return MLP(hidden_sizes=sizes[:-1], out_size=sizes[-1]).apply(net, x)


def init_mlp(key: jax.Array, in_size: int, hidden_sizes: Sequence[int] = (32, 32),
             out_size: int = 1) -> Any:
    """Linen params of an ``MLP`` on ``[in_size]`` inputs."""
    module = MLP(hidden_sizes=tuple(int(h) for h in hidden_sizes), out_size=out_size)
    return module.init(key, jnp.zeros((1, in_size), jnp.float32))


class MLPParams(NamedTuple):
    """Parameters of an MLP state reward (a pytree).

    Attributes:
      net: Linen params of ``MLP(hidden_sizes, out_size=1)``.
      standardiser: expert standardiser (``mean [d]``, ``std [d]``), never trained.
    """

    net: Any
    standardiser: Standardiser


def init_params(key: jax.Array, standardiser: Standardiser,
                hidden_sizes: Sequence[int] = (32, 32)) -> MLPParams:
    """A freshly initialised ``MLPParams`` for states of ``standardiser``'s size (its
    statistics stored as float32)."""
    standardiser = jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), standardiser)
    d = int(jnp.shape(standardiser.mean)[-1])
    return MLPParams(init_mlp(key, d, hidden_sizes), standardiser)


def reward(params: MLPParams, states: jax.Array) -> jax.Array:
    """``[...]`` reward of raw states ``[d]`` or ``[..., d]``."""
    z, lead = standardised_rows(params.standardiser, states)
    z = jnp.clip(z, -Z_CLIP, Z_CLIP)
    return apply_mlp(params.net, z)[..., 0].reshape(lead)


def features(params: MLPParams, states: jax.Array) -> jax.Array:
    """``[..., 1]``: the reward itself (the family's only feature)."""
    return reward(params, states)[..., None]


def control_rewards(learned: MLPParams, key: jax.Array,
                    flip: bool = False) -> dict[str, MLPParams]:
    """The controls of ``learned`` (``jaxirl.scoring.control_rewards``' names): the
    head's weights zeroed with its learned bias kept (a constant reward, the learned
    one's level); with ``flip`` that bias negated (where episodes terminate, so both
    signs of a constant stand beside the learned reward); and a freshly initialised
    network (seeded by ``key``)."""
    sizes = layer_sizes(learned.net)
    head = f"Dense_{len(sizes) - 1}"

    def with_head_bias(bias):
        layers = dict(learned.net["params"])
        layers[head] = {"kernel": jnp.zeros_like(layers[head]["kernel"]),
                        "bias": bias}
        return learned._replace(net={"params": layers})

    bias = learned.net["params"][head]["bias"]
    out = {"bias_control": with_head_bias(bias)}
    if flip and bool(jnp.any(bias != 0)):
        out["flipped_bias_control"] = with_head_bias(-bias)
    out["random_control"] = init_params(key, learned.standardiser, sizes[:-1])
    return out


def _meta(p: MLPParams) -> dict:
    return {"state_dim": int(jnp.shape(p.standardiser.mean)[-1]),
            "hidden_sizes": list(layer_sizes(p.net)[:-1])}


def _template(meta: dict) -> MLPParams:
    d, f32 = int(meta["state_dim"]), jnp.float32
    net = init_mlp(jax.random.key(0), d, tuple(meta["hidden_sizes"]))
    return MLPParams(
        net=jax.tree.map(jnp.zeros_like, net),
        standardiser=Standardiser(jnp.zeros((d,), f32), jnp.ones((d,), f32)),
    )


MLP_REWARD = RewardFamily(
    name="mlp",
    params_type=MLPParams,
    reward=reward,
    features=features,
    labels=lambda p: jax.tree.map(lambda _: "frozen", p),
    mask_grads=lambda grads, hp: grads,
    penalties=lambda p, init, hp: (),
    project=lambda p, init, hp: p,
    report=lambda p: {},
    meta=_meta,
    template=_template,
)
