"""jaxirl.stopping: the plateau rule on synthetic curves (a saturating one stops, a
climb runs to the maximum, NaN never stops), ``Stopper`` over stacked configurations,
and ``pipeline.run_epochs`` holding a stopped configuration while the others train."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from jaxirl import pipeline
from jaxirl.stopping import TOLERANCE, Plateau, Stopper, plateaued

MAX = 50


def stop_epoch(curve, rule: Plateau, max_epochs: int = MAX):
    """``(epochs, reason)`` of one configuration fed ``curve(t)``, t = 0, 1, ..."""
    s = Stopper(rule, 1, max_epochs)
    for t in range(max_epochs + 10):
        if s.done.all():
            break
        s.update({rule.metric: np.array([curve(t)])})
    (rec,) = s.record()
    return rec["epochs"], rec["reason"]


# ------------------------------------------------------------------ the rule
def test_saturating_curve_stops_on_a_plateau():
    rule = Plateau("m", "max", patience=3, min_epochs=5)
    epochs, reason = stop_epoch(lambda t: 1 - math.exp(-t / 2), rule)
    assert reason == "plateau"
    assert max(rule.min_epochs, rule.patience + 1) <= epochs < MAX
    # the epoch is the first at which the rule holds on the curve so far
    curve = [1 - math.exp(-t / 2) for t in range(epochs)]
    assert plateaued(curve, rule)
    assert not any(plateaued(curve[:t], rule) for t in range(epochs))


def test_min_epochs_holds_a_plateau_back():
    rule = Plateau("m", "max", patience=3, min_epochs=30)
    epochs, reason = stop_epoch(lambda t: 1 - math.exp(-t / 2), rule)
    assert (epochs, reason) == (30, "plateau")  # plateaued long before, held to 30


def test_linear_climb_runs_to_the_maximum():
    rule = Plateau("m", "max", patience=3, min_epochs=1)
    assert stop_epoch(lambda t: 0.1 * t, rule) == (MAX, "maximum")
    # falling under mode "max" is no improvement: it stops
    assert stop_epoch(lambda t: -0.1 * t, rule)[1] == "plateau"


def test_mode_min_stops_on_a_falling_then_flat_gap():
    rule = Plateau("gap", "min", patience=3, min_epochs=5)

    def gap(t):  # falls for 5 epochs, then flat
        return max(1.0 - 0.2 * t, 0.05)

    epochs, reason = stop_epoch(gap, rule)
    assert reason == "plateau"
    # at its floor from epoch 6 (t = 5); 3 epochs without gain after it end at 9
    assert epochs == 9
    # the same curve read as "max" stops as soon as it may: it only falls
    assert stop_epoch(gap, Plateau("gap", "max", 3, 5)) == (5, "plateau")
    # a falling gap is improvement under "min": a steady fall runs to the maximum
    assert stop_epoch(lambda t: 1.0 - 0.01 * t, rule) == (MAX, "maximum")


@pytest.mark.parametrize("patience,min_epochs", [(3, 5), (3, 1), (6, 2), (1, 0), (4, 4)])
def test_flat_curve_stops_at_the_first_epoch_it_may(patience, min_epochs):
    rule = Plateau("m", "max", patience, min_epochs)
    assert stop_epoch(lambda t: 0.7, rule) == (max(min_epochs, patience + 1), "plateau")


def test_patience_zero_never_stops_early():
    rule = Plateau("m", "max", patience=0, min_epochs=1)
    assert stop_epoch(lambda t: 0.7, rule) == (MAX, "maximum")
    assert stop_epoch(lambda t: 1 - math.exp(-t / 2), rule) == (MAX, "maximum")
    assert not plateaued([1.0] * 100, rule)


def test_nan_never_triggers_a_plateau():
    rule = Plateau("m", "max", patience=3, min_epochs=1)
    assert not plateaued([0.5, float("nan"), 0.5, 0.5, 0.5], rule)
    assert not plateaued([float("nan")] * 10, rule)
    assert stop_epoch(lambda t: float("nan"), rule) == (MAX, "maximum")
    # a NaN once stays in the history: the flat curve after it never plateaus
    assert stop_epoch(lambda t: float("nan") if t == 2 else 0.7, rule) == (MAX, "maximum")
    assert stop_epoch(lambda t: float("inf") if t == 2 else 0.7, rule) == (MAX, "maximum")


def test_tolerance_is_a_share_of_the_range_spanned():
    # range 1.0 (0 -> 1); the last 3 epochs improve the best by `gain`
    rule = Plateau("m", "max", patience=3, min_epochs=1)
    for gain, stops in [(0.5 * TOLERANCE, True), (2 * TOLERANCE, False)]:
        values = [0.0, 1.0, 1.0, 1.0, 1.0 + gain]
        assert plateaued(values, rule) is stops, gain
    assert not plateaued([0.0, 1.0, 1.0, 1.0, 1.0 + 0.5 * TOLERANCE],
                         Plateau("m", "max", 3, 1, tolerance=0.0))


def test_too_few_epochs_never_plateau():
    rule = Plateau("m", "max", patience=3, min_epochs=1)
    assert not plateaued([], rule)
    assert not plateaued([1.0, 1.0, 1.0], rule)  # patience + 1 = 4 needed
    assert plateaued([1.0, 1.0, 1.0, 1.0], rule)


def test_invalid_rules_are_refused():
    with pytest.raises(ValueError, match="mode"):
        Plateau("m", "up")
    for kw in [{"patience": -1}, {"min_epochs": -1}, {"tolerance": -0.1}]:
        with pytest.raises(ValueError):
            Plateau("m", **kw)


# ------------------------------------------------------------------- Stopper
CURVES = (
    lambda t: 1 - math.exp(-t),  # saturates fast
    lambda t: 1 - math.exp(-t / 4),  # saturates slowly
    lambda t: 0.1 * t,  # climbs: runs to the maximum
)


def test_stopper_stops_each_configuration_on_its_own():
    rule = Plateau("m", "max", patience=3, min_epochs=5)
    alone = [stop_epoch(c, rule, 40) for c in CURVES]
    assert alone[0][0] < alone[1][0] < alone[2][0] == 40
    assert [r for _, r in alone] == ["plateau", "plateau", "maximum"]

    s = Stopper(rule, 3, 40)
    assert not s.done.any()
    records, done_at = {}, {}
    for t in range(60):
        if s.done.all():
            break
        done = s.update({"m": np.array([c(t) for c in CURVES]), "other": np.zeros(3)})
        assert done.dtype == bool and done.shape == (3,)
        np.testing.assert_array_equal(done, s.done)
        for i in np.flatnonzero(done):
            records.setdefault(i, s.record()[i])
            done_at.setdefault(i, t + 1)
            assert s.record()[i] == records[i]  # later updates leave it be
            assert len(s.values[i]) == records[i]["epochs"]
    assert t == 40  # the loop ends after the last one's 40th epoch
    rec = s.record()
    assert [(r["epochs"], r["reason"]) for r in rec] == alone
    assert [done_at[i] for i in range(3)] == [e for e, _ in alone]
    for r in rec:
        assert r["max_epochs"] == 40
        assert r["rule"] == {"metric": "m", "mode": "max", "patience": 3,
                             "min_epochs": 5, "tolerance": TOLERANCE}
    # the values seen are the curves up to each stop, the later ones ignored
    for i, c in enumerate(CURVES):
        np.testing.assert_allclose(s.values[i], [c(t) for t in range(alone[i][0])])


def test_stopper_record_while_running_and_without_a_rule():
    s = Stopper(Plateau("m", "max", 3, 5), 2, 10)
    assert s.record() == [{"epochs": 0, "reason": None, "max_epochs": 10,
                           "rule": s.record()[0]["rule"]}] * 2
    s.update({"m": np.array([0.1, 0.2])})
    assert [(r["epochs"], r["reason"]) for r in s.record()] == [(1, None), (1, None)]

    s = Stopper(None, 2, 4)  # no rule: the maximum alone, no metric read
    for _ in range(4):
        s.update({})
    assert s.done.all()
    assert s.record() == [{"epochs": 4, "reason": "maximum", "max_epochs": 4,
                           "rule": None}] * 2


def test_stopper_without_epochs_is_done_at_once():
    s = Stopper(Plateau("m"), 3, 0)
    assert s.done.all()
    assert [(r["epochs"], r["reason"]) for r in s.record()] == [(0, "maximum")] * 3


# ------------------------------------------------- run_epochs with a stopper
def step(state, target):
    """A pure epoch step: ``x`` moves a share ``a`` towards ``target`` plus ``b``;
    its metric is the new ``x``, and the epoch counted."""
    x = state["x"] + state["a"] * (target - state["x"]) + state["b"]
    new = {**state, "x": x, "n": state["n"] + 1}
    return new, {"m": x, "n": new["n"]}


def init(a: float, b: float):
    f = jnp.float32
    return {"x": f(0.0), "a": f(a), "b": f(b), "n": jnp.int32(0)}


CONFIGS = ((0.6, 0.0), (0.3, 0.0), (0.0, 0.25))  # fast, slow, a climb
RULE = Plateau("m", "max", patience=2, min_epochs=3)
TARGET = jnp.float32(1.0)


def single_run(a, b, max_epochs, epochs=100):
    stopper = Stopper(RULE, 1, max_epochs)
    final, metrics = pipeline.run_epochs(
        step, pipeline.stack([init(a, b)]), TARGET, epochs, stopper=stopper)
    return final, metrics, stopper.record()[0]


@pytest.mark.parametrize("chunk_size", [None, 2])  # 2: chunks of 2, the last padded
def test_run_epochs_holds_a_stopped_configuration(chunk_size):
    max_epochs = 15
    stopper = Stopper(RULE, 3, max_epochs)
    states = pipeline.stack([init(a, b) for a, b in CONFIGS])
    final, metrics = pipeline.run_epochs(step, states, TARGET, 100, chunk_size,
                                         stopper=stopper)
    rec = stopper.record()
    stops = [r["epochs"] for r in rec]
    assert [r["reason"] for r in rec] == ["plateau", "plateau", "maximum"]
    assert stops[0] < stops[1] < stops[2] == max_epochs

    # the loop ran until the last one stopped, not the 100 epochs asked for
    assert metrics["m"].shape == (max_epochs, 3)
    n = np.asarray(final["n"])
    np.testing.assert_array_equal(n, stops)  # each state trained its own epochs

    for i, (a, b) in enumerate(CONFIGS):
        e = stops[i]
        # its metrics rows after its stop repeat its last one
        m = metrics["m"][:, i]
        np.testing.assert_array_equal(m[e:], np.full(max_epochs - e, m[e - 1]))
        np.testing.assert_array_equal(metrics["n"][e:, i], e)
        np.testing.assert_array_equal(metrics["n"][:e, i], np.arange(1, e + 1))
        # its state is frozen where it stopped: its x is its metric of that epoch
        assert float(final["x"][i]) == float(m[e - 1])
        # and what a run of it alone gives: same stop, same state, same metrics
        one, one_metrics, one_rec = single_run(a, b, max_epochs)
        assert one_rec == rec[i]
        assert one_metrics["m"].shape == (e, 1)
        np.testing.assert_allclose(one_metrics["m"][:, 0], m[:e], rtol=1e-6)
        np.testing.assert_allclose(float(one["x"][0]), float(final["x"][i]), rtol=1e-6)
        assert int(one["n"][0]) == e

    # the moving configurations kept training while another was held
    assert len(set(np.round(metrics["m"][stops[0]:stops[1], 1], 6))) > 1
    assert np.all(np.diff(metrics["m"][:, 2]) > 0)


def test_run_epochs_ends_when_all_plateau():
    configs = CONFIGS[:2]
    stopper = Stopper(RULE, 2, 100)
    states = pipeline.stack([init(a, b) for a, b in configs])
    final, metrics = pipeline.run_epochs(step, states, TARGET, 100, stopper=stopper)
    stops = [r["epochs"] for r in stopper.record()]
    assert all(r["reason"] == "plateau" for r in stopper.record())
    assert metrics["m"].shape == (max(stops), 2)
    np.testing.assert_array_equal(np.asarray(final["n"]), stops)
    # the step's own epochs bound the loop too, the stopper then not done
    stopper = Stopper(RULE, 2, 100)
    _, metrics = pipeline.run_epochs(step, states, TARGET, 2, stopper=stopper)
    assert metrics["m"].shape == (2, 2)
    assert [(r["epochs"], r["reason"]) for r in stopper.record()] == [(2, None)] * 2
