"""How the learned reward scales with the state's dimension: ``reach/d<d>[-r<r>]``
and ``goal/d<d>[-rel][-cost]``.

    python benchmarks/dimension.py [--dims 4,8,16,32,64] [--relevant all,2,goal,goal-rel]
        [--methods rbf,rbf-relevance,poly,airl,gail,bc,nearest,pwil] [--seeds 0,1,2]
        [--eval-episodes 100] [--out runs/dimension] [--json FILE] [--cost-dims ...]
        [--update]

Two variants of the goal-reaching family (``envs/reach.py``): ``all``, every coordinate
controlled and rewarded (``reach/d<d>``), and ``r``, ``r`` relevant coordinates among
``d - r`` distractors that are random at reset, fixed in an episode and ignored by the
reward (``reach/d<d>-r<r>``); and the goal family (``envs/goal.py``), a target drawn
anew every episode: ``goal`` (the point and the target observed, ``goal/d<d>``),
``goal-rel`` (their difference observed too), ``goal-cost`` and ``goal-rel-cost`` (the
true reward charges for the action). Each (d, variant, method, seed) is one
``python -m jaxirl.train --demonstrator scripted`` run (the optimal controller's
demonstrations, as many as the task's settings say; finished runs under ``--out``
are reused), scored by its
normalised return, (score - random) / (expert - random), over ``--eval-episodes``
episodes. Methods: ``rbf`` (the default geometry), ``rbf-relevance`` (``--geometry
relevance``; its runs carry the polynomial baseline beside them), ``poly``, ``airl``
(AIRL's reward ``g``, a fresh policy), ``gail`` (its own policy), ``bc``, and the null
kernel baselines ``nearest`` (the nearest-expert-state reward, a fresh policy) and
``pwil`` (its own policy); the rbf runs carry the controls (constant and random
rewards).

The cost of one IRL epoch (the default rbf step, compiled, median of ``--cost-epochs``
epochs after the first) is measured in this process for each of ``--cost-dims``.

Prints Markdown tables and, with ``--json``, writes every per-seed figure with the
command, commit, versions, device and date; ``--update`` remakes only the rows
asked for and keeps the file's others (each row records its commit, the file's earlier
commands go under ``earlier``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[0] = ROOT

import numpy as np  # noqa: E402

from benchmarks.provenance import finished_row, provenance, write_json  # noqa: E402
from jaxirl.errors import UserError  # noqa: E402

METHODS = {  # name -> jaxirl.train arguments
    "rbf-relevance": ["--method", "rbf", "--geometry", "relevance"],  # + the baseline
    "rbf": ["--method", "rbf", "--no-baseline"],
    "poly": ["--method", "poly", "--no-controls", "--no-baseline"],
    "airl": ["--method", "airl", "--no-controls", "--no-baseline"],
    "gail": ["--method", "gail", "--no-controls", "--no-baseline"],
    "bc": ["--method", "bc", "--no-controls", "--no-baseline"],
    "nearest": ["--method", "nearest", "--no-controls", "--no-baseline"],
    "pwil": ["--method", "pwil", "--no-controls", "--no-baseline"],
}


GOAL_VARIANTS = ("goal", "goal-rel", "goal-cost", "goal-rel-cost")


def env_name(d: int, relevant: str) -> str:
    """The environment of variant ``relevant`` (``all``, a number of relevant
    coordinates, or ``goal[-rel][-cost]``) in ``d`` dimensions."""
    if relevant.startswith("goal"):
        return f"goal/d{d}{relevant[len('goal'):]}"
    return f"reach/d{d}" if relevant == "all" else f"reach/d{d}-r{relevant}"


def applies(d: int, relevant: str) -> bool:
    """Whether the variant exists in ``d`` dimensions (``r`` relevant need ``d > r``)."""
    return not relevant.isdigit() or int(relevant) < d


def run_one(out: str, env: str, method: str, seed: int, episodes: int) -> dict:
    """One run's ``table_row.json`` (made unless this code made it already: a run of
    other code is refused, ``benchmarks.provenance.finished_row``)."""
    run_dir = os.path.join(out, f"{env.replace('/', '-')}-{method}-s{seed}")
    row = finished_row(run_dir)
    if row is None:
        cmd = [sys.executable, "-m", "jaxirl.train", "--env", env, *METHODS[method],
               "--demonstrator", "scripted", "--seed", str(seed),
               "--eval-episodes", str(episodes), "--quiet", "--out", run_dir]
        subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
        row = finished_row(run_dir)
    return row


COST_UPDATES = 20  # PPO updates of the epoch whose cost is timed


def epoch_cost(d: int, epochs: int) -> float:
    """Seconds of one compiled IRL epoch of the default rbf step on ``reach/d<d>``."""
    from jaxirl import pipeline
    from jaxirl.methods import get_method
    from jaxirl.run_config import RunConfig

    times: list[float] = []
    with tempfile.TemporaryDirectory() as out:
        # at one budget for every d: the step's own cost
        cfg = RunConfig(env=f"reach/d{d}", demonstrator="scripted", baseline=False,
                        out=out, epochs=epochs + 1, ppo_updates=COST_UPDATES).resolved()
        s = get_method("rbf").setup(cfg, pipeline.load_data(cfg))
        pipeline.run_epochs(s.machine.irl.step, pipeline.stack([s.state]), s.expert,
                            epochs + 1,
                            callbacks=[lambda *_: times.append(time.perf_counter())])
    return statistics.median(np.diff(times))


def _summary(rows: list[dict]) -> dict:
    scores = [r["normalised"][r["scored_policy"]] for r in rows]
    out = {"mean": float(np.mean(scores)), "worst": float(np.min(scores)),
           "per_seed": [float(x) for x in scores]}
    for c in ("bias_control", "flipped_bias_control", "random_control", "still_policy",
              "constant_control", "poly_baseline"):
        vals = [r["normalised"].get(c) for r in rows if r["normalised"].get(c) is not None]
        if vals:
            out[c] = float(np.mean(vals))
    return out


def plot(results: list[dict], costs: dict, path: str) -> None:
    """Normalised return (worst seed) against d per variant and method, and the
    epoch's cost against d."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    variants = sorted({r["relevant"] for r in results})
    fig, axes = plt.subplots(1, len(variants) + 1, figsize=(4.2 * (len(variants) + 1), 3.4))
    for ax, v in zip(axes, variants):
        rows = [r for r in results if r["relevant"] == v]
        for m in dict.fromkeys(r["method"] for r in rows):
            pts = sorted((r["d"], r["worst"]) for r in rows if r["method"] == m)
            ax.plot(*zip(*pts), marker="o", label=f"{m} (worst seed)")
        pts = sorted((r["d"], r["poly_baseline"]) for r in rows if "poly_baseline" in r)
        if pts:
            ax.plot(*zip(*pts), marker="s", ls="--", label="polynomial (mean)")
        control = lambda r: r.get("bias_control", r.get("constant_control"))  # noqa
        pts = sorted((r["d"], control(r)) for r in rows
                     if control(r) is not None and r["method"] == "rbf-relevance")
        if pts:
            ax.plot(*zip(*pts), marker="x", ls=":", c="gray",
                    label="bias control (constant +1 before it)")
        ax.axhline(0.9, c="k", lw=0.5)
        ax.set_xscale("log", base=2)
        ax.set_ylim(-0.2, 1.05)
        ax.set_xlabel("state dimension d")
        ax.set_title("every coordinate relevant" if v == "all" else
                     f"{v}/d<d>" if v.startswith("goal") else f"{v} relevant of d")
    axes[0].set_ylabel("normalised return, fresh policy")
    axes[0].legend(fontsize=7)
    if costs:
        ax = axes[-1]
        ds = sorted(costs)
        ax.plot(ds, [costs[d] for d in ds], marker="o")
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel("state dimension d")
        ax.set_ylabel("seconds per IRL epoch (rbf)")
        ax.set_title("cost of one epoch")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--dims", default="4,8,16,32,64")
    p.add_argument("--relevant", default="all,2",
                   help="variants: 'all' and/or numbers of relevant coordinates "
                   "(reach), goal, goal-rel, goal-cost, goal-rel-cost (goal)")
    p.add_argument("--methods", default=",".join(METHODS))
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--eval-episodes", type=int, default=100)
    p.add_argument("--out", default=os.path.join("runs", "dimension"))
    p.add_argument("--json", help="write every figure here")
    p.add_argument("--cost-dims", default="4,8,16,32,64",
                   help="dimensions whose epoch cost is timed ('' for none)")
    p.add_argument("--cost-epochs", type=int, default=5)
    p.add_argument("--plot", help="draw both curves into this PNG")
    p.add_argument("--update", action="store_true",
                   help="keep the rows (and epoch costs) of the existing --json file "
                   "that this command does not make; each row records its commit")
    a = p.parse_args(argv)
    dims = [int(x) for x in a.dims.split(",") if x]
    variants = [v for v in a.relevant.split(",") if v]
    methods = [m for m in a.methods.split(",") if m]
    seeds = [int(s) for s in a.seeds.split(",") if s]
    bad = [v for v in variants if not (v == "all" or v.isdigit() or v in GOAL_VARIANTS)]
    if bad:
        print(f"error: unknown variants {', '.join(bad)}; known: all, a number of "
              f"relevant coordinates, {', '.join(GOAL_VARIANTS)}", file=sys.stderr)
        return 2
    unknown = sorted(set(methods) - set(METHODS))
    if unknown:
        print(f"error: unknown methods {', '.join(unknown)}; known: {', '.join(METHODS)}",
              file=sys.stderr)
        return 2
    results = []
    for v in variants:
        for d in dims:
            if not applies(d, v):
                continue
            env = env_name(d, v)
            for m in methods:
                rows = [run_one(a.out, env, m, s, a.eval_episodes) for s in seeds]
                results.append({"env": env, "d": d, "relevant": v, "method": m,
                                "seeds": seeds, **_summary(rows)})
                r = results[-1]
                print(f"{env:16s} {m:14s} mean {r['mean']:.3f} worst {r['worst']:.3f}",
                      flush=True)
    costs = {int(d): epoch_cost(int(d), a.cost_epochs)
             for d in a.cost_dims.split(",") if d}
    print("\n| env | method | seeds | normalised mean | worst seed | bias control | "
          "random | polynomial |")
    print("|---|---|---|---|---|---|---|---|")
    for r in results:
        extra = [r.get(k) for k in ("bias_control", "random_control", "poly_baseline")]
        cells = " | ".join("" if x is None else f"{x:.3f}" for x in extra)
        print(f"| {r['env']} | {r['method']} | {len(r['seeds'])} | {r['mean']:.3f} | "
              f"{r['worst']:.3f} | {cells} |")
    if costs:
        print("\n| d | seconds per IRL epoch (rbf, default) |\n|---|---|")
        for d, s in costs.items():
            print(f"| {d} | {s:.3f} |")
    record = {"benchmark": "dimension", "results": results, "epoch_cost_s": costs,
              "eval_episodes": a.eval_episodes,
              **provenance("benchmarks/dimension.py", argv)}
    for r in results:
        r["commit"] = record["commit"]
    if a.update and a.json and os.path.exists(a.json):
        record = updated(a.json, record)
    if a.plot:
        plot(record["results"], record["epoch_cost_s"], a.plot)
    if a.json:
        write_json(a.json, record)
    return 0


def updated(path: str, record: dict) -> dict:
    """``record`` with the rows and epoch costs of the results file at ``path`` that
    it does not have (in that file's order, new rows after), and that file's
    provenance added to its ``earlier``."""
    with open(path) as f:
        old = json.load(f)
    made = {(r["env"], r["method"]): r for r in record["results"]}
    rows = [made.pop((r["env"], r["method"]), None) or {"commit": old["commit"], **r}
            for r in old["results"]]
    earlier = old.get("earlier", []) + [{k: old[k] for k in ("command", "commit", "date")}]
    return {**record, "results": rows + list(made.values()),
            "epoch_cost_s": {int(d): s for d, s in {**old.get("epoch_cost_s", {}),
                                                    **record["epoch_cost_s"]}.items()},
            "earlier": earlier}


if __name__ == "__main__":
    try:
        sys.exit(main())
    except UserError as e:  # a finished run of other code (finished_row)
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
