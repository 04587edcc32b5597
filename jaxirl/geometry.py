"""The RBF reward's geometry: the per-coordinate units its kernels measure distance in.

Host-side (numpy). A geometry maps the expert's states, and the environment's start
states (where every fresh learner begins, ``envs.start_obs``), to the ``Standardiser``
that the centres, the widths and the features all use; the kernels are isotropic in its
units, so it decides which coordinates a kernel resolves.

``expert`` (the report's, the default): the expert's own mean and std, each std raised to
at least ``scale_floor`` times the spread of the start states
(``jaxirl.widths.floored_standardiser``). Without a ``scale_floor`` the floor is
inferred, 1 or 0: the reward's kernels are first placed in the expert's own units
(the run's K, width method and coverage), and the floor applies where they leave a
learner in the dark, the median start state more than two widths from every centre
(its largest kernel value below ``DARK = exp(-2)``; ``start_light``). A very steady
demonstrator then gets units as wide as the start states (a hand-written CartPole
controller holds the pole within 0.0056 rad, where CartPole starts within +-0.05:
the start states' median value is 0.000), while a task whose expert converges from a
wide start keeps the expert's units, whose narrowness *is* the goal (the point mass
of ``examples/custom_env.py``: 0.34-0.37; reach 0.20-0.41; every other environment of
the Results table 0.21 or more). ``CHANGELOG.md`` has each figure.

``relevance``: units from the data alone, nothing to set per environment::

    s_j   = max(expert_std_j, start_std_j) / max(rho_j, RELEVANCE_FLOOR)
    rho_j = max(KS(expert_j, start_j) - KS(expert_j first half, second half), 0),
            divided by its largest value over j

The numerator is the scale floor at 1: however steady the demonstrator, a kernel is
never narrower than the spread a learner starts with, so a fresh learner finds a slope,
not a needle. ``KS`` is the two-sample Kolmogorov-Smirnov statistic: a coordinate is
relevant in so far as the expert's distribution over it differs from the start
distribution by more than the expert's first half of the demonstrations differs from
its second half (the statistic's own noise, large for a coordinate drawn at reset and
fixed within an episode: brax reacher's target). A coordinate the expert leaves as it
was drawn is measured in units ``1 / RELEVANCE_FLOOR`` times wider: kernels stretch
along it and the reward all but ignores it. A coordinate constant in every state is
dropped (``DROPPED_STD``). If no coordinate is relevant, every ``rho_j`` is 1.

The start states, not a random policy's: on a task whose state drifts without bound
once it fails (seals' CartPole) a random policy's spread is that drift, and units that
wide leave the pole's angle unresolved (CHANGELOG.md has the figures).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import numpy as np

import envs
from jaxirl.errors import UserError
from jaxirl.families import RBF
from jaxirl.features import STD_FLOOR, Standardiser, fit_standardiser
from jaxirl.widths import floored_standardiser, init_rbf

RELEVANCE_FLOOR = 0.05
DROPPED_STD = 1e6
DARK = math.exp(-2.0)  # a Gaussian kernel's value two widths from its centre
_features = jax.jit(RBF.features)


def ks_statistics(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``[d]`` two-sample Kolmogorov-Smirnov statistic of each column of ``a [n, d]``
    against ``b [m, d]``: the largest gap between their empirical CDFs, in [0, 1]."""
    out = np.empty(a.shape[1])
    for j in range(a.shape[1]):
        x, y = np.sort(a[:, j]), np.sort(b[:, j])
        grid = np.concatenate([x, y])
        cdf_x = np.searchsorted(x, grid, side="right") / len(x)
        cdf_y = np.searchsorted(y, grid, side="right") / len(y)
        out[j] = np.abs(cdf_x - cdf_y).max()
    return out


def relevance(expert: np.ndarray, start: np.ndarray) -> np.ndarray:
    """``[d]`` relevance ``rho_j`` in [0, 1] of each coordinate (module docstring)."""
    half = len(expert) // 2
    noise = ks_statistics(expert[:half], expert[half:])
    rho = np.maximum(ks_statistics(expert, start) - noise, 0.0)
    top = rho.max()
    return rho / top if top > 0 else np.ones_like(rho)


def relevance_standardiser(expert: np.ndarray, start: np.ndarray) -> Standardiser:
    """The ``relevance`` geometry's standardiser of expert states ``[N, d]`` (in the
    order of their episodes) and start states ``[M, d]``."""
    x = np.asarray(expert, np.float64)
    y = np.asarray(start, np.float64)
    if y.ndim != 2 or y.shape[1] != x.shape[1] or not np.all(np.isfinite(y)):
        raise UserError(f"start states must be finite, shape [M, {x.shape[1]}]; "
                        f"got {y.shape}")
    fit = fit_standardiser(x)
    spread = np.maximum(x.std(0), y.std(0))
    std = spread / np.maximum(relevance(x, y), RELEVANCE_FLOOR)
    std = np.where(spread > STD_FLOOR, std, DROPPED_STD)
    return fit._replace(std=std)


class Units(NamedTuple):
    """A geometry's units for one reward.

    Attributes:
      standardiser: the reward's ``Standardiser``, or None: the expert's own (fitted
        with the centres).
      info: plain numbers for the run's row (the ``expert`` geometry: the
        ``scale_floor`` applied and, where it was inferred, ``start_light``).
    """

    standardiser: Standardiser | None
    info: dict[str, Any]


def start_light(params, start: np.ndarray) -> float:
    """The median over start states ``[M, d]`` of the largest kernel value of an RBF
    reward ``params`` there (each in (0, 1]): how much of the reward's features a
    learner sees where it begins. Below ``DARK`` the median start state lies more than
    two widths from every centre."""
    phi = _features(params, np.asarray(start, np.float32))
    return float(np.median(np.asarray(phi).max(-1)))


def inferred_floor(cfg, expert_obs: np.ndarray, k: int) -> tuple[float, float]:
    """``(floor, light)``: the ``expert`` geometry's scale floor without a given one,
    1 if the K kernels of ``cfg``'s width method in the expert's own units leave the
    start states dark (``start_light`` below ``DARK``), else 0."""
    init = init_rbf(expert_obs, k, cfg.width_method, cfg.seed, coverage=cfg.coverage)
    light = start_light(init, _start_obs(cfg.spec))
    return (1.0 if light < DARK else 0.0), light


def expert_units(cfg, expert_obs: np.ndarray, k: int) -> Units:
    """The ``expert`` geometry for ``k`` centres: the expert's std, each at least
    ``cfg.scale_floor`` (None: ``inferred_floor``) times the spread of the
    environment's start states; the expert's own (None) for a floor of 0."""
    info: dict[str, Any] = {}
    floor = cfg.scale_floor
    if floor is None:
        floor, info["start_light"] = inferred_floor(cfg, expert_obs, k)
    info["scale_floor"] = float(floor)
    if not floor:
        return Units(None, info)
    return Units(floored_standardiser(expert_obs, floor * _start_std(cfg.spec)), info)


def _start_std(spec) -> np.ndarray:
    return _start_obs(spec).std(axis=0)


def relevance_units(cfg, expert_obs: np.ndarray, k: int | None = None) -> Units:
    """The ``relevance`` geometry against the environment's start states (the 1024
    the scale floor reads, so reset once); the same for every K."""
    return Units(relevance_standardiser(expert_obs, _start_obs(cfg.spec)), {})


@functools.lru_cache(maxsize=8)
def _start_obs(spec) -> np.ndarray:
    return envs.start_obs(spec)


class Geometry(NamedTuple):
    """A geometry as a value.

    Attributes:
      units: ``(cfg, expert_obs [N, d], k) -> Units``: the units of a reward of ``k``
        centres.
      bandit_units: ``(cfg, expert_obs [N, d]) -> Standardiser | None``: the units
        the bandit's KMeans and silhouette run in, before K is known (None: the
        expert's own, as the report's: its K then separates whatever spreads the
        expert's states, distractors included).
    """

    units: Callable[..., Units]
    bandit_units: Callable[..., Standardiser | None]


GEOMETRIES: dict[str, Geometry] = {
    "expert": Geometry(expert_units, bandit_units=lambda cfg, obs: None),
    "relevance": Geometry(
        relevance_units,
        bandit_units=lambda cfg, obs: relevance_units(cfg, obs).standardiser),
}
