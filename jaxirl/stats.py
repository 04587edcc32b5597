"""Host-side statistics for reporting benchmark results across seeds.

numpy and scipy only (no JAX): these run on the few final numbers of a benchmark,
one per seed (a "run") and task, after training is over.

- :func:`iqm`, :func:`stratified_bootstrap_ci` and :func:`summary` report an
  aggregate score with its uncertainty as rliable does (Agarwal et al. 2021, "Deep
  RL at the edge of the statistical precipice"): the interquartile mean over runs
  and tasks, with a percentile interval from a bootstrap that resamples runs
  within each task.
- :func:`permutation_test` asks whether one method's per-seed scores are higher
  than another's, the test imitation's ``testing/reward_improvement.py`` applies.
- :func:`spearman` is the rank correlation between two paired series (e.g. a
  reward distance and the return a policy trained on it reaches).

Scores are ``[runs, tasks]`` arrays (a 1-D array is one task's runs). Every value
must be finite: the caller drops missing runs (a ``None`` or NaN) first; the
functions raise ``ValueError`` rather than guess.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import numpy as np
import scipy.stats

__all__ = [
    "iqm",
    "permutation_test",
    "spearman",
    "stratified_bootstrap_ci",
    "stratified_resample_indices",
    "summary",
]

Statistic = Callable[[np.ndarray], float]

# Resamples are drawn in chunks of about this many scores, bounding the memory of
# a bootstrap or permutation test whatever its number of repetitions.
_CHUNK_ELEMENTS = 1 << 20


def _finite(values, name: str, ndims: tuple[int, ...]) -> np.ndarray:
    """``values`` as a float64 array, checked non-empty, finite, of allowed rank."""
    x = np.asarray(values, dtype=np.float64)
    if x.ndim not in ndims:
        raise ValueError(f"{name} must have {' or '.join(map(str, ndims))} "
                         f"dimensions, got shape {x.shape}")
    if x.size == 0:
        raise ValueError(f"{name} is empty")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} has a NaN or infinite value: drop missing runs "
                         "before calling")
    return x


def _runs_by_tasks(scores) -> np.ndarray:
    """Scores as ``[runs, tasks]``: a 1-D array becomes one task's column."""
    x = _finite(scores, "scores", (1, 2))
    return x[:, None] if x.ndim == 1 else x


def iqm(scores) -> float:
    """Interquartile mean: the mean of the middle half of all scores.

    rliable's ``metrics.aggregate_iqm``: ``scipy.stats.trim_mean`` with 25% cut
    from each end of the flattened scores (``int(0.25 * n)`` values each side, so
    fewer than 4 scores give the plain mean).

    Args:
      scores: ``[runs]`` or ``[runs, tasks]``; all runs of all tasks are pooled.

    Returns:
      The interquartile mean.
    """
    x = _finite(scores, "scores", (1, 2))
    return float(scipy.stats.trim_mean(x, proportiontocut=0.25, axis=None))


def stratified_resample_indices(
    runs: int, tasks: int, reps: int, rng: np.random.Generator
) -> np.ndarray:
    """Run indices of stratified bootstrap resamples.

    Each cell ``(run, task)`` of a resample takes the score of a run drawn
    uniformly with replacement from the same task's runs, independently of the
    other cells: rliable's ``StratifiedBootstrap`` (without task bootstrap).

    Args:
      runs: number of runs per task.
      tasks: number of tasks.
      reps: number of resamples.
      rng: the generator to draw from.

    Returns:
      ``[reps, runs, tasks]`` integers in ``[0, runs)``; resample ``r`` of
      ``scores [runs, tasks]`` is ``scores[idx[r], np.arange(tasks)]``.
    """
    return rng.integers(0, runs, size=(reps, runs, tasks))


def _bootstrap_statistics(
    scores: np.ndarray, statistic: Statistic, reps: int, rng: np.random.Generator
) -> np.ndarray:
    """``[reps]`` values of ``statistic`` on stratified resamples of ``scores``."""
    runs, tasks = scores.shape
    chunk = max(1, _CHUNK_ELEMENTS // scores.size)
    out = np.empty(reps)
    for start in range(0, reps, chunk):
        n = min(chunk, reps - start)
        idx = stratified_resample_indices(runs, tasks, n, rng)
        resamples = np.take_along_axis(scores[None], idx, axis=1)
        if statistic is iqm:  # vectorised: the same trimmed mean, resample by row
            out[start:start + n] = scipy.stats.trim_mean(
                resamples.reshape(n, -1), proportiontocut=0.25, axis=1)
        else:
            out[start:start + n] = [statistic(r) for r in resamples]
    return out


def stratified_bootstrap_ci(
    scores,
    statistic: Statistic = iqm,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[float, float]:
    """Percentile confidence interval of ``statistic`` by stratified bootstrap.

    Runs are resampled with replacement within each task (see
    :func:`stratified_resample_indices`), so every resample keeps each task's
    share of the scores; the interval is the ``(1 - confidence) / 2`` and
    ``(1 + confidence) / 2`` percentiles (linear interpolation) of the statistic
    over ``reps`` resamples. This is rliable's ``get_interval_estimates`` with
    ``method='percentile'`` and ``task_bootstrap=False``; deterministic given
    ``seed`` (``numpy.random.default_rng``). With a single run every resample is
    the data itself and the interval collapses to the point estimate.

    Args:
      scores: ``[runs, tasks]`` (a 1-D ``[runs]`` is one task), finite: drop
        missing runs first. Every task has the same number of runs.
      statistic: maps a ``[runs, tasks]`` array to a number; :func:`iqm` by
        default (computed vectorised), ``np.mean`` for the mean.
      reps: number of bootstrap resamples.
      confidence: coverage of the interval, in ``(0, 1)``.
      seed: seed of the resampling.

    Returns:
      ``(low, high)``.
    """
    x = _runs_by_tasks(scores)
    if reps < 1:
        raise ValueError(f"reps must be at least 1, got {reps}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    values = _bootstrap_statistics(x, statistic, reps, np.random.default_rng(seed))
    alpha = (1.0 - confidence) / 2.0
    low, high = np.percentile(values, [100.0 * alpha, 100.0 * (1.0 - alpha)])
    return float(low), float(high)


def summary(
    scores, reps: int = 2000, confidence: float = 0.95, seed: int = 0
) -> dict[str, float | int]:
    """One task's per-seed scores summarised for a results table.

    Args:
      scores: ``[runs]`` finite scores, one per seed (drop missing runs first).
      reps, confidence, seed: of the IQM's interval, as in
        :func:`stratified_bootstrap_ci`.

    Returns:
      ``{"iqm", "ci_low", "ci_high", "mean", "worst", "n"}``: the interquartile
      mean and its bootstrap interval, the plain mean, the lowest score and the
      number of runs.
    """
    x = _finite(scores, "scores", (1,))
    low, high = stratified_bootstrap_ci(x, iqm, reps, confidence, seed)
    return {"iqm": iqm(x), "ci_low": low, "ci_high": high,
            "mean": float(x.mean()), "worst": float(x.min()), "n": int(x.size)}


def _count_at_least(sums: np.ndarray, observed: float, tol: float) -> int:
    """How many of ``sums`` are at least ``observed``, ties within ``tol`` counted."""
    return int(np.count_nonzero(sums >= observed - tol))


def permutation_test(a, b, reps: int = 10000, seed: int = 0) -> float:
    """One-sided p-value of a permutation test that ``mean(a) > mean(b)``.

    The two-sample (independent samples) permutation test of the difference of
    means: under the null hypothesis the labels "a" and "b" are exchangeable, so
    the p-value is the share of the splits of the pooled scores into groups of
    ``len(a)`` and ``len(b)`` whose difference ``mean(first) - mean(second)`` is
    at least the observed one (the observed split included). When there are at
    most ``reps`` splits, ``C(len(a) + len(b), len(a))``, all are enumerated and
    the p-value is exact; otherwise ``reps`` random splits are drawn and the
    p-value is ``(count + 1) / (reps + 1)``, which counts the observed split
    and so never gives 0 (a valid p-value). This is
    ``scipy.stats.permutation_test((a, b), mean difference,
    permutation_type="independent", alternative="greater", n_resamples=reps)``.

    imitation's ``is_significant_reward_improvement(old, new, p_value=0.05)``
    runs the same test (scipy's, with the difference ``mean(old) - mean(new)`` and
    ``alternative="less"``) and calls an improvement significant when the
    p-value is below 0.05; its tests pair it with ``mean_reward_improved_by``,
    a minimum improvement of the mean. ``permutation_test(new, old) < 0.05`` is
    its first check; the minimum improvement is the caller's to add.

    Args:
      a: ``[n_a]`` finite per-seed scores of the method claimed better.
      b: ``[n_b]`` finite per-seed scores of the comparison (e.g. the best
        control's).
      reps: the most splits enumerated, and the number drawn when there are
        more.
      seed: seed of the random splits (unused when exact).

    Returns:
      The p-value, in ``(0, 1]``.
    """
    x = _finite(a, "a", (1,))
    y = _finite(b, "b", (1,))
    if reps < 1:
        raise ValueError(f"reps must be at least 1, got {reps}")
    pooled = np.concatenate([x, y])
    n, n_a = pooled.size, x.size
    # mean(first) - mean(second) = S / n_a - (T - S) / n_b rises with S, the sum of
    # the first group: splits are compared by S. Sums of different splits round
    # differently, so equal sums count as ties within a rounding tolerance.
    observed = float(pooled[:n_a].sum())
    tol = 1e-12 * float(np.abs(pooled).sum())
    splits = math.comb(n, n_a)
    if splits <= reps:
        groups = np.array(list(itertools.combinations(range(n), n_a)))
        return _count_at_least(pooled[groups].sum(axis=1), observed, tol) / splits
    rng = np.random.default_rng(seed)
    chunk = max(1, _CHUNK_ELEMENTS // n)
    count = 0
    for start in range(0, reps, chunk):
        k = min(chunk, reps - start)
        shuffled = rng.permuted(np.broadcast_to(pooled, (k, n)), axis=1)
        count += _count_at_least(shuffled[:, :n_a].sum(axis=1), observed, tol)
    return (count + 1) / (reps + 1)


def spearman(x, y) -> float | None:
    """Spearman rank correlation of paired values (``scipy.stats.spearmanr``).

    Args:
      x: ``[n]`` finite values.
      y: ``[n]`` finite values paired with ``x``.

    Returns:
      The correlation in ``[-1, 1]``, or None where it is undefined: fewer than 3
      pairs, or either series constant.
    """
    u = np.asarray(x, dtype=np.float64)
    v = np.asarray(y, dtype=np.float64)
    if u.ndim != 1 or u.shape != v.shape:
        raise ValueError(f"x and y must be 1-D of one length, got shapes {u.shape} "
                         f"and {v.shape}")
    if u.size < 3:
        return None
    u = _finite(u, "x", (1,))
    v = _finite(v, "y", (1,))
    if np.ptp(u) == 0 or np.ptp(v) == 0:
        return None
    rho, _ = scipy.stats.spearmanr(u, v)
    return float(rho)
