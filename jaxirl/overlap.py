"""Host work beside the device: threads that overlap what a run waits on.

XLA releases the GIL while it computes, so on a machine of several cores a thread can
play a policy's gymnasium episodes, or compile and train an independent computation,
while the run trains the next policy. Every computation keeps its own inputs and
seeds, so the numbers are those of the same work done in order. With several
processes everything runs inline, in order: their collectives must keep one order.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import jax


def inline() -> bool:
    """Whether host work runs inline, in order (several processes)."""
    return jax.process_count() > 1


def now(fn: Callable[[], Any]) -> Future:
    """``fn()`` run at once, as a finished ``Future``."""
    f: Future = Future()
    f.set_result(fn())
    return f


def host_worker() -> ThreadPoolExecutor | None:
    """One worker thread for the gymnasium episodes, which then run while the device
    trains the next policy (XLA releases the GIL); None with several processes, whose
    collectives must keep one order."""
    return None if inline() else ThreadPoolExecutor(1, "jaxirl-eval")


def resolved(returns: dict[str, Any]) -> dict[str, Any]:
    """``returns`` with every ``Future`` replaced by its result (waiting for it)."""
    return {k: v.result() if isinstance(v, Future) else v for k, v in returns.items()}


class Stopped(Exception):
    """Raised between the epochs of a side computation once the run has stopped."""


class Side:
    """``fn(*args, callbacks=...)`` computed beside a run on a thread of its own (the
    polynomial baseline, which needs nothing of the run); inline with several
    processes. ``fn`` passes ``callbacks`` to its epoch loops, which stop it at the
    next epoch once ``close`` is called."""

    def __init__(self, fn: Callable[..., Any], *args):
        self.stop = threading.Event()
        self.future: Future = Future()
        self.thread = None

        def timed():
            t0 = time.perf_counter()
            res = fn(*args, callbacks=[self._check])
            return res, time.perf_counter() - t0

        if inline():
            self._fill(timed)
        else:
            self.thread = threading.Thread(target=self._fill, args=(timed,),
                                           name="jaxirl-side")
            self.thread.start()

    def _check(self, *_):  # an epoch callback
        if self.stop.is_set():
            raise Stopped

    def _fill(self, fn: Callable[[], Any]) -> None:
        try:
            self.future.set_result(fn())
        except BaseException as e:  # noqa: BLE001  (re-raised by result())
            self.future.set_exception(e)

    def result(self):
        """``(fn(*args), seconds it took)``, once it is done (its error, if it failed)."""
        return self.future.result()

    def close(self) -> None:
        """Stops the computation at its next epoch if it still runs; joins it."""
        self.stop.set()
        if self.thread is not None:
            self.thread.join()
