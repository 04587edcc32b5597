"""A single run and a sweep, each from its config to its directory, for every method.

``run(cfg)`` is what ``python -m jaxirl.train`` does, ``sweep(cfg)`` what
``python -m jaxirl.sweep`` does; both read a method only through its ``Method`` value
(``jaxirl.methods``) and run the pipeline's functions in order (``jaxirl.pipeline``):
a single run is a sweep of one configuration through the same epoch loop, with a
checkpoint after every epoch so it can be resumed.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable
from typing import Any

import jax
import numpy as np
from tqdm.auto import tqdm

from jaxirl import checkpoint, distributed, outputs, overlap, pipeline, run_scores
from jaxirl.errors import UserError
from jaxirl.methods import (
    BASELINE,
    Method,
    configurations,
    get_method,
    get_methods,
    sweep_config,
)
from jaxirl.methods.shared import sweep_seeds
from jaxirl.methods.poly import baseline as poly_baseline
from jaxirl.pipeline import index, stack
from jaxirl.provenance import provenance
from jaxirl.run_config import RunConfig


# ---------------------------------------------------------------------- one run
PROVENANCE = "provenance.json"
STOPPING = "stopping.json"  # what ended the IRL epochs and each fresh policy's


def _claim(out: str, cfg: RunConfig) -> bool:
    """Whether this process claimed ``out`` for ``cfg``: created if absent, empty, and
    its ``config.json`` written by this process first (an exclusive create, so of two
    runs that chose it at once one claims it)."""
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as e:
        raise UserError(f"cannot create the run directory {out}: {e.strerror or e}"
                        ) from None
    if os.listdir(out):
        return False
    config = dataclasses.replace(cfg, out=out).to_dict()
    return checkpoint.atomic_write_json(os.path.join(out, "config.json"), config,
                                        exclusive=True)


def _prepare_dir(cfg: RunConfig, resume: bool, next_free: bool) -> RunConfig:
    """``cfg`` with the run directory it claimed (``resume``: its own). Where
    ``cfg.out`` is taken, ``next_free`` claims the first free of ``<out>-1``,
    ``<out>-2``, ... instead of refusing."""
    if resume:  # code other than the run's own continues it: the record says so
        made = outputs.read_json(cfg.out, PROVENANCE)
        now = provenance()
        if made is not None and made.get("source_hash") != now["source_hash"]:
            now["resumed_from"] = made
            checkpoint.atomic_write_json(os.path.join(cfg.out, PROVENANCE), now)
        return cfg
    out, n = cfg.out, 0
    while not _claim(out, cfg):
        if not next_free:
            raise UserError(
                f"run directory {cfg.out} exists and is not empty; resume it with "
                f"--resume {cfg.out} or choose another --out"
            )
        n += 1
        out = f"{cfg.out}-{n}"
    cfg = dataclasses.replace(cfg, out=out)
    checkpoint.atomic_write_json(os.path.join(out, PROVENANCE), provenance())
    return cfg


def _progress(total, initial, desc, enabled):
    bar = tqdm(total=total, initial=initial, desc=desc, unit="epoch",
               disable=not enabled, dynamic_ncols=True)

    def update(epoch, metrics, get_states):
        post = {"ret": f"{float(metrics['rollout_return'][0]):.1f}"}
        if "gap" in metrics:  # the feature-matching methods'
            post = {"gap": f"{float(metrics['gap'][0]):.4f}", **post}
        bar.set_postfix(**post)
        bar.update(1)

    return bar, update


def _train_irl(cfg, method, machine, state, expert, progress, log):
    """The IRL epochs of one run, resumed from its checkpoint if there is one, until
    the method's criterion plateaus (``Method.stop_metric``) or ``cfg.epochs``.
    Returns ``(final state, metrics rows, the stopper)``."""
    ckpt = os.path.join(cfg.out, "checkpoint.msgpack")
    history: list[dict] = []
    stopper = pipeline.irl_stopper(cfg, 1, method.stop_metric)
    if os.path.exists(ckpt):
        state = checkpoint.load(ckpt, state)
        history = outputs.read_metrics(cfg.out)[: int(state.epoch)]
        for row in history:  # the rule sees the epochs run before
            stopper.update({k: np.asarray([v]) for k, v in row.items()
                            if isinstance(v, (int, float))})
        log(f"resuming {cfg.out} at epoch {int(state.epoch)}/{cfg.epochs}")
    start = int(state.epoch)

    def record(epoch, metrics, get_states):  # metrics row and checkpoint, every epoch
        history.append(outputs.metrics_row(start + epoch, index(metrics, 0)))
        outputs.write_metrics(cfg.out, history)
        # row 0 sliced on the host: eager slicing compiles a program per leaf shape
        checkpoint.save(ckpt, index(checkpoint.to_host(get_states()), 0))

    bar, update = _progress(cfg.epochs, start, "IRL", progress)
    final, _ = pipeline.run_epochs(
        machine.irl.step, stack([state]), expert, cfg.epochs - start,
        callbacks=[record, update], stopper=stopper,
    )
    bar.close()
    return final, history, stopper


def run(cfg: RunConfig, *, resume: bool = False, progress: bool = True,
        log: Callable[[str], Any] = print, next_free: bool = False) -> dict:
    """Runs (or resumes) one run of ``cfg.method`` in ``cfg.out``; returns its row.

    Nothing is created on a bad input (``UserError`` and the data errors are raised
    before the run directory exists). The directory is claimed when the run starts
    (``next_free``: where ``cfg.out`` is taken, the first free ``<out>-<n>``; the
    row's ``run_dir`` says which), so runs started at once each get their own. It
    holds ``config.json``, ``provenance.json`` (``jaxirl.provenance``: the code and
    the machine that made it), ``metrics.jsonl``, ``checkpoint.msgpack``,
    ``table_row.json``, the learned reward (``reward.msgpack``/``reward.json``) where
    the method leaves one, and its figures.
    """
    cfg = cfg.resolved()  # (a resolved config stays as it is)
    method = get_method(cfg.method)
    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    method.check(cfg)  # what the config alone can tell, before any data
    data = pipeline.load_data(cfg, log)
    cfg = pipeline.with_demonstrations(cfg, data)
    method.check(cfg, data)
    timings["demos_s"] = time.perf_counter() - t0
    cfg = _prepare_dir(cfg, resume, next_free)
    side = (overlap.Side(poly_baseline, cfg, data) if method.baseline and cfg.baseline
            else None)  # it needs nothing of the setup: it starts first
    try:
        s = method.setup(cfg, data)
        timings.update(s.timings)
        t1 = time.perf_counter()
        final, history, irl_stop = _train_irl(cfg, method, s.machine, s.state,
                                              s.expert, progress, log)
        timings["irl_s"] = time.perf_counter() - t1
        returns, learned, agreement, baseline, stopping = run_scores.scores(
            cfg, method, s, final, data, timings, side)
        stopping = {"irl": irl_stop.record()[0], **stopping}
        checkpoint.atomic_write_json(os.path.join(cfg.out, STOPPING), stopping)
    except KeyboardInterrupt as e:  # where to resume: the directory claimed
        e.run_dir = cfg.out
        raise
    finally:  # an interrupted run stops the baseline at its next epoch
        if side is not None:
            side.close()
    timings["total_s"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    method.figures(cfg, history, s, learned, data, baseline)
    timings["plots_s"] = time.perf_counter() - t1
    last = history[-1] if history else {}
    row = {
        "env": cfg.spec.name, "run_dir": cfg.out, "method": method.name,
        "label": method.label,
        "features": method.features, "width_method": None, "k": None,
        "k_source": None, "silhouette": None, **s.row,
        "final_gap": None if last.get("gap") is None else float(last["gap"]),
        "returns": returns, "normalised": run_scores.normalised(returns),
        **agreement,
        "scored_policy": method.scored_policy, "action_cost": cfg.action_cost,
        "stopping": stopping,
        "poly_baseline": baseline,
        "timings_s": {name: round(v, 2) for name, v in timings.items()},
        "provenance": outputs.read_json(cfg.out, PROVENANCE),
    }
    checkpoint.atomic_write_json(os.path.join(cfg.out, "table_row.json"), row)
    return row


# ------------------------------------------------------------------------ a sweep
@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """A sweep: the run settings shared by all configurations, and what varies.

    ``methods``: ``rbf`` (K x width methods x seeds) and any others of
    ``jaxirl.methods``, each over the same seeds. ``method_epochs``: the IRL epochs of
    a method other than rbf where not ``run.epochs`` (``python -m jaxirl.sweep`` gives
    ``jaxirl.train``'s defaults: the method's ``epoch_scale`` times the
    environment's).
    """

    run: RunConfig
    ks: tuple[int, ...]
    width_methods: tuple[str, ...]
    seeds: int = 3
    chunk_size: int | None = None
    out: str = "sweeps/sweep"
    methods: tuple[str, ...] = ("rbf",)
    method_epochs: dict[str, int] | None = None


def method_config(cfg: SweepConfig, method: str) -> RunConfig:
    """The ``RunConfig`` of ``method`` in a sweep (its seeds' single runs, but for the
    seed): ``cfg.run`` with that method and its epochs."""
    return sweep_config(cfg, get_method(method))


def _check(cfg: SweepConfig) -> tuple[Method, ...]:
    """The sweep's methods; ``UserError`` for a name that is not one, or a count
    below 1."""
    if not cfg.methods:
        raise UserError("--methods names no method")
    chosen = get_methods(cfg.methods)
    if cfg.seeds < 1:
        raise UserError("--seeds must be >= 1")
    for m, e in (cfg.method_epochs or {}).items():
        if int(e) < 1:
            raise UserError(f"the epochs of {m} must be >= 1, got {e}")
    return chosen


_TABLE_I = ("best_k", "silhouette", "final_gap", "method", "bandit", "irl_wall_s")


def _part(m: Method, cfg: SweepConfig, data, progress: bool, t0: float, selected: bool):
    """``m``'s ``SweepPart`` (``selected``: one of the sweep's methods, not only a
    baseline run beside one)."""
    if m.sweep is None:
        return sweep_seeds(m, cfg, data, progress, t0)
    return m.sweep(cfg, data, progress, t0, selected=selected)


def sweep(cfg: SweepConfig, progress: bool = True, log=print) -> dict[str, Any]:
    """Runs a sweep and writes its directory; returns the rows and Table I summary.

    Each of ``cfg.methods`` adds its part (``Method.sweep``; by default its seeds
    stacked through its step, ``methods.base.sweep_seeds``: per-seed returns in
    ``seed_returns``, metrics under ``method_metrics``), in the registry's order; the
    polynomial baseline runs beside a method whose ``baseline`` is set unless
    ``run.baseline`` is off. With several processes (``jaxirl.distributed``), every
    process calls this with the same ``cfg`` and gets the same result; the
    configurations are trained and evaluated where their devices are, and only
    process 0 shows progress and writes the directory.
    """
    t0 = time.perf_counter()
    rc = cfg.run
    chosen = _check(cfg)
    data = distributed.process_0_first(lambda: pipeline.load_data(rc, log))
    rc = pipeline.with_demonstrations(rc, data)
    cfg = dataclasses.replace(cfg, run=rc)
    for m in chosen:
        m.check(rc, data, cfg)
    distributed.assert_same(data.expert_obs, "demonstrations")
    main = distributed.is_main()
    if main:
        os.makedirs(cfg.out, exist_ok=True)
    with_baseline = rc.baseline and any(m.baseline for m in chosen)
    names = [m.name for m in chosen] + ([BASELINE.name] if with_baseline else [])
    parts = {m: _part(m, cfg, data, progress and main, t0, m in chosen)
             for m in get_methods(names)}
    return _finish(cfg, chosen, data, parts, t0)


def _finish(cfg: SweepConfig, chosen, data, parts, t0) -> dict[str, Any]:
    """Table I, the markdown table and (process 0) the sweep directory; the result of
    ``sweep``. Table I's bandit entries are rbf's (None without it)."""
    rc = cfg.run
    rows, curves, extra, metrics = [], {}, {}, {}
    table_i = dict.fromkeys(_TABLE_I)
    confs: list = []
    for m, part in parts.items():
        rows += part.rows
        curves.update(part.curves)
        table_i.update(part.table_i or {})
        if part.main is not None:
            metrics, confs = part.main, part.configurations
        elif m in chosen and part.metrics is not None:
            extra[m.name] = part.metrics
    others = [m for m in chosen if parts[m].main is None]
    table_i = {
        "env": rc.spec.name, "best_k": table_i["best_k"],
        "silhouette": table_i["silhouette"], "final_gap": table_i["final_gap"],
        "method": table_i["method"],
        "expert_return": data.demos.metadata.get("expert_mean_return"),
        "bandit": table_i["bandit"],
        "configurations": len(confs) + cfg.seeds * len(others),
        "devices": len(jax.devices()), "processes": jax.process_count(),
        "wall_s": round(time.perf_counter() - t0, 1),
        "irl_wall_s": table_i["irl_wall_s"] and round(table_i["irl_wall_s"], 1),
    }
    epochs = {m.name: sweep_config(cfg, m).epochs for m in others}
    md = outputs.format_markdown(rows, rc, cfg.seeds, epochs)
    config = {
        "run": rc.to_dict(), "ks": list(cfg.ks),
        "width_methods": list(cfg.width_methods), "seeds": cfg.seeds,
        "chunk_size": cfg.chunk_size, "configurations": [list(c) for c in confs],
        "methods": [m.name for m in chosen], "method_epochs": epochs,
    }
    if distributed.is_main():  # process 0 alone writes
        outputs.write_sweep(cfg.out, rows, table_i, metrics, curves, md, config, extra)
    return {"rows": rows, "table_i": table_i, "metrics": metrics, "markdown": md,
            "method_metrics": extra}


__all__ = ["SweepConfig", "configurations", "method_config", "run", "sweep"]
