"""jaxirl.stats: IQM and its stratified-bootstrap interval checked against rliable's
numbers, the permutation test against hand counts and scipy, spearman's edge cases."""

import math

import numpy as np
import pytest
import scipy.stats

from jaxirl import stats

# ------------------------------------------------------------- rliable reference
# Three fixed score arrays, and rliable's numbers for them. Produced outside this
# project (rliable is not a dependency) in a throwaway venv with rliable 1.2.0,
# arch 7.2.0, numpy 2.4.6, pandas 2.3.3 (arch 7.2.0 fails to import with pandas 3):
#
#   from rliable import library as rly, metrics
#   func = lambda x: np.array([metrics.aggregate_iqm(x)])
#   np.random.seed(0)  # StratifiedBootstrap.update_indices draws from np.random
#   point, interval = rly.get_interval_estimates(
#       {"m": X}, func, reps=50000, random_state=np.random.RandomState(0))
#
# (defaults: method="percentile", task_bootstrap=False, confidence 0.95); X1 passed
# as X1[:, None], one task. RLIABLE maps name -> (point["m"][0], interval["m"][:,0]).
X1 = np.array([0.62, 0.81, 0.45, 0.97, 0.73, 0.58, 0.88, 0.39, 0.70, 0.66])
X2 = np.array([[0.10, 1.20, 5.3], [0.35, 0.95, 4.8], [0.22, 1.45, 6.1],
               [0.05, 1.10, 5.6], [0.41, 0.80, 4.2]])  # [runs 5, tasks 3]
X3 = np.array([[0.12, 0.91], [0.30, 0.78], [0.05, 0.99], [0.21, 0.85],
               [0.44, 0.62], [0.18, 0.88], [0.27, 0.70], [0.09, 0.95]])  # [8, 2]
ARRAYS = {"X1": X1, "X2": X2, "X3": X3}
RLIABLE = {
    "X1": (0.6833333333333332, (0.555, 0.8033333333333333)),
    "X2": (1.6955555555555557, (1.5455555555555556, 1.927777777777778)),
    "X3": (0.52125, (0.44249999999999995, 0.6012500000000001)),
}
# Monte Carlo error of an interval endpoint. Over 6 seeds, rliable's endpoints at
# 50000 reps had standard deviations up to 0.0021 (X1's lower end: the IQM of 10
# runs takes few distinct values there); over 20 seeds ours at 20000 reps had up to
# 0.0022, and no endpoint strayed more than 0.0046 from its mean. The difference of
# two such estimates has a standard deviation of at most 0.003: 0.01 is over 3 of
# them, still small beside the intervals' half-widths (0.08 to 0.19). Seeds are
# fixed, so the check is deterministic; the 90% interval of X1 (0.575, 0.783) or an
# unstratified bootstrap of X3 (see below) fall well outside it.
CI_TOL = 0.01


@pytest.mark.parametrize("name", sorted(ARRAYS))
def test_iqm_is_rliables(name):
    assert abs(stats.iqm(ARRAYS[name]) - RLIABLE[name][0]) < 1e-12


@pytest.mark.parametrize("name", sorted(ARRAYS))
def test_stratified_bootstrap_ci_matches_rliables(name):
    low, high = stats.stratified_bootstrap_ci(ARRAYS[name], reps=20000, seed=0)
    ref_low, ref_high = RLIABLE[name][1]
    assert abs(low - ref_low) < CI_TOL, (low, ref_low)
    assert abs(high - ref_high) < CI_TOL, (high, ref_high)


# ------------------------------------------------------------------------ iqm
def test_iqm_by_hand():
    # trim_mean cuts int(0.25 * n) scores from each end of the sorted scores.
    # n=4: cut 1 each end of 1,2,3,4 -> mean(2, 3) = 2.5
    assert stats.iqm([4.0, 1.0, 3.0, 2.0]) == 2.5
    # n=5: cut int(1.25) = 1 each end of 1,3,7,10,100 -> mean(3, 7, 10) = 20/3
    assert stats.iqm([10.0, 1.0, 7.0, 3.0, 100.0]) == pytest.approx(20 / 3, abs=1e-15)
    # n=3: cut int(0.75) = 0 -> the plain mean (4 + 8 + 15) / 3 = 9
    assert stats.iqm([4.0, 8.0, 15.0]) == 9.0
    # [runs 4, tasks 2] pooled: 8 scores 1..8, cut 2 each end -> mean(3,4,5,6) = 4.5
    assert stats.iqm([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0], [7.0, 8.0]]) == 4.5
    # X2: 15 scores, cut 3 each end; the middle 9 sorted are
    # 0.35 0.41 0.80 0.95 1.10 1.20 1.45 4.2 4.8 -> 15.26 / 9
    assert stats.iqm(X2) == pytest.approx(15.26 / 9, abs=1e-12)


def test_iqm_rejects_missing_and_empty_scores():
    with pytest.raises(ValueError, match="NaN"):
        stats.iqm([1.0, float("nan"), 2.0])
    with pytest.raises(ValueError, match="empty"):
        stats.iqm([])


# ------------------------------------------------------------------ bootstrap
def test_resample_indices_keep_each_task_in_its_own_column():
    idx = stats.stratified_resample_indices(4, 3, 500, np.random.default_rng(0))
    assert idx.shape == (500, 4, 3) and idx.dtype.kind == "i"
    assert idx.min() == 0 and idx.max() == 3  # all runs drawn, none out of range
    scores = np.array([[0.0, 10.0, 20.0], [1.0, 11.0, 21.0],
                       [2.0, 12.0, 22.0], [3.0, 13.0, 23.0]])  # task j = 10j + run
    resamples = scores[idx, np.arange(3)]
    # every cell of column j is one of task j's scores: 10j <= value <= 10j + 3
    assert np.all(resamples // 10 == np.arange(3))
    # the cells of a column are drawn independently, not one run index per row
    assert np.any(idx[:, :, 0] != idx[:, :, 1])


def test_bootstrap_ci_is_the_percentiles_over_the_stratified_resamples():
    # Rebuilt from the helper with the same generator: the function's resamples are
    # exactly stratified_resample_indices', and its interval their 2.5/97.5 pcts.
    reps, seed = 300, 7
    low, high = stats.stratified_bootstrap_ci(X2, np.mean, reps=reps, seed=seed)
    idx = stats.stratified_resample_indices(5, 3, reps, np.random.default_rng(seed))
    values = [np.mean(X2[i, np.arange(3)]) for i in idx]
    assert (low, high) == tuple(np.percentile(values, [2.5, 97.5]))
    # the vectorised IQM path agrees with iqm applied resample by resample
    # (on X3: 16 scores, where a 20% cut, 3 each end, differs from 25%, 4)
    fast = stats.stratified_bootstrap_ci(X3, reps=reps, seed=seed)
    slow = stats.stratified_bootstrap_ci(X3, lambda x: stats.iqm(x), reps=reps,
                                         seed=seed)
    assert fast == pytest.approx(slow, abs=1e-12)


def test_stratified_interval_is_narrower_than_an_unstratified_one():
    # Two tasks on different levels (about 0 and about 100), 4 runs each. A
    # stratified resample always holds 4 scores of each task, so the mean moves only
    # with the spread within tasks (about +-1); pooling the 8 cells and resampling
    # them freely mixes the levels in varying proportions and the mean swings by
    # tens.
    scores = np.array([[0.0, 100.0], [1.0, 101.0], [2.0, 102.0], [3.0, 103.0]])
    low, high = stats.stratified_bootstrap_ci(scores, np.mean, reps=4000, seed=0)
    rng = np.random.default_rng(0)
    flat = scores.ravel()
    pooled = [rng.choice(flat, flat.size).mean() for _ in range(4000)]
    u_low, u_high = np.percentile(pooled, [2.5, 97.5])
    assert 50.0 < low < 51.5 < high < 53.0  # mean 51.5, within-task spread only
    assert (high - low) < 0.2 * (u_high - u_low)
    # the same holds for the IQM (the default statistic)
    s_low, s_high = stats.stratified_bootstrap_ci(scores, reps=4000, seed=0)
    assert s_high - s_low < 0.2 * (u_high - u_low)


def test_bootstrap_ci_is_deterministic_in_seed():
    a = stats.stratified_bootstrap_ci(X1, reps=2000, seed=3)
    assert stats.stratified_bootstrap_ci(X1, reps=2000, seed=3) == a
    assert stats.stratified_bootstrap_ci(X1, reps=2000, seed=4) != a
    low, high = a
    assert low < stats.iqm(X1) < high


def test_one_run_collapses_the_interval_to_the_point():
    # one run of 3 tasks: every resample is the data itself; IQM of 1,5,3 = 3
    assert stats.stratified_bootstrap_ci([[1.0, 5.0, 3.0]]) == (3.0, 3.0)
    assert stats.stratified_bootstrap_ci([0.7]) == (0.7, 0.7)


def test_bootstrap_ci_rejects_bad_arguments():
    with pytest.raises(ValueError, match="NaN"):
        stats.stratified_bootstrap_ci([[1.0, np.nan], [2.0, 3.0]])
    with pytest.raises(ValueError, match="confidence"):
        stats.stratified_bootstrap_ci(X1, confidence=95)
    with pytest.raises(ValueError, match="dimensions"):
        stats.stratified_bootstrap_ci(np.zeros((2, 2, 2)))


def test_summary():
    scores = [0.62, 0.81, 0.45, 0.97]
    s = stats.summary(scores, reps=500, seed=1)
    assert set(s) == {"iqm", "ci_low", "ci_high", "mean", "worst", "n"}
    assert s["iqm"] == pytest.approx(0.715)  # mean(0.62, 0.81): 1 cut each end
    assert s["mean"] == pytest.approx(0.7125)  # 2.85 / 4
    assert s["worst"] == 0.45 and s["n"] == 4
    assert (s["ci_low"], s["ci_high"]) == stats.stratified_bootstrap_ci(
        scores, reps=500, seed=1)
    assert s["ci_low"] <= s["iqm"] <= s["ci_high"]
    with pytest.raises(ValueError):
        stats.summary(X2)  # one task's scores only


# ----------------------------------------------------------- permutation test
def test_permutation_test_exact_by_hand():
    # a=[3,4], b=[1,2]: observed mean difference 3.5 - 1.5 = 2. The C(4,2) = 6 ways
    # to choose the "a" pair from 1,2,3,4 give differences {3,4}: 2, {2,4}: 1,
    # {1,4}: 0, {2,3}: 0, {1,3}: -1, {1,2}: -2: only the observed one is >= 2.
    assert stats.permutation_test([3, 4], [1, 2]) == 1 / 6
    # reversed, every split's difference is >= the observed -2: p = 6/6
    assert stats.permutation_test([1, 2], [3, 4]) == 1.0
    # ties: a=[2,2], b=[1,2]; "a" sums over the 6 pairs of 2,2,1,2 are 4,3,4,3,4,3,
    # three of them >= the observed 4 -> p = 3/6
    assert stats.permutation_test([2, 2], [1, 2]) == 0.5
    # float ties: a=[0.1,0.2] sums to 0.30000000000000004; of the pairs of
    # 0.1,0.2,0.3,0.0 the sums 0.3 (0.1+0.2), 0.4, 0.5 and 0.3 (0.3+0.0) count:
    # 4/6. Comparing without a tolerance would drop 0.3+0.0 and give 3/6.
    assert stats.permutation_test([0.1, 0.2], [0.3, 0.0]) == pytest.approx(4 / 6)


@pytest.mark.parametrize("a, b", [
    ([7, 5, 9, 9, 12], [5, 6, 7, 4, 4]),
    ([7, 5, 9, 7, 4], [5, 6, 7, 4, 4]),
    ([0.1, 0.2, 0.3], [0.3, 0.1, 0.2, 0.0]),
    ([1.5, 0.2, 3.3, 2.0], [0.4, 1.1, 0.9]),
])
def test_permutation_test_exact_is_scipys(a, b):
    ref = scipy.stats.permutation_test(
        (a, b), lambda x, y, axis: np.mean(x, axis=axis) - np.mean(y, axis=axis),
        permutation_type="independent", alternative="greater", vectorized=True,
        n_resamples=10**6)  # more than the splits: scipy enumerates them all
    assert stats.permutation_test(a, b) == pytest.approx(ref.pvalue, abs=1e-15)


def test_permutation_test_reproduces_imitations_verdicts():
    # imitation's is_significant_reward_improvement(old, new) doctests: True,
    # False, and True at p_value=0.3 (the same test with arguments swapped).
    old = (5, 6, 7, 4, 4)
    assert stats.permutation_test((7, 5, 9, 9, 12), old) < 0.05
    p = stats.permutation_test((7, 5, 9, 7, 4), old)
    assert 0.05 <= p < 0.3


A10 = [0.52, 0.61, 0.47, 0.70, 0.58, 0.39, 0.66, 0.55, 0.49, 0.63]
B10 = [0.50, 0.44, 0.59, 0.41, 0.57, 0.48, 0.62, 0.36, 0.53, 0.46]


def test_permutation_test_monte_carlo_agrees_with_exact():
    assert math.comb(20, 10) == 184756
    exact = stats.permutation_test(A10, B10, reps=200000)  # all 184756 splits
    assert exact == pytest.approx(0.0654, abs=1e-4)
    mc = stats.permutation_test(A10, B10, reps=10000, seed=0)  # random splits
    assert mc != exact  # a Monte Carlo estimate, (count + 1) / 10001
    assert round(mc * 10001) == pytest.approx(mc * 10001, abs=1e-6)
    # standard error sqrt(p (1 - p) / 10000) = 0.0025: 0.01 is 4 of them
    assert abs(mc - exact) < 0.01
    # a < b: near 1 on the Monte Carlo path too
    assert stats.permutation_test(B10, A10, reps=10000) > 0.9


def test_permutation_test_is_deterministic_in_seed():
    p = stats.permutation_test(A10, B10, reps=2000, seed=5)
    assert stats.permutation_test(A10, B10, reps=2000, seed=5) == p
    # other seeds draw other splits (two may happen to count the same: compare 5)
    assert len({stats.permutation_test(A10, B10, reps=2000, seed=s)
                for s in range(5)}) > 1
    # the exact path draws nothing: the seed does not matter
    assert (stats.permutation_test([3, 4], [1, 2], seed=1)
            == stats.permutation_test([3, 4], [1, 2], seed=2))
    # never 0 on the Monte Carlo path: an extreme case gets 1 / (reps + 1)
    far = stats.permutation_test(np.arange(10) + 100.0, np.arange(10), reps=999)
    assert far == 1 / 1000


def test_permutation_test_rejects_missing_scores():
    with pytest.raises(ValueError, match="NaN"):
        stats.permutation_test([1.0, np.nan], [0.0, 1.0])
    with pytest.raises(ValueError, match="empty"):
        stats.permutation_test([], [0.0, 1.0])


# ------------------------------------------------------------------- spearman
def test_spearman():
    x = [0.3, 1.0, 2.0, 5.0, 7.0]
    assert stats.spearman(x, np.exp(x)) == pytest.approx(1.0)  # monotone transform
    assert stats.spearman(x, [-v**3 for v in x]) == pytest.approx(-1.0)
    # ranks 1,2,3 vs 1,3,2: d = 0,-1,1, sum d^2 = 2 -> 1 - 6*2 / (3*(9-1)) = 0.5
    assert stats.spearman([1, 2, 3], [1, 3, 2]) == pytest.approx(0.5)


def test_spearman_undefined_is_none():
    assert stats.spearman([1.0, 2.0], [2.0, 1.0]) is None  # fewer than 3 pairs
    assert stats.spearman([], []) is None
    assert stats.spearman([1.0, 1.0, 1.0], [1.0, 2.0, 3.0]) is None  # constant
    assert stats.spearman([1.0, 2.0, 3.0], [4.0, 4.0, 4.0]) is None
    with pytest.raises(ValueError, match="one length"):
        stats.spearman([1.0, 2.0, 3.0], [1.0, 2.0])
