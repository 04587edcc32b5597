"""The scores of a finished single run: every policy's true return, the controls,
the reward's agreement with the true one, and the polynomial baseline beside it.

``scores`` is what ``jaxirl.runs.run`` calls after the IRL epochs: the learned
reward's fresh policy and controls are trained here (``jaxirl.pipeline``), their
episodes played on a worker thread while the next one trains (``jaxirl.overlap``),
and the numbers come from ``jaxirl.scoring``.
"""

from __future__ import annotations

import time
from typing import Any

from jaxirl import checkpoint, overlap, pipeline, scoring
from jaxirl.evaluation import summarise_returns
from jaxirl.methods import Method, Setup, scored_returns
from jaxirl.pipeline import index, stack
from jaxirl.seeds import run_keys


def _expert_returns(data) -> dict:
    meta = data.demos.metadata
    return {"mean": meta.get("expert_mean_return"),
            "std": meta.get("expert_std_return")}


def _evaluate(cfg, lr, final, data, submit) -> dict[str, Any]:
    """``(returns, controls, curve, stopping)``: every policy's true return for a
    learned reward ``lr`` (``LearnedReward``): the IRL policy, a fresh policy, the
    controls (``jaxirl.scoring.control_rewards``); the controls' rewards; the fresh
    policy's true rollout return after each epoch; what stopped each policy's
    training. ``submit`` runs each policy's episodes (on
    a worker thread while the next policy trains: the returns are then ``Future`` s);
    the numbers are the same (every evaluation has its own seeds)."""
    machine = lr.machine

    def ev(st, role):
        return submit(lambda: summarise_returns(
            scoring.evaluate_policies(machine, st.ppo_state, cfg.eval_episodes, role)))

    curve: list[float] = []  # the fresh policy's true rollout return, every epoch
    stopped = {"learned_reward_policy": pipeline.fresh_stopper(cfg, 1)}
    fresh = pipeline.train_fresh(
        machine, cfg, lr.rewards, [cfg.seed], data.expert,
        callbacks=[lambda e, m, _: curve.append(float(m["rollout_return"][0]))],
        stopper=stopped["learned_reward_policy"])
    ret = {"irl_policy": ev(final, "irl_policy"),
           "learned_reward_policy": ev(fresh, "fresh")}
    controls = {}
    if cfg.controls:
        keys = run_keys(cfg.seed)
        controls = lr.controls(index(lr.rewards, 0), keys.random_weights,
                               cfg.spec.terminates)
        for name, params in controls.items():
            stopped[name] = pipeline.fresh_stopper(cfg, 1)
            st = pipeline.train_fresh(machine, cfg, stack([params]), [cfg.seed],
                                      data.expert, keys=[keys.control],
                                      stopper=stopped[name])
            ret[name] = ev(st, "control")
    stopped = {name: s.record()[0] for name, s in stopped.items()}
    return ret, controls, curve, stopped


def normalised(returns: dict) -> dict[str, float | None]:
    """Every policy's mean return as ``(score - random) / (expert - random)``."""
    rand, expert = returns["random_policy"]["mean"], returns["expert"]["mean"]
    return {k: scoring.normalised(v["mean"], rand, expert) for k, v in returns.items()
            if k not in ("expert", "random_policy")}


def scores(cfg, method: Method, s: Setup, final, data, timings,
           side: overlap.Side | None) -> tuple:
    """``(returns, learned reward or None, agreement, baseline, stopping)`` of a
    finished run (``stopping``: what ended each fresh policy's training)."""
    worker = overlap.host_worker()
    submit = worker.submit if worker is not None else overlap.now
    learned, baseline, stopping = None, None, {}
    agreement = dict.fromkeys(("corr_expert", "corr_grid", "epic"))
    try:  # the evaluations' episodes overlap the training that follows them
        t1 = time.perf_counter()
        if method.learned_reward is not None:
            lr = method.learned_reward(cfg, s, final)
            learned = index(lr.rewards, 0)
            checkpoint.save_reward(cfg.out, learned, method.meta(cfg))
            returns, controls, curve, stopping = _evaluate(
                cfg, lr, final._replace(reward_params=lr.rewards), data, submit)
            agreement = scoring.agreements(cfg, stack([learned]), data)[0]
            agreement["epic_scale"] = scoring.epic_scale(
                cfg, data, controls.get("random_control"))
        else:
            ev, _ = scored_returns(method, cfg, s, final, data, [cfg.seed])
            returns = {method.scored_policy: summarise_returns(ev[0])}
        returns = {"expert": _expert_returns(data), **returns}
        returns["random_policy"] = submit(lambda: summarise_returns(
            scoring.random_policy_returns(cfg, cfg.eval_episodes)))
        if cfg.spec.still_actions(1) is not None:
            returns["still_policy"] = submit(lambda: summarise_returns(
                scoring.still_policy_returns(cfg, cfg.eval_episodes)))
        if learned is not None:  # trained while the evaluations play their episodes
            t2 = time.perf_counter()
            true_curve = scoring.true_reward_curve(lr.machine, cfg, len(curve))
            timings["learnability_s"] = time.perf_counter() - t2
        timings["eval_s"] = time.perf_counter() - t1
        if side is not None:
            t1 = time.perf_counter()
            baseline, timings["baseline_s"] = side.result()
            timings["baseline_wait_s"] = time.perf_counter() - t1
        t1 = time.perf_counter()
        returns = overlap.resolved(returns)
        timings["eval_wait_s"] = time.perf_counter() - t1
        if learned is not None:
            agreement["learnability"] = scoring.learnability(
                curve, true_curve, returns["random_policy"]["mean"],
                returns["expert"]["mean"])
    finally:
        if worker is not None:
            worker.shutdown(wait=True, cancel_futures=True)
    if baseline is not None:
        returns["poly_baseline"] = baseline["learned_reward_policy"]
        if "epic_scale" in agreement:
            agreement["epic_scale"]["poly_baseline"] = {
                k: baseline.get(k) for k in ("epic", "epic_ci")}
    return returns, learned, agreement, baseline, stopping


__all__ = ["normalised", "scores"]
