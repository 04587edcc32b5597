"""UCB1 choice of the number of RBF centres K (docs/method.md, "Choosing K"). Host side.

Arms are candidate K values. Pulling arm K is a fresh random draw: a bootstrap
subsample (with replacement, size ``min(n, subsample)``) of the standardised
expert states, KMeans with K clusters and a new seed, and the labels scored by
``score_fn`` (silhouette by default). Each arm is pulled once, in the given
order, then at pull ``t + 1`` (``t`` pulls done) the arm maximising::

    UCB_i(t) = mean_i + sqrt(2 ln t / n_i)

is pulled (ties: the first in ``candidates``). After ``trials`` pulls the arm
with the best mean score is returned (ties: the first). All randomness comes
from one ``numpy.random.Generator(seed)``, so the result is deterministic given
``seed``.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.metrics import silhouette_score
from threadpoolctl import threadpool_limits

from jaxirl import clustering
from jaxirl.checks import (
    check_candidates,
    check_k,
    check_states,
    is_int,
    n_distinct_rows,
)
from jaxirl.errors import UserError
from jaxirl.features import Standardiser, fit_standardiser

__all__ = ["BanditResult", "ScoreFn", "select_k", "silhouette_score_fn"]

ScoreFn = Callable[[np.ndarray, np.ndarray], float]

_DEGENERATE_SCORE = -1.0


def silhouette_score_fn(states: np.ndarray, labels: np.ndarray) -> float:
    """Mean silhouette coefficient (Euclidean) of a clustering.

    Args:
        states: ``[M, d]`` (standardised) states.
        labels: ``[M]`` int cluster labels.

    Returns:
        Silhouette score in ``[-1, 1]``; ``-1`` (the worst score) when the
        labels have fewer than 2 or more than ``M - 1`` distinct values, where
        silhouette is undefined.
    """
    n_labels = np.unique(labels).size
    if n_labels < 2 or n_labels > states.shape[0] - 1:
        return _DEGENERATE_SCORE
    return float(silhouette_score(states, labels))


@dataclasses.dataclass(frozen=True)
class BanditResult:
    """Outcome and full history of :func:`select_k`.

    Attributes:
        best_k: arm with the best mean score.
        best_mean: its mean score.
        arms: candidate K values, in the given order.
        means: ``[n_arms]`` mean score per arm.
        counts: ``[n_arms]`` number of pulls per arm.
        pulls: ``[trials]`` arm (the K value) pulled at each step.
        scores: ``[trials]`` score obtained at each step.
        ucb: ``[trials]`` UCB value of the pulled arm when it was chosen
            (``inf`` for the initial round-robin pulls).
        seed: the seed.
        subsample: the bootstrap size used, ``min(n, subsample)``.
    """

    best_k: int
    best_mean: float
    arms: list[int]
    means: list[float]
    counts: list[int]
    pulls: list[int]
    scores: list[float]
    ucb: list[float]
    seed: int
    subsample: int

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-serialisable dict (``inf`` UCB values become ``None``)."""
        out = dataclasses.asdict(self)
        out["ucb"] = [None if not math.isfinite(u) else u for u in self.ucb]
        return out


def _check_bandit_args(
    x: np.ndarray, candidates: Iterable[int], trials: int, subsample: int
) -> tuple[int, ...]:
    """Validates ``select_k``'s arms, trials and subsample size; returns the arms."""
    arms = check_candidates(candidates)
    n_distinct = n_distinct_rows(x)
    for k in arms:
        check_k(k, n_distinct)
    if not is_int(trials):
        raise UserError(f"trials must be an integer; got {trials!r}")
    if trials < len(arms):
        raise UserError(
            f"trials={trials} < {len(arms)} candidates: each arm is pulled once "
            "first, so trials must be >= len(candidates)"
        )
    if int(subsample) <= max(arms):
        raise UserError(
            f"subsample must exceed the largest candidate K={max(arms)}; got "
            f"{subsample}"
        )
    return arms


def _choose_arm(t: int, sums: np.ndarray, counts: np.ndarray) -> tuple[int, float]:
    """The arm of pull ``t + 1`` (``t`` pulls done) and its UCB value.

    The first ``n_arms`` pulls go round-robin (UCB ``inf``); then the arm maximising
    ``mean_i + sqrt(2 ln t / n_i)`` (ties: the first).
    """
    if t < sums.shape[0]:
        return t, math.inf
    values = sums / counts + np.sqrt(2.0 * math.log(t) / counts)
    arm = int(np.argmax(values))
    return arm, float(values[arm])


def _pull(
    z: np.ndarray,
    k: int,
    rng: np.random.Generator,
    m: int,
    n_init: int,
    score_fn: ScoreFn,
) -> float:
    """One pull of arm ``k``: a bootstrap of ``m`` rows of ``z``, KMeans, its score.

    Draws from ``rng`` the ``m`` row indices, then the KMeans seed.
    """
    idx = rng.integers(0, z.shape[0], size=m)
    km_seed = int(rng.integers(0, 2**31 - 1))
    zs = z[idx]
    with warnings.catch_warnings():
        # A bootstrap draw may hold fewer distinct points than K; the
        # degenerate labels then score low, which is the intended outcome.
        warnings.simplefilter("ignore", ConvergenceWarning)
        _, labels = clustering.kmeans_fit(zs, k, km_seed, n_init=n_init)
    with threadpool_limits(limits=clustering.SKLEARN_THREADS):
        return float(score_fn(zs, labels))


def select_k(
    states: np.ndarray,
    candidates: Iterable[int],
    trials: int,
    seed: int,
    *,
    score_fn: ScoreFn = silhouette_score_fn,
    subsample: int = 2000,
    n_init: int = 3,
    standardiser: Standardiser | None = None,
) -> BanditResult:
    """Choose K by a UCB1 bandit over candidate K values.

    Args:
        states: ``[N, d]`` raw expert states (finite).
        candidates: candidate K values, integers ``>= 2``, each ``<= n_distinct
            - 1``.
        trials: total number of pulls ``T >= len(candidates)``.
        seed: seed of the numpy Generator driving subsamples and KMeans seeds.
        score_fn: ``(states [M, d], labels [M]) -> float``, higher is better;
            receives the standardised bootstrap subsample.
        subsample: bootstrap size cap (silhouette is O(M^2)).
        n_init: KMeans restarts per pull.
        standardiser: expert standardiser; fitted on ``states`` when ``None``.

    Returns:
        :class:`BanditResult`.

    Raises:
        ValueError: bad states or candidates, a candidate out of range,
            ``trials < len(candidates)``, ``subsample <= max(candidates)``.
    """
    x = check_states(states)
    arms = _check_bandit_args(x, candidates, trials, subsample)
    std = fit_standardiser(x) if standardiser is None else standardiser
    z = (x - np.asarray(std.mean)) / np.asarray(std.std)
    m = min(x.shape[0], int(subsample))
    rng = np.random.default_rng(seed)

    sums = np.zeros(len(arms))
    counts = np.zeros(len(arms), dtype=np.int64)
    pulls: list[int] = []
    scores: list[float] = []
    ucbs: list[float] = []
    for t in range(int(trials)):
        arm, ucb = _choose_arm(t, sums, counts)
        score = _pull(z, arms[arm], rng, m, n_init, score_fn)
        sums[arm] += score
        counts[arm] += 1
        pulls.append(arms[arm])
        scores.append(score)
        ucbs.append(ucb)

    means = sums / np.maximum(counts, 1)
    best = int(np.argmax(means))
    return BanditResult(
        best_k=arms[best],
        best_mean=float(means[best]),
        arms=list(arms),
        means=[float(v) for v in means],
        counts=[int(c) for c in counts],
        pulls=pulls,
        scores=scores,
        ucb=ucbs,
        seed=int(seed),
        subsample=m,
    )
