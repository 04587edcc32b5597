"""When a run has learnt: a plateau rule over an epoch's metric, within a maximum.

The IRL epochs run until the feature gap stops falling, a fresh policy (and each
control) until its return on the reward it trains on stops rising: after ``patience``
epochs whose best is no better than the best before them by more than ``tolerance``
of the range the metric has spanned, at least ``min_epochs`` epochs and at most the
run's maximum. The metric is the method's own (``Method.stop_metric``) and never the
true reward, which IRL does not see. ``patience=0`` runs to the maximum.

``Stopper`` tracks the rule for configurations stacked in one run of
``jaxirl.pipeline.run_epochs``: each stops on its own, its state then held while
the others go on, so a configuration of a sweep stops where a single run of it does.
What stopped each, and when, is ``Stopper.record()`` (in ``stopping.json`` of a run
directory).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

TOLERANCE = 0.02


@dataclasses.dataclass(frozen=True)
class Plateau:
    """A plateau rule.

    Attributes:
      metric: the epoch metric it reads (``gap``, ``reward_return``, ...).
      mode: ``"min"`` (lower is better) or ``"max"``.
      patience: epochs without improvement before it stops; 0: never early.
      min_epochs: the fewest epochs.
      tolerance: an improvement counts when it exceeds this share of the range the
        metric has spanned so far.
    """

    metric: str
    mode: str = "max"
    patience: int = 3
    min_epochs: int = 1
    tolerance: float = TOLERANCE

    def __post_init__(self):
        if self.mode not in ("min", "max"):
            raise ValueError(f"Plateau.mode must be 'min' or 'max', got {self.mode!r}")
        if self.patience < 0 or self.min_epochs < 0 or self.tolerance < 0:
            raise ValueError("Plateau's patience, min_epochs and tolerance are >= 0")


def plateaued(values: Sequence[float], rule: Plateau) -> bool:
    """Whether one configuration's metric ``values`` (epoch by epoch, so far) has
    reached a plateau under ``rule``."""
    t = len(values)
    if rule.patience < 1 or t < max(rule.min_epochs, rule.patience + 1):
        return False
    v = np.asarray(values, np.float64) * (1.0 if rule.mode == "max" else -1.0)
    if not np.all(np.isfinite(v)):
        return False
    before, recent = v[: t - rule.patience].max(), v[t - rule.patience:].max()
    return bool(recent <= before + rule.tolerance * (v.max() - v.min()))


class Stopper:
    """The rule over ``n`` stacked configurations with at most ``max_epochs`` each.

    ``update(metrics)`` after every epoch (``metrics[rule.metric]`` of shape ``[n]``)
    returns which are done; ``done`` says so before an epoch (all done: stop);
    ``record()`` what stopped each.
    """

    def __init__(self, rule: Plateau | None, n: int, max_epochs: int):
        self.rule, self.max_epochs = rule, int(max_epochs)
        self.values: list[list[float]] = [[] for _ in range(n)]
        self.stopped_at: list[int | None] = [None] * n
        self.reasons: list[str | None] = [None] * n
        self._check_maximum()

    @property
    def done(self) -> np.ndarray:
        """``[n]`` bool: which configurations train no more."""
        return np.array([s is not None for s in self.stopped_at])

    def update(self, metrics) -> np.ndarray:
        """Takes one epoch's host metrics; returns ``done``."""
        values = None
        if self.rule is not None:
            values = np.asarray(metrics[self.rule.metric], np.float64).reshape(-1)
        for i, seen in enumerate(self.values):
            if self.stopped_at[i] is not None:
                continue
            seen.append(float("nan") if values is None else float(values[i]))
            if self.rule is not None and plateaued(seen, self.rule):
                self.stopped_at[i], self.reasons[i] = len(seen), "plateau"
            elif len(seen) >= self.max_epochs:
                self.stopped_at[i], self.reasons[i] = len(seen), "maximum"
        return self.done

    def _check_maximum(self) -> None:
        if self.max_epochs < 1:
            for i in range(len(self.values)):
                self.stopped_at[i], self.reasons[i] = 0, "maximum"

    def record(self) -> list[dict]:
        """Per configuration: its epochs, why it stopped (``plateau``, ``maximum``,
        or None while it runs), the maximum and the rule."""
        rule = None if self.rule is None else dataclasses.asdict(self.rule)
        return [{"epochs": len(v) if s is None else s, "reason": r,
                 "max_epochs": self.max_epochs, "rule": rule}
                for v, s, r in zip(self.values, self.stopped_at, self.reasons)]


__all__ = ["TOLERANCE", "Plateau", "Stopper", "plateaued"]
