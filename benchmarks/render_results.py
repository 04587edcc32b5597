"""The Results page's sections, each rendered from one results file
(``benchmarks/render.py``): the headline table, EPIC, the held-out tasks, a user's
own task, the demonstrator study, the methods, the controllers, the dimension
benchmark."""

from __future__ import annotations

import os
import statistics

from benchmarks.render_common import (
    Source, mean_std, num, present, seed_list, table, worst,
)
from jaxirl import stats

# ------------------------------------------------------- results.py (headline)
FRESH = "learned_reward_policy"
# What the fresh policy on the learned reward must beat: the controls (the learned
# reward less what it learned of the state) and the reference policy that does
# nothing. ``constant_control`` is the +1 reward of records made before the others.
REFERENCES = [
    ("bias_control", "learned bias control"),
    ("flipped_bias_control", "negated bias control"),
    ("random_control", "random-weights control"),
    ("constant_control", "constant +1 control"),
    ("still_policy", "still policy"),
]
NORMALISED = [
    ("irl_policy", "IRL policy"),
    ("bc_policy", "BC policy"),
    ("poly_baseline", "polynomial baseline"),
] + REFERENCES
RETURNS = [
    ("expert", "expert"),
    ("irl_policy", "IRL policy"),
    ("learned_reward_policy", "fresh PPO, learned reward"),
    ("bc_policy", "BC policy"),
    ("poly_baseline", "polynomial baseline"),
] + REFERENCES + [("random_policy", "random actions")]


def _columns(spec, by_env: dict, field: str) -> list[tuple[str, str]]:
    """The columns of ``spec`` that some seed of some environment has."""
    return [(k, label) for k, label in spec
            if any(k in r.get(field, {}) for rows in by_env.values() for r in rows)]


def _per_seed(rows: list[dict], key: str) -> list[float | None]:
    return [r.get("normalised", {}).get(key) for r in rows]


def iqm_cell(xs, with_ci: bool = False, with_worst: bool = False) -> str:
    """The IQM over the seeds that have a value (``jaxirl.stats``), with its 95%
    stratified bootstrap interval and the worst seed where asked (the worst "—"
    where a seed has none); "—" where none has one."""
    have = present(xs)
    if not have:
        return "—"
    s = stats.summary(have)
    cell = num(s["iqm"], 3)
    if with_ci:
        cell += f" [{num(s['ci_low'], 3)}, {num(s['ci_high'], 3)}]"
    if with_worst:
        cell += f" ({worst(xs, 3)})"
    return cell


def best_reference(rows: list[dict]) -> tuple[str, str] | None:
    """The control or reference policy with the highest IQM over ``rows``' seeds
    (``(key, label)``), or None where the rows have none."""
    have = [(k, label) for k, label in REFERENCES
            if all(r.get("normalised", {}).get(k) is not None for r in rows)]
    if not have:
        return None
    return max(have, key=lambda kl: stats.iqm(_per_seed(rows, kl[0])))


def headline(src: Source) -> str:
    """Per environment: the fresh policy's normalised return on the learned reward
    (IQM over seeds, 95% stratified bootstrap interval, worst seed), the best of the
    controls and the still policy, the permutation test's p that the fresh policy
    beats it, the learnability ratio, and the other policies' IQMs."""
    by_env = src.rec["rows"]
    cols = _columns(NORMALISED, by_env, "normalised")
    learn = any((r.get("learnability") or {}).get("auc_ratio") is not None
                for rows in by_env.values() for r in rows)
    out = []
    for env, rows in by_env.items():
        fresh = _per_seed(rows, FRESH)
        cells = [env, str(len(rows)), iqm_cell(fresh, True, True)]
        best = best_reference(rows)
        if best is None or None in fresh:
            cells += ["—", "—"]
        else:
            ref = _per_seed(rows, best[0])
            cells += [f"{best[1]} {iqm_cell(ref)}",
                      num(stats.permutation_test(fresh, ref), 3)]
        if learn:
            cells.append(iqm_cell([(r.get("learnability") or {}).get("auc_ratio")
                                   for r in rows]))
        cells += [iqm_cell(_per_seed(rows, k)) for k, _ in cols]
        out.append(cells)
    head = ["env", "seeds", "fresh PPO, learned reward: IQM [95% CI] (worst seed)",
            "best control or reference (IQM)", "p (fresh > best)"]
    head += ["learnability (AUC ratio)"] if learn else []
    return table(head + [label for _, label in cols], out)


def _scale_cell(rows: list[dict], key: str) -> str:
    return iqm_cell([((r.get("epic_scale") or {}).get(key) or {}).get("epic")
                     for r in rows])


def epic_table(by_env: dict) -> tuple[str, float | None]:
    """EPIC per environment beside its scale (the shaped true reward, the random
    control, the polynomial baseline; IQM over seeds), and the rank correlation of
    EPIC with the fresh policy's normalised return over every seed of every
    environment."""
    out, pairs = [], []
    for env, rows in by_env.items():
        epic = [r.get("epic") for r in rows]
        out.append([env, iqm_cell(epic, True), _scale_cell(rows, "shaped_true"),
                    _scale_cell(rows, "random_control"),
                    _scale_cell(rows, "poly_baseline")])
        pairs += [(r["epic"], r["normalised"][FRESH]) for r in rows
                  if r.get("epic") is not None
                  and r.get("normalised", {}).get(FRESH) is not None]
    rho = stats.spearman(*zip(*pairs)) if len(pairs) >= 3 else None
    return table(["env", "EPIC, learned reward: IQM [95% CI]",
                  "true reward, shaped (0)", "random control (about 0.707)",
                  "polynomial baseline"], out), rho


def results_page(src: Source, page_dir: str) -> str:
    by_env = src.rec["rows"]
    cols = _columns(RETURNS, by_env, "returns")
    out = []
    for env, rows in by_env.items():
        cells = [env, seed_list(rows), ",".join(str(r.get("k")) for r in rows)]
        cells += [mean_std([r["returns"].get(k) for r in rows], 1) for k, _ in cols]
        cells += [mean_std([r.get(k) for r in rows], 3)
                  for k in ("corr_expert", "corr_grid")]
        cells.append(mean_std([r.get("wall_s") for r in rows], 0))
        out.append(cells)
    extra = " ".join(src.rec.get("cli_args", []))
    text = (
        "## Normalised returns\n\n"
        "`(score - random) / (expert - random)`, with `random` the mean return of "
        "uniform random actions, per seed. The fresh policy (a new PPO policy "
        "trained on the final learned reward: the evaluation that counts) as the "
        "interquartile mean over seeds with its 95% stratified bootstrap interval "
        "(rliable's statistics, `jaxirl.stats`) and the worst seed; beside it the "
        "best of the controls (each the learned reward less what it learned of the "
        "state: its bias alone, the bias negated where episodes terminate, random "
        "state weights; every one keeps a learned action cost) and the still policy "
        "(action 0 or the no-op), with the one-sided permutation test's p that the "
        "fresh policy beats it; the learnability, the area under the fresh policy's "
        "normalised training curve over PPO's on the true reward with the same "
        "budget (below 1: right but slow to learn); the other policies' IQMs.\n\n"
        + headline(src) + "\n" + src.note(page_dir)
    )
    if any(r.get("epic") is not None and r.get("epic_scale")
           for rows in by_env.values() for r in rows):
        epic, rho = epic_table(by_env)
        text += (
            "\n## The learned reward against the true one (EPIC)\n\n"
            "EPIC distance (Gleave et al. 2020) of the learned reward from the true "
            "one on the demonstrations' and a random policy's transitions: 0 is the "
            "same reward up to potential shaping and positive scale, 0.707 an "
            "uncorrelated reward, 1 an opposite one. Beside it, computed in the same "
            "runs on the same kind of sample: the true reward shaped by a random "
            "potential and scaled (EPIC's zero), the random-weights control (chance) "
            "and the polynomial baseline. IQM over seeds. The rank correlation "
            "(Spearman) of EPIC with the fresh policy's normalised return over every "
            f"seed of every environment: {num(rho, 3)}.\n\n" + epic
            + "\n" + src.note(page_dir))
    return text + (
        "\n## Returns\n\n"
        "Each policy's mean true return per seed, K as the bandit chose it per seed, "
        "the learned reward's correlation with the true one, and the run's wall "
        "time; mean ± std over the seeds"
        + (f" (every run with `{extra}`)" if extra else "") + ".\n\n"
        + table(["env", "seeds", "K"] + [label for _, label in cols]
                + ["corr (expert)", "corr (grid)", "wall s"], out)
        + "\n" + src.note(page_dir)
    )


def robustness_page(src: Source, page_dir: str) -> str:
    out = []
    for g in src.rec["results"]:
        rows = g["seeds"]
        fresh = [r["returns"].get("learned_reward_policy") for r in rows]
        norm = [r.get("normalised", {}).get("learned_reward_policy") for r in rows]
        cells = [g["env"], g["source"], num(g["demonstrator_return"], 1),
                 num(g["clean_expert_return"], 1), seed_list(rows), mean_std(fresh, 1),
                 worst(fresh, 1), f"{mean_std(norm, 3)} ({worst(norm, 3)})"]
        cells += [mean_std([r["returns"].get(k, r["returns"].get(alt)) for r in rows], 1)
                  for k, alt in (("bias_control", "constant_control"),
                                 ("random_control", None), ("poly_baseline", None))]
        out.append(cells)
    return (
        "## Other demonstrators\n\n"
        "Per environment and source of demonstrations, the fresh policy's true return "
        "on the learned reward (mean ± std over seeds, worst seed), normalised, and "
        "the controls' returns.\n\n"
        + table(["env", "source", "demonstrator", "clean expert", "seeds",
                 "fresh PPO, learned reward", "worst seed", "normalised (worst)",
                 "bias control (or constant +1)", "random control",
                 "polynomial baseline"], out)
        + "\n" + src.note(page_dir)
    )


def methods_page(src: Source, page_dir: str) -> str:
    res = src.rec["results"]
    out = []
    for env in dict.fromkeys(r["env"] for r in res):
        for m in dict.fromkeys(r["method"] for r in res):
            rs = [r for r in res if r["env"] == env and r["method"] == m]
            if not rs:
                continue
            norm = [r.get("normalised") for r in rs]
            walls = [r["wall_s"] for r in rs]
            out.append([
                env, m, rs[0].get("scored_policy", "—"), seed_list(rs),
                mean_std([r["score"] for r in rs], 1),
                num(statistics.fmean(r["expert"] for r in rs), 1),
                num(statistics.fmean(r["random"] for r in rs), 1),
                mean_std(norm, 3), iqm_cell(norm, with_ci=True), worst(norm, 3),
                mean_std([r.get("epic") for r in rs], 3),
                num(sum(walls), 0), " / ".join(num(w, 0) for w in walls)])
    return (
        "## Standard methods\n\n"
        "Each method's scored policy: true return and normalised return, mean ± std "
        "over seeds, the normalised IQM with its 95% stratified bootstrap interval, "
        "and the worst seed; wall time of all seeds together and of each (the first "
        "pays the compilations).\n\n"
        + table(["env", "method", "scored policy", "seeds", "return", "expert",
                 "random", "normalised", "IQM [95% CI]", "worst seed", "EPIC",
                 "wall s (all seeds)",
                 "s per seed"], out)
        + "\n" + src.note(page_dir)
    )


def controllers_page(src: Source, page_dir: str) -> str:
    out = []
    for r in src.rec["results"]:
        demo = r["demonstrator_return"]
        share = [x / demo for x in r["fresh_policy_returns"]]
        fresh = r.get("fresh_epochs")
        out.append([r["controller"], r["geometry"],
                    "the run's" if fresh is None else str(fresh), num(demo, 1),
                    ", ".join(num(x, 1) for x in r["fresh_policy_returns"]),
                    mean_std(share, 3), worst(share, 3)])
    return (
        f"## Other controllers' demonstrations ({src.rec.get('env', '?')})\n\n"
        "The fresh policy's return on the learned reward for each seed, and as a "
        "share of the demonstrator's return (mean ± std over seeds, worst seed); its "
        "budget in epochs (`--fresh-epochs`; the run's: as many as the IRL run's).\n\n"
        + table(["controller", "geometry", "fresh epochs", "demonstrator return",
                 "fresh policy, each seed", "share of demonstrator", "worst seed"], out)
        + "\n" + src.note(page_dir)
    )


def heldout_page(src: Source, page_dir: str) -> str:
    rec, out = src.rec, []
    for t in rec["tasks"]:
        d, v = t["task"], t["result"]
        other = (f"{v['best_other']} {num(v['best_other_score'], 3)}"
                 if v.get("best_other") else "—")
        stop = v.get("stopping") or {}
        out.append([f"`random/{d['seed']}`", d["dynamics"], str(d["controlled"]),
                    str(d["obs_dim"]), "discrete" if d["discrete"] else "continuous",
                    "terminates" if d["terminates"] else "fixed", str(d["horizon"]),
                    num(d["action_cost"], 2), "yes" if d["rotated"] else "no",
                    num(v["fresh"], 3), num(v.get("true_reward"), 3), other,
                    "yes" if v["learnt"] else "**no**",
                    f"{stop.get('irl')}, {stop.get('learned_reward_policy')}"])
    n = sum(t["result"]["learnt"] for t in rec["tasks"])
    share = n / len(rec["tasks"]) if rec["tasks"] else 0.0
    fresh = [t["result"]["fresh"] for t in rec["tasks"]]
    kinds = []
    for ends, name in ((False, "fixed-horizon"), (True, "terminating")):
        group = [t for t in rec["tasks"] if t["task"]["terminates"] == ends]
        kinds.append(f"{sum(t['result']['learnt'] for t in group)} of {len(group)} "
                     f"{name} (IQM {iqm_cell([t['result']['fresh'] for t in group])})")
    return (
        "## Held-out tasks\n\n"
        f"The defaults on {len(rec['tasks'])} tasks drawn by `random/<seed>` "
        "(`envs/random_tasks.py`), scripted demonstrators, seed 0: the fresh "
        "policy's normalised score on the learned reward, the best of the controls "
        "and the still policy, and whether the task was learnt (at "
        f"{rec['threshold']} of the demonstrator or more and ahead of every control "
        f"and the still policy). **{n} of {len(rec['tasks'])} learnt ({share:.0%})**: "
        f"{kinds[0]}, {kinds[1]}; IQM of the fresh policy "
        f"{iqm_cell(fresh, with_ci=True, with_worst=True)}. "
        "PPO on the true reward: a policy of the fresh policy's settings, budget and "
        "initial policy trained on the true reward (its last rollout, normalised; — "
        "where the record predates it), so a miss shows whether the reward or the "
        "budget fell short. Epochs: where the IRL run and the fresh policy "
        "stopped.\n\n"
        + table(["task", "dynamics", "controlled", "observed", "actions", "episodes",
                 "horizon", "action cost", "rotated", "fresh PPO, normalised",
                 "PPO on the true reward", "best control or reference", "learnt",
                 "epochs (IRL, fresh)"], out)
        + "\n" + src.note(page_dir)
    )


def user_task_page(src: Source, page_dir: str) -> str:
    rec, out = src.rec, []
    for d in dict.fromkeys(r["dim"] for r in rec["rows"]):
        rows = [r for r in rec["rows"] if r["dim"] == d]
        fresh = [r["normalised"]["learned_reward_policy"] for r in rows]
        best = [max(v for k, v in r["normalised"].items() if v is not None and (
            k.endswith("_control") or k == "still_policy")) for r in rows]
        out.append([str(d), seed_list(rows), iqm_cell(fresh, True, True),
                    ", ".join(num(x, 3) for x in fresh), num(max(best), 3),
                    f"{sum(r['ahead_of_controls'] for r in rows)} of {len(rows)}"])
    return (
        "## A user's own task\n\n"
        "An n-dimensional double integrator (n/2 positions and velocities, "
        f"{rec.get('horizon', '?')} steps, every coordinate relevant, a PD "
        "demonstrator) defined through `envs.EnvSpec` and run by "
        "`runs.run(RunConfig(env=SPEC, demonstrator=\"scripted\"))` with nothing "
        "else set: the fresh policy's normalised score, IQM [95% CI] (worst seed), "
        "each seed, the best control or the still policy over seeds, and on how "
        "many seeds the fresh policy is ahead of all of them.\n\n"
        + table(["state dim", "seeds", "fresh PPO, normalised", "each seed",
                 "best control or still (max)", "ahead of all"], out)
        + "\n" + src.note(page_dir)
    )


def dimension_page(src: Source, page_dir: str) -> str:
    out = []
    for r in src.rec["results"]:
        xs = r["per_seed"]
        out.append([r["env"], r["method"], seed_list([{"seed": s} for s in r["seeds"]]),
                    mean_std(xs, 3), iqm_cell(xs, with_ci=True), worst(xs, 3)]
                   + [num(r.get(k, r.get(alt)), 3)
                      for k, alt in (("bias_control", "constant_control"),
                                     ("random_control", None),
                                     ("poly_baseline", None))])
    text = (
        "## Higher dimensions (reach, goal)\n\n"
        "The scored policy's normalised return per state dimension and method (mean "
        "± std over seeds, the IQM with its 95% stratified bootstrap interval, worst "
        "seed), and beside it the means of the controls and of the polynomial "
        "baseline where the runs carried them.\n\n"
        + table(["env", "method", "seeds", "normalised", "IQM [95% CI]", "worst seed",
                 "bias control (or constant +1)", "random control",
                 "polynomial baseline"], out)
    )
    costs = src.rec.get("epoch_cost_s") or {}
    if costs:
        text += "\n" + table(["d", "seconds per IRL epoch (rbf, default)"],
                             [[d, num(s, 3)] for d, s in sorted(
                                 costs.items(), key=lambda kv: int(kv[0]))])
    figure = os.path.splitext(src.path)[0] + ".png"
    if os.path.exists(figure):
        link = os.path.relpath(figure, page_dir).replace(os.sep, "/")
        text += f"\n![normalised return and epoch cost against d]({link})\n"
    return text + "\n" + src.note(page_dir)
