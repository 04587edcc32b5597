"""Work beside a run (jaxirl.overlap): its result, its error, and stopping it."""

import threading
import time

import pytest

from jaxirl import overlap


def _epochs(n, callbacks, delay=0.01):
    """A stand-in for a computation of ``n`` epochs with callbacks between them."""
    for e in range(n):
        time.sleep(delay)
        for cb in callbacks:
            cb(e, {}, lambda: None)
    return n


def test_side_returns_its_result_and_runs_on_its_own_thread():
    seen = []

    def fn(n, callbacks):
        seen.append(threading.current_thread().name)
        return _epochs(n, callbacks)

    side = overlap.Side(fn, 3)
    (res, seconds), = [side.result()]
    side.close()
    assert res == 3 and seconds > 0 and seen == ["jaxirl-side"]


def test_side_raises_its_error_where_the_result_is_read():
    def fn(callbacks):
        raise ValueError("bad baseline")

    side = overlap.Side(fn)
    with pytest.raises(ValueError, match="bad baseline"):
        side.result()
    side.close()


def test_close_stops_a_running_side_at_its_next_epoch():
    side = overlap.Side(_epochs, 10_000)
    t0 = time.perf_counter()
    side.close()  # well before 10,000 epochs
    assert time.perf_counter() - t0 < 5
    with pytest.raises(overlap.Stopped):
        side.result()
