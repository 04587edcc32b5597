"""The defaults on tasks nobody tuned them on: ``random/<seed>`` (``envs/random_tasks.py``).

    python benchmarks/heldout.py --tasks 0-23 --json benchmarks/results/heldout.json

Each drawn task is one default run of ``python -m jaxirl.train`` on the scripted
demonstrator's demonstrations (``--demonstrator scripted``), seed 0, without the
polynomial baseline (a companion of the method, not what is measured). A task counts
as learnt when the fresh policy on the learned reward reaches ``THRESHOLD`` of the
demonstrator (normalised against random actions) and beats every control and the
still policy; the table lists each task's draws and figures and the share of tasks
learnt. Options this script does not know go to every run; runs under ``--out`` made
by this code are reused (``benchmarks.provenance.train_once``).
"""

from __future__ import annotations

import argparse
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[0] = ROOT  # noqa: E402

import envs  # noqa: E402
from benchmarks.provenance import provenance, train_once, write_json  # noqa: E402
from envs.random_tasks import draw  # noqa: E402

THRESHOLD = 0.9


def tasks(text: str) -> list[int]:
    """``"0-3,7"`` -> ``[0, 1, 2, 3, 7]``."""
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi or lo) + 1))
    return out


def verdict(row: dict) -> dict:
    """The task's figures: the fresh policy's normalised score, the best control or
    reference (``*_control``, ``still_policy``), whether the task was learnt, and
    ``true_reward``, PPO's on the true reward with the fresh policy's settings, budget
    and initial policy (its last rollout return, normalised; the run's
    ``learnability``): where it is far above the fresh policy, the reward is short,
    not the budget."""
    norm = row.get("normalised", {})
    fresh = norm.get("learned_reward_policy")
    others = {k: v for k, v in norm.items()
              if (k.endswith("_control") or k == "still_policy") and v is not None}
    best = max(others, key=others.get) if others else None
    learnt = (fresh is not None and fresh >= THRESHOLD
              and all(fresh > v for v in others.values()))
    true = (row.get("learnability") or {}).get("true_reward") or []
    returns = row.get("returns", {})
    rand, expert = (returns.get(k, {}).get("mean") for k in ("random_policy", "expert"))
    true_reward = (None if not true or rand is None or expert in (None, rand)
                   else (true[-1] - rand) / (expert - rand))
    return {"fresh": fresh, "true_reward": true_reward, "best_other": best,
            "best_other_score": others.get(best), "learnt": bool(learnt),
            "stopping": {k: v.get("epochs") for k, v in (row.get("stopping") or {}
                                                          ).items()},
            "wall_s": row.get("timings_s", {}).get("total_s")}


def table(records: list[dict]) -> str:
    head = ["task", "dynamics", "n", "obs", "actions", "ends", "horizon", "cost",
            "rotated", "fresh", "true reward", "best other", "learnt",
            "epochs (IRL, fresh)", "s"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in records:
        t, v = r["task"], r["result"]
        other = (f"{v['best_other']} {v['best_other_score']:.3f}"
                 if v["best_other"] else "—")
        stop = v["stopping"]
        lines.append("| " + " | ".join([
            f"random/{t['seed']}", t["dynamics"], str(t["controlled"]),
            str(t["obs_dim"]), "discrete" if t["discrete"] else "continuous",
            "terminates" if t["terminates"] else "fixed", str(t["horizon"]),
            f"{t['action_cost']:.2f}", "yes" if t["rotated"] else "no",
            f"{v['fresh']:.3f}",
            "—" if v.get("true_reward") is None else f"{v['true_reward']:.3f}",
            other, "yes" if v["learnt"] else "**no**",
            f"{stop.get('irl')}, {stop.get('learned_reward_policy')}",
            f"{v['wall_s']:.0f}"]) + " |")
    n = sum(r["result"]["learnt"] for r in records)
    lines.append(f"\n{n} of {len(records)} tasks learnt ({n / len(records):.0%}): "
                 f"the fresh policy at {THRESHOLD} of the demonstrator or more and "
                 "ahead of every control and the still policy.")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", default="0-23", help="task seeds: 0-23, or 1,5,9")
    p.add_argument("--seed", type=int, default=0, help="the runs' seed")
    p.add_argument("--out", default="runs/heldout")
    p.add_argument("--json", help="also write every task's record here")
    args, extra = p.parse_known_args(argv)
    records = []
    for seed in tasks(args.tasks):
        spec = envs.get_spec(f"random/{seed}")
        out = os.path.join(args.out, f"{spec.slug}-s{args.seed}")
        rc, row = train_once(out, ["--env", spec.name, "--seed", str(args.seed),
                                   "--demonstrator", "scripted", "--no-baseline",
                                   "--quiet", *extra])
        if rc != 0:
            return rc
        records.append({"task": draw(seed).describe(), "result": verdict(row),
                        "normalised": row.get("normalised"),
                        "source_hash": (row.get("provenance") or {}).get(
                            "source_hash")})
        print(table(records[-1:]).splitlines()[2], flush=True)
    md = table(records)
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "heldout.md"), "w") as f:
        f.write(md)
    print(md)
    if args.json:
        write_json(args.json, {"benchmark": "heldout", "threshold": THRESHOLD,
                               "tasks": records, "cli_args": extra,
                               **provenance("benchmarks/heldout.py", argv)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
