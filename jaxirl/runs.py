"""A single run and a sweep, each from its config to its directory.

``run(cfg)`` is what ``python -m jaxirl.train`` does, ``sweep(cfg)`` what
``python -m jaxirl.sweep`` does; both are the pipeline's functions in order
(``jaxirl.pipeline``), a single run being a sweep of one configuration through the same
epoch loop, with a checkpoint after every epoch so it can be resumed.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import jax
from tqdm.auto import tqdm

from jaxirl import bandit, checkpoint, distributed, outputs, pipeline, widths
from jaxirl.errors import UserError
from jaxirl.evaluation import summarise_returns
from jaxirl.families import RBF
from jaxirl.pipeline import index, stack
from jaxirl.run_config import RunConfig, run_keys, validate


# ---------------------------------------------------------------------- one run
def _prepare_dir(cfg: RunConfig, resume: bool) -> None:
    if not resume:
        if os.path.exists(cfg.out) and os.listdir(cfg.out):
            raise UserError(
                f"run directory {cfg.out} exists and is not empty; resume it with "
                f"--resume {cfg.out} or choose another --out"
            )
        os.makedirs(cfg.out, exist_ok=True)
        checkpoint.atomic_write_json(os.path.join(cfg.out, "config.json"), cfg.to_dict())


def _choose_k(cfg: RunConfig, expert_obs, timings) -> tuple[int, str, float | None]:
    """``(K, "given" | "bandit", silhouette)``; the bandit's history to bandit.json."""
    if cfg.k is not None:
        return int(cfg.k), "given", None
    t0 = time.perf_counter()
    res = bandit.select_k(expert_obs, cfg.k_candidates, cfg.bandit_trials, cfg.seed)
    timings["bandit_s"] = time.perf_counter() - t0
    checkpoint.atomic_write_json(os.path.join(cfg.out, "bandit.json"), res.to_dict())
    return int(res.best_k), "bandit", float(res.best_mean)


def _progress(total, initial, desc, enabled):
    bar = tqdm(total=total, initial=initial, desc=desc, unit="epoch",
               disable=not enabled, dynamic_ncols=True)

    def update(epoch, metrics, get_states):
        post = {"ret": f"{float(metrics['rollout_return'][0]):.1f}"}
        if "gap" in metrics:  # the feature-matching methods' (jaxirl.methods)
            post = {"gap": f"{float(metrics['gap'][0]):.4f}", **post}
        bar.set_postfix(**post)
        bar.update(1)

    return bar, update


def _train_irl(cfg, machine, state, expert, progress, log):
    """The IRL epochs of one run, resumed from its checkpoint if there is one."""
    ckpt = os.path.join(cfg.out, "checkpoint.msgpack")
    history: list[dict] = []
    if os.path.exists(ckpt):
        state = checkpoint.load(ckpt, state)
        history = outputs.read_metrics(cfg.out)[: int(state.epoch)]
        log(f"resuming {cfg.out} at epoch {int(state.epoch)}/{cfg.epochs}")
    start = int(state.epoch)

    def record(epoch, metrics, get_states):  # metrics row and checkpoint, every epoch
        history.append(outputs.metrics_row(start + epoch, index(metrics, 0)))
        outputs.write_metrics(cfg.out, history)
        checkpoint.save(ckpt, index(get_states(), 0))

    bar, update = _progress(cfg.epochs, start, "IRL", progress)
    final, _ = pipeline.run_epochs(
        machine.irl.step, stack([state]), expert, cfg.epochs - start,
        callbacks=[record, update],
    )
    bar.close()
    return final, history


def _now(fn: Callable[[], Any]) -> Future:
    """``fn()`` run at once, as a finished ``Future``."""
    f: Future = Future()
    f.set_result(fn())
    return f


def _host_worker() -> ThreadPoolExecutor | None:
    """One worker thread for the gymnasium episodes, which then run while the device
    trains the next policy (XLA releases the GIL); None with several processes, whose
    collectives must keep one order."""
    return ThreadPoolExecutor(1, "jaxirl-eval") if jax.process_count() == 1 else None


def _resolved(returns: dict[str, Any]) -> dict[str, Any]:
    return {k: v.result() if isinstance(v, Future) else v for k, v in returns.items()}


def _evaluate(cfg, machine, final, data, control_rewards=None,
              worker: ThreadPoolExecutor | None = None) -> dict[str, Any]:
    """Every policy's true return: IRL policy, fresh policy, controls.

    ``control_rewards(learned, key) -> (constant, random)`` makes the controls'
    rewards (default ``pipeline.control_rewards``, for linear families). Given a
    ``worker``, each policy's gymnasium episodes run on it while the next policy
    trains, and the returns are ``Future`` s (``_resolved``); the numbers are the same
    (every evaluation has its own seeds)."""
    control_rewards = control_rewards or pipeline.control_rewards
    meta = data.demos.metadata
    submit = worker.submit if worker is not None else _now

    def ev(st, role):
        return submit(lambda: summarise_returns(
            pipeline.evaluate_policies(machine, st.ppo_state, cfg.eval_episodes, role)))

    rewards = jax.device_get(final.reward_params)
    fresh = pipeline.train_fresh(machine, cfg, rewards, [cfg.seed], data.expert)
    ret = {
        "expert": {"mean": meta.get("expert_mean_return"),
                   "std": meta.get("expert_std_return")},
        "irl_policy": ev(final, "irl_policy"),
        "learned_reward_policy": ev(fresh, "fresh"),
    }
    if cfg.controls:
        keys = run_keys(cfg.seed)
        const, rand = control_rewards(index(rewards, 0), keys.random_weights)
        for name, params in (("constant_control", const), ("random_control", rand)):
            st = pipeline.train_fresh(machine, cfg, stack([params]), [cfg.seed],
                                      data.expert, keys=[keys.control])
            ret[name] = ev(st, "control")
    ret["random_policy"] = submit(lambda: summarise_returns(
        pipeline.random_policy_returns(cfg, cfg.eval_episodes)))
    return ret if worker is not None else _resolved(ret)


def _normalised(returns: dict) -> dict[str, float | None]:
    """Every policy's mean return as ``(score - random) / (expert - random)``."""
    rand, expert = returns["random_policy"]["mean"], returns["expert"]["mean"]
    return {k: pipeline.normalised(v["mean"], rand, expert) for k, v in returns.items()
            if k not in ("expert", "random_policy")}


def _baseline(cfg, data) -> dict | None:
    res = pipeline.run_baseline(cfg, data, [cfg.seed])
    gaps = res.metrics["gap"][:, 0].tolist()
    return {
        "final_gap": gaps[-1],
        "gaps": gaps,
        "learned_reward_policy": summarise_returns(res.returns[0]),
        **res.agreement[0],
    }


def run(cfg: RunConfig, *, resume: bool = False, progress: bool = True,
        log: Callable[[str], Any] = print) -> dict:
    """Runs (or resumes) one IRL run in ``cfg.out``; returns its table row.

    Nothing is created on a bad input (``UserError`` and the data errors are raised
    before the run directory exists). ``cfg.method`` other than ``"rbf"`` (the
    polynomial family, GAIL, AIRL, BC) runs ``jaxirl.methods.run``.
    """
    if cfg.method != "rbf":
        from jaxirl import methods  # imports this module

        return methods.run(cfg, resume=resume, progress=progress, log=log)
    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    data = pipeline.load_data(cfg, log)
    validate(cfg, data.fit_obs)
    timings["demos_s"] = time.perf_counter() - t0
    _prepare_dir(cfg, resume)
    k, k_source, silhouette = _choose_k(cfg, data.fit_obs, timings)
    init = widths.init_rbf_info(data.fit_obs, k, cfg.width_method, cfg.seed,
                                coverage=cfg.coverage,
                                standardiser=pipeline.reward_standardiser(cfg, data.fit_obs))
    machine = pipeline.make_machine(cfg, RBF)
    hp = pipeline.run_hparams(cfg, cfg.width_method == "learned")
    state = machine.irl.init(run_keys(cfg.seed).irl, init.params, hp)
    t1 = time.perf_counter()
    final, history = _train_irl(cfg, machine, state, data.expert, progress, log)
    timings["irl_s"] = time.perf_counter() - t1
    learned = index(jax.device_get(final.reward_params), 0)
    checkpoint.save_reward(cfg.out, learned, {"env": cfg.spec.name,
                                              "width_method": cfg.width_method})
    worker = _host_worker()
    try:  # the evaluations' episodes overlap the training that follows them
        t1 = time.perf_counter()
        returns = _evaluate(cfg, machine, final, data, worker=worker)
        agreement = pipeline.agreements(cfg, stack([learned]), data)[0]
        timings["eval_s"] = time.perf_counter() - t1
        baseline = None
        if cfg.baseline:
            t1 = time.perf_counter()
            baseline = _baseline(cfg, data)
            timings["baseline_s"] = time.perf_counter() - t1
        t1 = time.perf_counter()
        returns = _resolved(returns)
        timings["eval_wait_s"] = time.perf_counter() - t1
    finally:
        if worker is not None:
            worker.shutdown(wait=True, cancel_futures=True)
    if baseline is not None:
        returns["poly_baseline"] = baseline["learned_reward_policy"]
    timings["total_s"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    outputs.write_run_figures(
        cfg.out, cfg, k, history, init.widths, baseline and baseline["gaps"],
        data.expert_obs, learned,
    )
    timings["plots_s"] = time.perf_counter() - t1
    row = {
        "env": cfg.spec.name, "method": "rbf",
        "features": "rbf", "width_method": cfg.width_method, "k": k,
        "k_source": k_source, "silhouette": silhouette,
        "final_gap": float(history[-1]["gap"]), "returns": returns,
        "normalised": _normalised(returns), **agreement,
        "poly_baseline": baseline,
        "timings_s": {name: round(v, 2) for name, v in timings.items()},
    }
    checkpoint.atomic_write_json(os.path.join(cfg.out, "table_row.json"), row)
    return row


# ------------------------------------------------------------------------ a sweep
@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """A sweep: the run settings shared by all configurations, and what varies.

    ``methods``: ``rbf`` (K x width methods x seeds) and any others of
    ``jaxirl.methods.METHODS``, each over the same seeds. ``method_epochs``: the IRL
    epochs of a method other than rbf where not ``run.epochs`` (``python -m
    jaxirl.sweep`` gives ``jaxirl.train``'s defaults: twice the environment's for gail
    and airl).
    """

    run: RunConfig
    ks: tuple[int, ...]
    width_methods: tuple[str, ...]
    seeds: int = 3
    chunk_size: int | None = None
    out: str = "sweeps/sweep"
    methods: tuple[str, ...] = ("rbf",)
    method_epochs: dict[str, int] | None = None


def configurations(cfg: SweepConfig) -> list[tuple[str, int, int]]:
    """``(width_method, K, seed)`` of every rbf configuration, in table order."""
    if "rbf" not in cfg.methods:
        return []
    return [(m, k, s) for m in cfg.width_methods for k in cfg.ks for s in range(cfg.seeds)]


def method_config(cfg: SweepConfig, method: str) -> RunConfig:
    """The ``RunConfig`` of ``method`` in a sweep (its seeds' single runs, but for the
    seed): ``cfg.run`` with that method and its epochs."""
    epochs = (cfg.method_epochs or {}).get(method, cfg.run.epochs)
    return dataclasses.replace(cfg.run, method=method, epochs=epochs)


def _check(cfg: SweepConfig) -> None:
    """Raises ``UserError`` for a method that is not one, or a count below 1."""
    from jaxirl import methods  # imports this module

    if not cfg.methods:
        raise UserError("--methods names no method")
    methods.check_methods(cfg.methods)
    if cfg.seeds < 1:
        raise UserError("--seeds must be >= 1")
    for m, e in (cfg.method_epochs or {}).items():
        if int(e) < 1:
            raise UserError(f"the epochs of {m} must be >= 1, got {e}")


def _init_states(cfg: SweepConfig, machine, expert_obs):
    rc, k_max = cfg.run, max(cfg.ks)
    std = pipeline.reward_standardiser(rc, expert_obs)
    return stack([
        machine.irl.init(
            run_keys(seed).irl,
            widths.init_rbf(expert_obs, k, method, seed, k_max=k_max,
                            coverage=rc.coverage, standardiser=std),
            pipeline.run_hparams(rc, method == "learned"),
        )
        for method, k, seed in configurations(cfg)
    ])


def _rows(cfg, confs, sil, metrics, returns, agree):
    rows = []
    for method in cfg.width_methods:
        for k in cfg.ks:
            idx = [i for i, c in enumerate(confs) if c[0] == method and c[1] == k]
            rows.append(outputs.table_row(
                method, k, sil.get(k), metrics["gap"][-1, idx], returns[idx].mean(1),
                [agree[i] for i in idx],
            ))
    return rows


_RBF_TABLE_I = ("best_k", "silhouette", "final_gap", "method", "bandit", "irl_wall_s")


def _sweep_rbf(cfg: SweepConfig, data, progress: bool, t0: float) -> dict[str, Any]:
    """The rbf part of a sweep (bandit, K x width methods x seeds, fresh policies):
    its rows, metrics, gap curves at the bandit's K and Table I's entries
    (``_RBF_TABLE_I``; ``irl_wall_s`` from ``t0``, the sweep's start)."""
    rc = cfg.run
    bres = bandit.select_k(data.fit_obs, cfg.ks, rc.bandit_trials, rc.seed)
    sil = dict(zip([int(a) for a in bres.arms], [float(x) for x in bres.means]))
    machine = pipeline.make_machine(rc, RBF)
    confs = configurations(cfg)
    bar = tqdm(total=2 * rc.epochs, desc=f"sweep x{len(confs)}", disable=not progress)
    tick = lambda *_: bar.update(1)  # noqa: E731
    final, metrics = pipeline.run_epochs(
        machine.irl.step, _init_states(cfg, machine, data.fit_obs), data.expert,
        rc.epochs, cfg.chunk_size, [tick],
    )
    t_irl = time.perf_counter() - t0
    rewards = distributed.fetch(final.reward_params)
    fresh = pipeline.train_fresh(machine, rc, rewards, [s for *_, s in confs],
                                 data.expert, cfg.chunk_size, callbacks=[tick])
    bar.close()
    returns = pipeline.evaluate_policies(machine, fresh.ppo_state, rc.eval_episodes,
                                         "fresh")
    rows = _rows(cfg, confs, sil, metrics, returns, pipeline.agreements(rc, rewards, data))
    best_k = int(bres.best_k)
    ref_method = "learned" if "learned" in cfg.width_methods else cfg.width_methods[0]
    curves = {
        f"{m} (K={best_k})": metrics["gap"][:, [i for i, c in enumerate(confs)
                                                if c[0] == m and c[1] == best_k]].mean(1)
        for m in cfg.width_methods
    }
    ref_row = next(r for r in rows if r["method"] == ref_method and r["k"] == best_k)
    return {"rows": rows, "metrics": metrics, "curves": curves, "best_k": best_k,
            "silhouette": float(bres.best_mean), "final_gap": ref_row["gap_mean"],
            "method": ref_method, "bandit": bres.to_dict(), "irl_wall_s": t_irl}


def _sweep_method(cfg: SweepConfig, method: str, data, progress: bool):
    """``(table row, metrics, returns [seeds, episodes])`` of gail, airl or bc over
    the sweep's seeds: ``jaxirl.methods``' step over the stacked seeds in one
    ``run_epochs``, then its scored policy (``methods.scored_returns``), as
    ``jaxirl.train --method`` trains and scores each seed."""
    from jaxirl import methods  # imports this module

    mc, seeds = method_config(cfg, method), list(range(cfg.seeds))
    s = methods.setup(mc, data, seeds)
    fresh = mc.epochs if method in methods.REWARD_METHODS else 0
    bar = tqdm(total=mc.epochs + fresh, desc=f"{method} x{len(seeds)}",
               disable=not progress)
    tick = lambda *_: bar.update(1)  # noqa: E731
    final, metrics = pipeline.run_epochs(s.machine.irl.step, s.state, s.expert,
                                         mc.epochs, cfg.chunk_size, [tick])
    returns, rewards = methods.scored_returns(mc, s, final, data, seeds,
                                              cfg.chunk_size, [tick])
    bar.close()
    agree = (pipeline.agreements(mc, rewards, data) if rewards is not None else
             [dict.fromkeys(("corr_expert", "corr_grid", "epic"))] * len(seeds))
    gaps = metrics["gap"][-1] if "gap" in metrics else []
    row = outputs.table_row(method, None, None, gaps, returns.mean(1), agree)
    row.update(scored_policy=methods.SCORED_POLICY[method],
               seed_returns=returns.mean(1).tolist())
    return row, metrics, returns


def sweep(cfg: SweepConfig, progress: bool = True, log=print) -> dict[str, Any]:
    """Runs a sweep and writes its directory; returns the rows and Table I summary.

    ``cfg.methods``' rbf is the K x width methods x seeds sweep; poly is the
    polynomial row (the baseline, also run beside rbf unless ``run.baseline`` is
    off); gail, airl and bc add a row each (``_sweep_method``; per-seed returns in
    ``seed_returns``, metrics under ``method_metrics``). With several processes
    (``jaxirl.distributed``), every process calls this with the same ``cfg`` and gets
    the same result; the configurations are trained and evaluated where their
    devices are, and only process 0 shows progress and writes the directory.
    """
    t0 = time.perf_counter()
    rc = cfg.run
    _check(cfg)
    data = distributed.process_0_first(lambda: pipeline.load_data(rc, log))
    validate(rc, data.fit_obs, ks=cfg.ks, methods=cfg.width_methods)
    distributed.assert_same(data.expert_obs, "demonstrations")
    main = distributed.is_main()
    if main:
        os.makedirs(cfg.out, exist_ok=True)
    rbf = (_sweep_rbf(cfg, data, progress and main, t0) if "rbf" in cfg.methods else
           dict.fromkeys(_RBF_TABLE_I) | {"rows": [], "metrics": {}, "curves": {}})
    rows, curves, extra = rbf["rows"], rbf["curves"], {}
    if "poly" in cfg.methods or (rc.baseline and "rbf" in cfg.methods):
        base = pipeline.run_baseline(method_config(cfg, "poly"), data, range(cfg.seeds))
        rows.append(outputs.table_row("polynomial", None, None, base.metrics["gap"][-1],
                                      base.returns.mean(1), base.agreement))
        rows[-1]["gap_curve"] = curves["polynomial"] = base.metrics["gap"].mean(1).tolist()
        if "poly" in cfg.methods:
            rows[-1]["seed_returns"] = base.returns.mean(1).tolist()
            extra["poly"] = {**base.metrics, "returns": base.returns}
    for m in (m for m in cfg.methods if m not in ("rbf", "poly")):
        row, metrics, returns = _sweep_method(cfg, m, data, progress and main)
        rows.append(row)
        extra[m] = {**metrics, "returns": returns}
    return _finish(cfg, data, rows, rbf, curves, extra, t0)


def _finish(cfg: SweepConfig, data, rows, rbf, curves, extra, t0) -> dict[str, Any]:
    """Table I, the markdown table and (process 0) the sweep directory; the result of
    ``sweep``. Without rbf, Table I's bandit entries are None."""
    rc, confs = cfg.run, configurations(cfg)
    others = [m for m in cfg.methods if m != "rbf"]
    table_i = {
        "env": rc.spec.name, "best_k": rbf["best_k"], "silhouette": rbf["silhouette"],
        "final_gap": rbf["final_gap"], "method": rbf["method"],
        "expert_return": data.demos.metadata.get("expert_mean_return"),
        "bandit": rbf["bandit"], "configurations": len(confs) + cfg.seeds * len(others),
        "devices": len(jax.devices()), "processes": jax.process_count(),
        "wall_s": round(time.perf_counter() - t0, 1),
        "irl_wall_s": rbf["irl_wall_s"] and round(rbf["irl_wall_s"], 1),
    }
    epochs = {m: method_config(cfg, m).epochs for m in others}
    md = outputs.format_markdown(rows, rc, cfg.seeds, epochs)
    config = {
        "run": rc.to_dict(), "ks": list(cfg.ks),
        "width_methods": list(cfg.width_methods), "seeds": cfg.seeds,
        "chunk_size": cfg.chunk_size, "configurations": [list(c) for c in confs],
    }
    if tuple(cfg.methods) != ("rbf",):  # the default's config.json as it always was
        config.update(methods=list(cfg.methods), method_epochs=epochs)
    if distributed.is_main():  # process 0 alone writes
        outputs.write_sweep(cfg.out, rows, table_i, rbf["metrics"], curves, md, config,
                            extra)
    return {"rows": rows, "table_i": table_i, "metrics": rbf["metrics"], "markdown": md,
            "method_metrics": extra}


__all__ = ["SweepConfig", "configurations", "method_config", "run", "sweep"]
