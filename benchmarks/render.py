"""The docs' tables, rendered from the benchmarks' results files.

    python benchmarks/render.py [--check] [--results benchmarks/results]
        [--readme README.md] [--docs docs]

Reads every ``*.json`` under ``--results`` (each names its ``benchmark``: the script
that wrote it with ``--json``) and writes

- ``docs/results.md``: what the learned rewards are worth: the headline table
  (``results``: normalised returns, environment x policy, IQM over seeds with the
  fresh policy's interval, worst seed and permutation test against the best control
  or reference), EPIC beside its scale, every policy's return, the reward's agreement
  and the
  wall time, and where their files are there the robustness, methods, controllers and
  dimension tables (with the figure ``<name>.png`` beside a ``dimension`` file);
- ``docs/benchmarks.md``: what they cost: a cold run, the compilation cache, sweeps,
  environment steps, PPO, brax's backends, the imitation library's reference;
- the README's headline table, ``results.json``'s: the lines between
  ``<!-- results:start -->`` and ``<!-- results:end -->`` (nothing else of the README
  changes).

Every figure is computed here from the per-seed (or per-repeat) figures in the files,
never copied from a summary beside them, so a table cannot disagree with its data;
each table names its file, the command, the commit and the date that made it. Means
and standard deviations are over seeds (the population std, as numpy's ``std``);
normalised returns and correlations have 3 decimals, returns 1. A benchmark without a
file has no section. ``--check`` writes nothing and exits 1, naming the files, where
what is on disk differs from what it would write (CI runs it). The standard library
and ``jaxirl.stats`` (numpy, scipy: the IQM, its bootstrap interval and the
permutation test, seeded, so a page renders the same on every machine).
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import statistics
import sys
import tempfile
from collections.abc import Callable
from typing import NamedTuple

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)  # noqa: E402  (jaxirl from this checkout)

from jaxirl import stats  # noqa: E402

START, END = "<!-- results:start -->", "<!-- results:end -->"
HEADLINE = "results.json"  # the README's table: this file's (a ``results`` benchmark)
GENERATED = ("<!-- Written by benchmarks/render.py from benchmarks/results/*.json: "
             "edit those (or the renderer), not this page. -->\n")


class RenderError(Exception):
    """A results file or the README that cannot be rendered; the message names it."""


class Source(NamedTuple):
    """One results file: its path and its record."""

    path: str
    rec: dict

    def note(self, page_dir: str) -> str:
        """The line under a table: the file (linked from ``page_dir``), the command,
        the commit and the date that made it."""
        r = self.rec
        link = os.path.relpath(self.path, page_dir).replace(os.sep, "/")
        commit = f"`{(r.get('commit') or '')[:7] or 'unknown'}`"
        if r.get("source_hash"):  # records that pin the code
            commit += (f" (source `{r['source_hash']}`"
                       + (", uncommitted changes)" if r.get("dirty") else ")"))
        jax = r.get("versions", {}).get("jax")
        cpu = r.get("cpu") or {}
        chip = cpu.get("model") and ", ".join(
            str(x) for x in (cpu["model"], cpu.get("vector_isa"),
                             cpu.get("cores") and f"{cpu['cores']} CPUs") if x)
        where = "; ".join(x for x in (jax and f"jax {jax}", chip or r.get("device"))
                          if x)
        text = (f"Data: [`{os.path.basename(self.path)}`]({link}), written by "
                f"`{r.get('command', '?')}` at commit {commit} on "
                f"{r.get('date', '?')}" + (f" ({where})" if where else "") + ".")
        for e in r.get("earlier", []):  # rows kept from before (``--update``)
            text += (f" The rows it did not make: `{e['command']}` at commit "
                     f"`{e['commit'][:7]}` on {e['date']}.")
        return text + "\n"


# ------------------------------------------------------------------ numbers
def num(x: float | None, nd: int) -> str:
    """``x`` with ``nd`` decimals; "—" for none, and never "-0.000"."""
    if x is None:
        return "—"
    s = f"{x:.{nd}f}"
    return s[1:] if s.startswith("-") and float(s) == 0 else s


def _present(xs) -> list[float]:
    return [x for x in xs if x is not None]


def mean_std(xs, nd: int) -> str:
    """Mean ± (population) std of the values that are there."""
    xs = _present(xs)
    if not xs:
        return "—"
    return f"{num(statistics.fmean(xs), nd)} ± {num(statistics.pstdev(xs), nd)}"


def worst(xs, nd: int) -> str:
    """The smallest value, where every seed has one ("—" otherwise)."""
    return "—" if not xs or None in xs else num(min(xs), nd)


def median(xs) -> float | None:
    xs = _present(xs)
    return statistics.median(xs) if xs else None


def ratio(a: float | None, b: float | None, nd: int = 2) -> str:
    return "—" if a is None or not b else f"{num(a / b, nd)}x"


def rate(x: float | None) -> str:
    """Steps per second: millions (M) from 1e5 up, else thousands (k)."""
    if x is None:
        return "—"
    return f"{x / 1e6:.2f}M" if x >= 1e5 else f"{x / 1e3:.0f}k"


def table(head: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def _seeds(rows: list[dict]) -> str:
    return ",".join(str(r.get("seed", "?")) for r in rows)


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
    have = _present(xs)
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
        cells = [env, _seeds(rows), ",".join(str(r.get("k")) for r in rows)]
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
                 num(g["clean_expert_return"], 1), _seeds(rows), mean_std(fresh, 1),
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
                env, m, rs[0].get("scored_policy", "—"), _seeds(rs),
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
                    num(v["fresh"], 3), other, "yes" if v["learnt"] else "**no**",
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
        "Epochs: where the IRL run and the fresh policy stopped.\n\n"
        + table(["task", "dynamics", "controlled", "observed", "actions", "episodes",
                 "horizon", "action cost", "rotated", "fresh PPO, normalised",
                 "best control or reference", "learnt", "epochs (IRL, fresh)"], out)
        + "\n" + src.note(page_dir)
    )


def user_task_page(src: Source, page_dir: str) -> str:
    rec, out = src.rec, []
    for d in dict.fromkeys(r["dim"] for r in rec["rows"]):
        rows = [r for r in rec["rows"] if r["dim"] == d]
        fresh = [r["normalised"]["learned_reward_policy"] for r in rows]
        best = [max(v for k, v in r["normalised"].items() if v is not None and (
            k.endswith("_control") or k == "still_policy")) for r in rows]
        out.append([str(d), _seeds(rows), iqm_cell(fresh, True, True),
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
        out.append([r["env"], r["method"], _seeds([{"seed": s} for s in r["seeds"]]),
                    mean_std(xs, 3), worst(xs, 3)]
                   + [num(r.get(k, r.get(alt)), 3)
                      for k, alt in (("bias_control", "constant_control"),
                                     ("random_control", None),
                                     ("poly_baseline", None))])
    text = (
        "## Higher dimensions (reach)\n\n"
        "The scored policy's normalised return per state dimension and method (mean "
        "± std over seeds, worst seed), and beside it the means of the controls and "
        "of the polynomial baseline where the runs carried them.\n\n"
        + table(["env", "method", "seeds", "normalised", "worst seed",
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


# ------------------------------------------------------------ cost benchmarks
def cold_run_page(src: Source, page_dir: str) -> str:
    r = src.rec
    med = {k: {m: median(x[m] for x in r[k]["runs"]) for m in ("wall_s", "programs")}
           for k in ("old", "new")}
    rows = [[f"old ({r['old'].get('ref', '?')}, `{r['old']['commit'][:7]}`)",
             num(med["old"]["wall_s"], 1), num(med["old"]["programs"], 0),
             ", ".join(num(x["wall_s"], 1) for x in r["old"]["runs"])],
            [f"new (`{r['new']['commit'][:7]}`)", num(med["new"]["wall_s"], 1),
             num(med["new"]["programs"], 0),
             ", ".join(num(x["wall_s"], 1) for x in r["new"]["runs"])],
            ["new / old", ratio(med["new"]["wall_s"], med["old"]["wall_s"]),
             ratio(med["new"]["programs"], med["old"]["programs"]), ""]]
    same = r.get("same_numbers", [])
    cmd = " ".join(["python -m jaxirl.train", *r.get("args", [])])
    return (
        "## A cold run, old code against new\n\n"
        f"`{cmd}` with an empty compilation cache, in fresh processes; medians of {len(r['new']['runs'])} "
        "interleaved repeats. The same numbers (metrics.jsonl, reward.msgpack, "
        f"returns) in {sum(same)} of {len(same)} repeats.\n\n"
        + table(["code", "wall s", "programs compiled", "wall s, each repeat"], rows)
        + "\n" + src.note(page_dir)
    )


def compile_cache_page(src: Source, page_dir: str) -> str:
    walls = src.rec["wall_s"]
    med = {k: median(v) for k, v in walls.items()}
    rows = [[k, num(med[k], 1), ratio(med[k], med.get("off")),
             ratio(med[k], med.get("cold")), ", ".join(num(x, 1) for x in walls[k])]
            for k in ("off", "cold", "warm") if k in walls]
    cmd = " ".join(["python -m jaxirl.train", *src.rec.get("args", [])])
    return (
        "## The persistent compilation cache\n\n"
        f"`{cmd}` with the cache off, cold (an empty folder) and warm; medians of "
        f"{src.rec.get('repeats', '?')} repeats.\n\n"
        + table(["compilation cache", "wall s", "/ cache off", "/ cold",
                 "wall s, each repeat"], rows)
        + "\n" + src.note(page_dir)
    )


def sweep_page(src: Source, page_dir: str) -> str:
    r = src.rec
    med = {}
    for g in r["results"]:
        reps = g["repeats"]
        med[g["n"], g["path"]] = {
            **{f: median(x[f] for x in reps) for f in ("wall", "compile", "run")},
            "compiles": reps[0].get("compiles"), "mib": reps[0].get("mib")}
    rows = []
    for (n, path), m in med.items():
        loop = med.get((n, "loop"), {}).get("wall")
        rows.append([str(n), r.get("labels", {}).get(path, path),
                     num(m["compiles"], 0), num(m["compile"], 2), num(m["run"], 2),
                     num(m["wall"], 2), ratio(loop, m["wall"]),
                     num(m["wall"] / n, 3), num(m["mib"], 0)])
    return (
        f"## A sweep against a loop ({r.get('env', '?')})\n\n"
        f"{r.get('epochs', '?')} IRL epochs x {r.get('ppo_updates', '?')} PPO updates "
        f"per configuration; medians of {r.get('repeats', '?')} interleaved repeats; "
        "\"loop / this\": the loop's wall over this path's.\n\n"
        + table(["N", "path", "compiles", "compile s", "run s", "wall s",
                 "loop / this", "per config s", "XLA peak MiB"], rows)
        + "\n" + src.note(page_dir)
    )


def envs_page(src: Source, page_dir: str) -> str:
    rows = []
    for g in src.rec["results"]:
        sps = {k: g["steps"] * g["batch"] / median(v) for k, v in g["seconds"].items()}
        ours, single = sps["jaxirl"], median(g.get("gym_steps_per_s") or [])
        vec = median(g.get("gym_vec_steps_per_s") or [])
        rows.append([g["env"], str(g["batch"]), rate(ours),
                     f"{num(g['compile_s']['jaxirl'], 2)} s", rate(sps.get("bare")),
                     ratio(ours, sps.get("bare")), rate(sps.get("gymnax")),
                     ratio(ours, sps.get("gymnax")), rate(single),
                     ratio(ours, single, 0), rate(vec), ratio(ours, vec)])
    gx = src.rec.get("gymnax")
    return (
        "## Environment steps per second\n\n"
        "Random actions under `lax.scan`, auto-reset on, every output consumed; "
        f"medians of {src.rec.get('repeats', '?')} interleaved repeats"
        + (f"; gymnax {gx}" if gx else "") + ".\n\n"
        + table(["env", "batch", "jaxirl steps/s", "jaxirl compile", "bare jnp",
                 "÷bare", "gymnax", "÷gymnax", "gymnasium (1 env)", "÷gym",
                 "gymnasium vector", "÷gym-vec"], rows)
        + "\n" + src.note(page_dir)
    )


def ppo_page(src: Source, page_dir: str) -> str:
    rows, sb3 = [], []
    for g in src.rec["results"]:
        rs, target = g["runs"], g["target"]
        met = sum(x["eval"] >= target - 1e-6 for x in rs)
        hits = sum(x.get("t_target") is not None for x in rs)
        rows.append([
            g["env"], f"{target:g}", f"{rs[0]['steps']:,}",
            num(median(x["compile"] for x in rs), 1),
            num(median(x["train"] for x in rs), 1),
            num(median(x["total"] for x in rs), 1),
            f"{median(x['sps'] for x in rs):,.0f}",
            f"{num(median(x.get('t_target') for x in rs), 1)} ({hits}/{len(rs)})",
            (f"{num(median(x['eval'] for x in rs), 1)} "
             f"[{', '.join(num(x['eval'], 1) for x in rs)}]"),
            f"{met}/{len(rs)}"])
        if g.get("sb3"):
            st = median(x["train"] for x in g["sb3"])
            jt = median(x["total"] for x in rs)
            sb3.append([g["env"], num(st, 1),
                        f"{median(x['sps'] for x in g['sb3']):,.0f}",
                        num(median(x["eval"] for x in g["sb3"]), 1), num(jt, 1),
                        ratio(st, jt, 1)])
    text = (
        "## PPO\n\n"
        "A whole expert run of `ppo.default_config(env)` per repeat (a repeat is a "
        "seed): medians over the repeats; the greedy policy's return over "
        f"{src.rec.get('eval_episodes', '?')} gymnasium episodes, each repeat in "
        "brackets.\n\n"
        + table(["env", "target", "steps", "compile s", "train s", "compile+train s",
                 "steps/s", "in-training time to target s", "gymnasium return",
                 "target met"], rows)
    )
    if sb3:
        text += ("\nstable-baselines3 PPO, rl-zoo's hyperparameters, "
                 f"{src.rec.get('sb3_steps', '?'):,} steps:\n\n"
                 + table(["env", "SB3 train s", "SB3 steps/s", "SB3 return",
                          "jaxirl compile+train s", "SB3 / jaxirl wall"], sb3))
    return text + "\n" + src.note(page_dir)


def brax_backends_page(src: Source, page_dir: str) -> str:
    r = src.rec
    calls = r["num_envs"] * r["num_steps"]
    rows = []
    for g in r["results"]:
        bs = {b["backend"]: b for b in g["backends"]}
        ref = bs.get(g.get("default_backend")) or next(iter(bs.values()))
        ref_rate = calls / median(ref["step_s"])
        for name, b in bs.items():
            rt, ret = calls / median(b["step_s"]), b["seed_returns"]
            rows.append([f"brax/{g['env']}", name, f"{rt:,.0f}", ratio(rt, ref_rate),
                         num(b["compile_s"], 1), num(b["train_s"], 1),
                         ratio(b["train_s"], ref["train_s"]),
                         num(statistics.fmean(ret), 1), worst(ret, 1)])
    return (
        "## brax backends\n\n"
        f"Steps/s of {r['num_envs']} environments x {r['num_steps']} random steps "
        f"(median of {r.get('repeats', '?')} repeats); {r.get('seeds', '?')} PPO "
        "experts at once per backend, their greedy returns over "
        f"{r.get('eval_episodes', '?')} episodes (mean of seeds, worst seed). Ratios "
        "against the environment's default backend.\n\n"
        + table(["env", "backend", "steps/s", "ratio", "compile s", "train s",
                 "ratio", "mean of seeds", "worst seed"], rows)
        + "\n" + src.note(page_dir)
    )


def imitation_page(src: Source, page_dir: str) -> str:
    rows = []
    for r in src.rec["results"]:
        norm = (r["return_greedy"] - r["random"]) / (r["expert"] - r["random"])
        rows.append([r["method"], f"{r['steps']:,}", num(r["train_s"], 0),
                     f"{num(r['return_stochastic'], 1)} ± {num(r['std_stochastic'], 1)}",
                     f"{num(r['return_greedy'], 1)} ± {num(r['std_greedy'], 1)}",
                     num(norm, 3), num(r["expert"], 1), num(r["random"], 1),
                     f"imitation {r.get('imitation', '?')}, torch {r.get('torch', '?')}"])
    return (
        f"## The imitation library's reference ({src.rec.get('env', '?')})\n\n"
        "Its GAIL and AIRL tutorial settings on jaxirl's demonstrations (seed "
        f"{src.rec.get('seed', '?')}); returns over {src.rec.get('episodes', '?')} "
        "episodes, mean ± std over episodes.\n\n"
        + table(["method", "env steps", "train s", "return, evaluate_policy",
                 "return, greedy", "normalised (greedy)", "expert", "random",
                 "versions"], rows)
        + "\n" + src.note(page_dir)
    )


# ----------------------------------------------------------------- the pages
Renderer = Callable[[Source, str], str]
# benchmark -> (its page, its renderer); a page's sections come in this order
RENDERERS: dict[str, tuple[str, Renderer]] = {
    "results": ("results", results_page),
    "heldout": ("results", heldout_page),
    "user_task": ("results", user_task_page),
    "robustness": ("results", robustness_page),
    "methods": ("results", methods_page),
    "controllers": ("results", controllers_page),
    "dimension": ("results", dimension_page),
    "cold_run": ("benchmarks", cold_run_page),
    "compile_cache": ("benchmarks", compile_cache_page),
    "sweep": ("benchmarks", sweep_page),
    "envs": ("benchmarks", envs_page),
    "ppo": ("benchmarks", ppo_page),
    "brax_backends": ("benchmarks", brax_backends_page),
    "imitation_reference": ("benchmarks", imitation_page),
}
PAGES = {
    "results": ("Results",
                "What the learned rewards are worth, from `benchmarks/results/`."),
    "benchmarks": ("Benchmarks", "What the toolkit costs, from `benchmarks/results/`."),
}


def load(results_dir: str) -> list[Source]:
    """Every results file under ``results_dir``, sorted by name."""
    out = []
    for path in sorted(glob.glob(os.path.join(results_dir, "*.json"))):
        try:
            with open(path, encoding="utf-8") as f:
                rec = json.load(f)
        except (OSError, ValueError) as e:
            raise RenderError(f"{path}: not a results file ({e})") from e
        bench = rec.get("benchmark") if isinstance(rec, dict) else None
        if bench not in RENDERERS:
            raise RenderError(f"{path}: benchmark {bench!r} has no renderer; known: "
                              f"{', '.join(RENDERERS)}")
        out.append(Source(path, rec))
    return out


def _section(src: Source, page_dir: str) -> str:
    try:
        return RENDERERS[src.rec["benchmark"]][1](src, page_dir)
    except (KeyError, TypeError, ValueError, ZeroDivisionError, StopIteration) as e:
        raise RenderError(f"{src.path}: cannot render it ({type(e).__name__}: {e}); "
                          "is it the shape its benchmark writes?") from e


def page(name: str, sources: list[Source], page_dir: str) -> str:
    title, intro = PAGES[name]
    order = [b for b, (p, _) in RENDERERS.items() if p == name]
    mine = sorted((s for s in sources if RENDERERS[s.rec["benchmark"]][0] == name),
                  key=lambda s: (order.index(s.rec["benchmark"]),
                                 os.path.basename(s.path) != HEADLINE, s.path))
    counts = {b: sum(s.rec["benchmark"] == b for s in mine) for b in order}
    sections = []
    for s in mine:
        text = _section(s, page_dir)
        if counts[s.rec["benchmark"]] > 1:  # several files: headings name theirs
            text = "".join(
                f"{line.rstrip()} (`{os.path.basename(s.path)}`)\n"
                if line.startswith("## ") else line
                for line in text.splitlines(keepends=True))
        sections.append(text)
    return (GENERATED + f"\n# {title}\n\n{intro}\n\n"
            + ("\n".join(sections) or "No results files yet.\n"))


def readme_block(sources: list[Source], readme_dir: str) -> str:
    """What stands between the README's markers: the headline table of
    ``results.json`` (the README holds one; other ``results`` files go to the docs)."""
    heads = [s for s in sources if s.rec["benchmark"] == "results"
             and os.path.basename(s.path) == HEADLINE]
    if not heads:
        return (f"\nNo `{HEADLINE}` in `benchmarks/results/` yet: `python "
                f"benchmarks/results.py --json benchmarks/results/{HEADLINE}`, then "
                "`python benchmarks/render.py`.\n\n")
    (s,) = heads
    try:
        return "\n" + headline(s) + "\n" + s.note(readme_dir) + "\n"
    except (KeyError, TypeError, ValueError) as e:
        raise RenderError(f"{s.path}: cannot render it ({e})") from e


def splice(text: str, block: str, path: str) -> str:
    """``text`` with the lines between its one start and one end marker replaced by
    ``block``."""
    lines = text.splitlines(keepends=True)
    starts = [i for i, line in enumerate(lines) if line.strip() == START]
    ends = [i for i, line in enumerate(lines) if line.strip() == END]
    if len(starts) != 1 or len(ends) != 1 or ends[0] < starts[0]:
        raise RenderError(f"{path}: needs one line {START} and, after it, one line "
                          f"{END} (found {len(starts)} and {len(ends)})")
    return "".join(lines[: starts[0] + 1]) + block + "".join(lines[ends[0]:])


def render(results_dir: str, readme: str, docs_dir: str) -> dict[str, str]:
    """``{path: text}`` of every file this script writes."""
    sources = load(results_dir)
    try:
        with open(readme, encoding="utf-8") as f:
            text = f.read()
    except OSError as e:
        raise RenderError(f"{readme}: cannot read it ({e})") from e
    readme_dir = os.path.dirname(os.path.abspath(readme))
    docs_dir = os.path.abspath(docs_dir)
    return {
        os.path.join(docs_dir, "results.md"): page("results", sources, docs_dir),
        os.path.join(docs_dir, "benchmarks.md"): page("benchmarks", sources, docs_dir),
        readme: splice(text, readme_block(sources, readme_dir), readme),
    }


def _read(path: str) -> str | None:
    try:
        with open(path, encoding="utf-8") as f:
            return f.read()
    except FileNotFoundError:
        return None


def _write(path: str, text: str) -> None:
    """``text`` to ``path``: a temporary file beside it, then renamed."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=os.path.basename(path) + ".",
                               suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def _shown(path: str) -> str:
    rel = os.path.relpath(path)
    return path if rel.startswith("..") else rel


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true",
                   help="write nothing; exit 1 if any output differs from the disk")
    p.add_argument("--results", default=os.path.join(ROOT, "benchmarks", "results"))
    p.add_argument("--readme", default=os.path.join(ROOT, "README.md"))
    p.add_argument("--docs", default=os.path.join(ROOT, "docs"))
    a = p.parse_args(argv)
    try:
        outputs = render(a.results, a.readme, a.docs)
    except RenderError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    stale = [path for path, text in outputs.items() if _read(path) != text]
    if a.check:
        if stale:
            print(f"error: {', '.join(map(_shown, stale))} out of date with "
                  f"{_shown(a.results)}: run python benchmarks/render.py",
                  file=sys.stderr)
            return 1
        return 0
    for path in stale:
        _write(path, outputs[path])
        print(f"wrote {_shown(path)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
