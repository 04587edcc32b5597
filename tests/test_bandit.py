"""Tests of jaxirl.bandit: UCB1 choice of K."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from jaxirl.bandit import BanditResult, select_k, silhouette_score_fn

# Equilateral triangle of side 10; in 4-D it is rotated by an orthonormal 4x2
# matrix with no zero entries so every dimension separates the blobs (a pure
# noise dimension would be blown up to unit variance by standardisation).
TRIANGLE = np.array([[0.0, 0.0], [10.0, 0.0], [5.0, 8.66]])
ROTATE_4D = np.array([[1, 1], [1, -1], [1, 1], [-1, 1]]) / 2.0


def three_blobs(d: int, seed: int, n: int = 50) -> np.ndarray:
    rng = np.random.default_rng(seed)
    means = TRIANGLE if d == 2 else TRIANGLE @ ROTATE_4D.T
    return np.concatenate([m + rng.normal(size=(n, d)) for m in means])


@pytest.mark.parametrize("d", [2, 4])
def test_picks_three_on_three_blobs(d: int) -> None:
    picks = [
        select_k(three_blobs(d, seed), [2, 3, 4, 5], 8, seed, subsample=150).best_k
        for seed in range(20)
    ]
    assert sum(k == 3 for k in picks) >= 19, picks


def test_history_and_determinism() -> None:
    x = three_blobs(2, 0)
    r = select_k(x, [2, 3, 4], 7, seed=3, subsample=100)
    assert isinstance(r, BanditResult)
    assert r.pulls[:3] == [2, 3, 4]  # each arm once first, in order
    assert len(r.pulls) == len(r.scores) == len(r.ucb) == 7
    assert sum(r.counts) == 7 and r.arms == [2, 3, 4]
    for arm, mean, count in zip(r.arms, r.means, r.counts):
        own = [s for p, s in zip(r.pulls, r.scores) if p == arm]
        assert len(own) == count
        assert mean == pytest.approx(np.mean(own))
    assert r.best_mean == max(r.means) and r.best_k == r.arms[int(np.argmax(r.means))]
    assert r.subsample == 100
    again = select_k(x, [2, 3, 4], 7, seed=3, subsample=100)
    assert again.to_dict() == r.to_dict()
    other = select_k(x, [2, 3, 4], 7, seed=4, subsample=100)
    assert other.scores != r.scores  # fresh draws, not a slow argmax
    d = json.loads(json.dumps(r.to_dict()))
    assert d["best_k"] == r.best_k and d["ucb"][:3] == [None, None, None]


def test_ucb1_rule_with_a_scripted_score() -> None:
    # score = 1/K exactly, whatever the draw: a deterministic bandit whose pulls
    # after the first round follow UCB_i(t) = mean_i + sqrt(2 ln t / n_i).
    def score_fn(states: np.ndarray, labels: np.ndarray) -> float:
        return 1.0 / (labels.max() + 1)

    arms = [2, 3, 5]
    r = select_k(three_blobs(2, 1), arms, 9, seed=0, score_fn=score_fn)
    sums, counts = np.zeros(3), np.zeros(3)
    for t, arm in enumerate(r.pulls):
        if t < 3:
            expected = arms[t]
        else:
            ucb = sums / counts + np.sqrt(2 * math.log(t) / counts)
            expected = arms[int(np.argmax(ucb))]
            assert r.ucb[t] == pytest.approx(float(ucb.max()))
        assert arm == expected
        i = arms.index(arm)
        sums[i] += 1.0 / arm
        counts[i] += 1
    assert r.best_k == 2 and r.best_mean == pytest.approx(0.5)


def test_score_fn_gets_standardised_bootstrap_subsample() -> None:
    seen: list[np.ndarray] = []

    def score_fn(states: np.ndarray, labels: np.ndarray) -> float:
        seen.append(states)
        assert labels.shape == (states.shape[0],)
        return 0.0

    x = three_blobs(2, 2) * 100.0 + 7.0
    select_k(x, [2, 3], 2, seed=0, score_fn=score_fn, subsample=60)
    assert [s.shape for s in seen] == [(60, 2), (60, 2)]
    z = (x - x.mean(0)) / x.std(0)
    for s in seen:  # rows of the standardised states, with repeats
        assert np.abs(s).max() < 5.0
        assert np.all(np.isclose(s[:, None, :], z[None]).all(-1).any(-1))
    select_k(x, [2], 1, seed=0, score_fn=score_fn, subsample=10_000)
    assert seen[-1].shape == x.shape  # size min(n, subsample)


def test_silhouette_score_fn_degenerate_labels() -> None:
    x = np.random.default_rng(0).normal(size=(10, 2))
    assert silhouette_score_fn(x, np.zeros(10, int)) == -1.0
    assert silhouette_score_fn(x, np.arange(10)) == -1.0
    assert -1.0 <= silhouette_score_fn(x, np.arange(10) % 2) <= 1.0


_X = three_blobs(2, 5, n=10)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"candidates": []}, "non-empty"),
        ({"candidates": [1, 2]}, ">= 2"),
        ({"candidates": [2, 2.5]}, "integers"),
        ({"candidates": [2, 2]}, "repeat"),
        ({"candidates": "23"}, "integers"),
        ({"candidates": 3}, "candidates"),
        ({"candidates": [2, 30]}, r"\[2, 29\]"),
        ({"trials": 1}, "trials"),
        ({"trials": 2.0}, "integer"),
        ({"states": np.zeros(5)}, "2-D"),
        ({"states": np.full((5, 2), np.nan)}, "NaN"),
        ({"subsample": 3}, "subsample"),
    ],
)
def test_bad_inputs(kwargs: dict, match: str) -> None:
    args = {"states": _X, "candidates": [2, 3, 4], "trials": 4, "seed": 0}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        select_k(**args)
