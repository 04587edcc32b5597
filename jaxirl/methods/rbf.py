"""``rbf``: the adaptive-RBF feature-matching method (the report's), as a ``Method``.

One run: K given or chosen by the UCB1 bandit on silhouette (``bandit.json``), centres
by KMeans and widths by ``cfg.width_method`` (``jaxirl.widths``), then the IRL epochs
of ``jaxirl.irl.make_irl`` with the ``RBF`` family; scored by a fresh PPO policy on
the final reward, beside the controls and the polynomial baseline. A sweep runs K x
width methods x seeds in one vmapped step (``sweep``): centres padded to the largest
K with a mask, each width method's initial widths and gradient mask in its parameters
and ``Hparams``, seed ``s`` the numbers of a run with that seed.
"""

from __future__ import annotations

import os
import time

from tqdm.auto import tqdm

from jaxirl import bandit, checks, checkpoint, distributed, outputs, pipeline, scoring
from jaxirl import widths
from jaxirl.errors import UserError
from jaxirl.families import RBF
from jaxirl.families.rbf import with_ard
from jaxirl.geometry import GEOMETRIES
from jaxirl.methods import options
from jaxirl.methods.base import LearnedReward, Method, Setup, SweepPart, check_counts
from jaxirl.methods.poly import GAP
from jaxirl.methods.shared import method_row, sweep_config
from jaxirl.pipeline import stack
from jaxirl.seeds import run_keys


def check(cfg, data=None, sweep=None) -> None:
    """Checks a resolved config (and a sweep's K and width methods) and, given the
    demonstrations, K against them; raises ``UserError``."""
    for m in (sweep.width_methods if sweep is not None else (cfg.width_method,)):
        if m not in widths.WIDTH_METHODS:
            raise UserError(f"unknown width method {m!r}; valid methods: "
                            f"{', '.join(widths.WIDTH_METHODS)}")
    if not 0.0 <= cfg.coverage < float("inf"):
        raise UserError(f"--coverage must be a finite number >= 0, got {cfg.coverage}")
    if not 0.0 <= cfg.scale_floor < float("inf"):
        raise UserError(
            f"--scale-floor must be a finite number >= 0, got {cfg.scale_floor}")
    if cfg.geometry not in GEOMETRIES:
        raise UserError(f"unknown geometry {cfg.geometry!r}; valid: "
                        f"{', '.join(GEOMETRIES)}")
    if cfg.ard and sweep is None and cfg.width_method != "learned":
        raise UserError(f"--ard learns the metric with the widths: it needs "
                        f"--width-method learned, not {cfg.width_method}")
    check_counts(cfg, extra=("bandit_trials",))
    if data is None:
        return
    pipeline.check_action_cost(cfg, data)
    n = checks.n_distinct_rows(data.fit_obs)
    if sweep is None and cfg.k is not None:
        checks.check_k(cfg.k, n)
    else:
        ks = cfg.k_candidates if sweep is None else sweep.ks
        for k in checks.check_candidates(ks):
            checks.check_k(k, n)


def _choose_k(cfg, fit_obs, timings, units) -> tuple[int, str, float | None]:
    """``(K, "given" | "bandit", silhouette)``; the bandit's history to bandit.json."""
    if cfg.k is not None:
        return int(cfg.k), "given", None
    t0 = time.perf_counter()
    res = bandit.select_k(fit_obs, cfg.k_candidates, cfg.bandit_trials, cfg.seed,
                          standardiser=pipeline.bandit_standardiser(cfg, units))
    timings["bandit_s"] = time.perf_counter() - t0
    checkpoint.atomic_write_json(os.path.join(cfg.out, "bandit.json"), res.to_dict())
    return int(res.best_k), "bandit", float(res.best_mean)


def _metric(cfg, params):
    """``params`` with a learned metric where ``cfg.ard`` asks for one."""
    return with_ard(params) if cfg.ard else params


def setup(cfg, data, seeds=None) -> Setup:
    """One run's RBF state: K, centres and widths on the supported expert states."""
    if seeds is not None:
        raise ValueError("rbf's sweep is K x width methods x seeds: use rbf.sweep")
    timings: dict[str, float] = {}
    units = pipeline.reward_standardiser(cfg, data.fit_obs,
                                         pipeline.episode_steps(cfg, data))
    k, k_source, silhouette = _choose_k(cfg, data.fit_obs, timings, units)
    init = widths.init_rbf_info(
        data.fit_obs, k, cfg.width_method, cfg.seed, coverage=cfg.coverage,
        standardiser=units)
    family, params = pipeline.reward_model(cfg, RBF, _metric(cfg, init.params), data)
    machine = pipeline.make_machine(cfg, family)
    hp = pipeline.run_hparams(cfg, cfg.width_method == "learned")
    state = machine.init(run_keys(cfg.seed).irl, params, hp)
    row = {"width_method": cfg.width_method, "k": k, "k_source": k_source,
           "silhouette": silhouette}
    return Setup(machine, state, data.expert, row, timings, init.widths)


def learned_reward(cfg, s: Setup, final) -> LearnedReward:
    """The final RBF rewards, trained on by fresh policies with the controls."""
    return LearnedReward(s.machine, distributed.fetch(final.reward_params),
                         scoring.control_rewards)


def figures(cfg, history, s: Setup, learned, data, baseline) -> None:
    """The run directory's figures: the gap (beside the baseline's), the widths, the
    reward's progression and the expert's against the learned reward."""
    outputs.write_run_figures(cfg.out, cfg, s.row["k"], history, s.extra,
                              baseline and baseline["gaps"], data.expert_obs, learned)


# ----------------------------------------------------------------------- a sweep
def configurations(scfg) -> list[tuple[str, int, int]]:
    """``(width_method, K, seed)`` of every rbf configuration of a sweep, in table
    order."""
    return [(m, k, s) for m in scfg.width_methods for k in scfg.ks
            for s in range(scfg.seeds)]


def _init_states(scfg, machine, data, std):
    rc, k_max = scfg.run, max(scfg.ks)
    shaped = "covariance" in scfg.width_methods  # one shape for every stacked state
    return stack([
        machine.init(
            run_keys(seed).irl,
            pipeline.reward_model(rc, RBF, _metric(rc, widths.init_rbf(
                data.fit_obs, k, method, seed, k_max=k_max, coverage=rc.coverage,
                standardiser=std, covariance=shaped)), data)[1],
            pipeline.run_hparams(rc, method == "learned"),
        )
        for method, k, seed in configurations(scfg)
    ])


def _rows(scfg, confs, sil, metrics, returns, agree):
    rows = []
    for method in scfg.width_methods:
        for k in scfg.ks:
            idx = [i for i, c in enumerate(confs) if c[0] == method and c[1] == k]
            rows.append(method_row(
                RBF_METHOD, k, sil.get(k), metrics["gap"][-1, idx],
                returns[idx].mean(1), [agree[i] for i in idx], width_method=method,
            ))
    return rows


def _curves(scfg, confs, metrics, best_k) -> dict:
    """Each width method's mean gap per epoch at the bandit's K."""
    def at_best(m):
        return [i for i, c in enumerate(confs) if c[0] == m and c[1] == best_k]

    return {f"{m} (K={best_k})": metrics["gap"][:, at_best(m)].mean(1)
            for m in scfg.width_methods}


def sweep(scfg, data, progress: bool, t0: float, selected: bool = True) -> SweepPart:
    """The rbf part of a sweep (bandit, K x width methods x seeds, fresh policies):
    its rows, metrics, gap curves at the bandit's K and Table I's entries
    (``irl_wall_s`` from ``t0``, the sweep's start)."""
    rc = sweep_config(scfg, RBF_METHOD)
    units = pipeline.reward_standardiser(rc, data.fit_obs,
                                         pipeline.episode_steps(rc, data))
    bres = bandit.select_k(data.fit_obs, scfg.ks, rc.bandit_trials, rc.seed,
                           standardiser=pipeline.bandit_standardiser(rc, units))
    sil = dict(zip([int(a) for a in bres.arms], [float(x) for x in bres.means]))
    machine = pipeline.make_machine(rc, pipeline.reward_family(rc, RBF))
    confs = configurations(scfg)
    bar = tqdm(total=rc.epochs + rc.fresh_budget, desc=f"sweep x{len(confs)}",
               disable=not progress)
    tick = lambda *_: bar.update(1)  # noqa: E731
    final, metrics = pipeline.run_epochs(
        machine.irl.step, _init_states(scfg, machine, data, units), data.expert,
        rc.epochs, scfg.chunk_size, [tick],
        pipeline.irl_stopper(rc, len(confs), RBF_METHOD.stop_metric),
    )
    t_irl = time.perf_counter() - t0
    rewards = distributed.fetch(final.reward_params)
    fresh = pipeline.train_fresh(machine, rc, rewards, [s for *_, s in confs],
                                 data.expert, scfg.chunk_size, callbacks=[tick])
    bar.close()
    returns = scoring.evaluate_policies(machine, fresh.ppo_state, rc.eval_episodes,
                                        "fresh")
    rows = _rows(scfg, confs, sil, metrics, returns,
                 scoring.agreements(rc, rewards, data))
    best_k = int(bres.best_k)
    ref = "learned" if "learned" in scfg.width_methods else scfg.width_methods[0]
    ref_row = next(r for r in rows if r["method"] == ref and r["k"] == best_k)
    table_i = {"best_k": best_k, "silhouette": float(bres.best_mean),
               "final_gap": ref_row["gap_mean"], "method": ref,
               "bandit": bres.to_dict(), "irl_wall_s": t_irl}
    return SweepPart(rows, _curves(scfg, confs, metrics, best_k), main=metrics,
                     table_i=table_i, configurations=confs)


RBF_METHOD = Method(
    name="rbf", label="RBF", short="RBF", scored_policy="learned_reward_policy",
    setup=setup, learned_reward=learned_reward, figures=figures, check=check,
    features="rbf", feature_matching=True, baseline=True, sweep=sweep, stop_metric=GAP,
    holds_ends=True,
    reward_meta=lambda cfg: {"env": cfg.spec.name, "width_method": cfg.width_method},
    tag=lambda cfg: cfg.width_method,
    options=options.RBF,
)
