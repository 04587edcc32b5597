"""IRL results over several seeds: ``python -m jaxirl.train`` per environment and seed.

    python benchmarks/results.py --seeds 0,1,2 --envs CartPole-v1,seals/CartPole-v0,Pendulum-v1

Each (environment, seed) is one default run of the CLI (its own directory under
``--out``); the table gives the mean ± std over seeds of each policy's mean true return
(100 gymnasium episodes each), normalised returns, the reward agreement and the wall
time, Markdown on
stdout and in ``<out>/results.md``. Options this script does not know go to every
``jaxirl.train`` run. ``--json FILE`` also writes every seed's figures the table shows
(``benchmarks/render.py`` renders the docs from that file): runs found under ``--out``
are reused where the code that made them is this code (the same source hash; another
is refused with one ``error:`` line), and the file records the provenance of this
checkout. Each run is a process of its own.
"""

from __future__ import annotations

import argparse
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[0] = ROOT  # noqa: E402

import numpy as np  # noqa: E402

import envs  # noqa: E402
from benchmarks.provenance import provenance, train_once, write_json

POLICIES = [
    ("expert", "expert"),
    ("irl_policy", "IRL policy"),
    ("learned_reward_policy", "fresh PPO, learned reward"),
    ("bias_control", "learned bias control"),
    ("flipped_bias_control", "negated bias control"),
    ("random_control", "random-weights control"),
    ("poly_baseline", "polynomial baseline"),
    ("still_policy", "still policy"),
    ("random_policy", "random actions"),
]
# Normalised returns, (score - random) / (expert - random), of these policies.
NORMALISED = [
    ("learned_reward_policy", "fresh PPO, normalised (min)"),
    ("poly_baseline", "polynomial, normalised"),
]


def _ms(xs, f="{:.1f}"):
    xs = [x for x in xs if x is not None]
    if not xs:
        return "—"
    return f"{f.format(np.mean(xs))} ± {f.format(np.std(xs))}"


def table(rows_by_env: dict[str, list[dict]]) -> str:
    head = ["env", "seeds", "K (bandit)"] + [p for _, p in POLICIES] + [
        p for _, p in NORMALISED] + ["corr (expert)", "corr (grid)", "EPIC", "wall s"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for env, rows in rows_by_env.items():
        cells = [env, str(len(rows)), ",".join(str(r["k"]) for r in rows)]
        for key, _ in POLICIES:
            cells.append(_ms([r["returns"].get(key, {}).get("mean") for r in rows]))
        for i, (key, _) in enumerate(NORMALISED):
            xs = [r.get("normalised", {}).get(key) for r in rows]
            cell = _ms(xs, "{:.3f}")
            if i == 0 and None not in xs:  # every seed counts: show the worst
                cell += f" ({min(xs):.3f})"
            cells.append(cell)
        for key in ("corr_expert", "corr_grid", "epic"):
            cells.append(_ms([r[key] for r in rows], "{:.3f}"))
        cells.append(_ms([r["timings_s"]["total_s"] for r in rows], "{:.0f}"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def seed_record(seed: int, row: dict) -> dict:
    """The figures of seed ``seed``'s ``table_row.json`` that the tables show: each
    policy's mean return and normalised return, K, the reward's agreement (EPIC with
    its interval and its scale), the learnability curves and their area ratio, the
    wall time and the source hash of the code that made the run."""
    return {
        "seed": seed, "k": row.get("k"),
        "returns": {p: r.get("mean") for p, r in row["returns"].items()},
        "normalised": dict(row.get("normalised", {})),
        **{key: row.get(key) for key in ("corr_expert", "corr_grid", "epic",
                                          "epic_ci", "epic_scale", "learnability")},
        "wall_s": row.get("timings_s", {}).get("total_s"),
        "source_hash": (row.get("provenance") or {}).get("source_hash"),
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", default="CartPole-v1,seals/CartPole-v0,Pendulum-v1")
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--out", default="runs/results")
    p.add_argument("--json", help="also write every seed's figures here")
    args, extra = p.parse_known_args(argv)
    rows: dict[str, list[dict]] = {}
    records: dict[str, list[dict]] = {}  # the same, as --json writes them
    for env in args.envs.split(","):
        for seed in (int(s) for s in args.seeds.split(",")):
            out = os.path.join(args.out, f"{envs.get_spec(env).slug}-s{seed}")
            rc, row = train_once(  # reused if this code made it
                out, ["--env", env, "--seed", str(seed), "--quiet", *extra])
            if rc != 0:
                return rc
            rows.setdefault(env, []).append(row)
            records.setdefault(env, []).append(seed_record(seed, rows[env][-1]))
    md = table(rows)
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "results.md"), "w") as f:
        f.write(md)
    print(md)
    if args.json:
        write_json(args.json, {"benchmark": "results", "rows": records,
                               "cli_args": extra,
                               **provenance("benchmarks/results.py", argv)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
