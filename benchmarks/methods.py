"""The standard methods side by side: rbf, poly, GAIL, AIRL, BC and the null kernel
baselines (the nearest-expert-state reward, PWIL) in one harness.

    python benchmarks/methods.py [--envs seals/CartPole-v0,Pendulum-v1] [--seeds 3]
                                 [--methods rbf,poly,gail,airl,bc] [--episodes 100]
                                 [--json FILE]

Each (environment, method, seed) is one ``python -m jaxirl.train --method M --seed S``
run in a process of its own (``benchmarks.provenance.train_once``: one process's
compiled programs for dozens of runs outgrow what XLA:CPU can map), under ``--out``
(default a temporary directory; runs there made by this code are reused), the controls
and the polynomial baseline off: the cached expert of that seed and its
demonstrations, the method's default epochs, and the true return of the policy the
method is scored by (its ``Method.scored_policy``: the fresh PPO policy on the learned
reward for rbf, poly, AIRL and nearest, GAIL's and PWIL's own policies, the BC
policy) over ``--episodes``
gymnasium episodes. Normalised return: ``(score - random) / (expert - random)``
(``scoring.normalised``) with that seed's expert (its demonstrations' mean return) and
uniform random actions. The table gives, per method, the mean ± std over seeds of the
raw and normalised returns, the worst seed's normalised return, and the wall time
(all seeds together, and per seed: each run's own, its compilations included; the
persistent compilation cache is off, so every run of the benchmark compiles alike).
``--json FILE`` also writes every seed's figures with the command, commit, versions,
device and date.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
os.environ.setdefault("JAXIRL_COMPILE_CACHE", "0")

import jax  # noqa: E402
import numpy as np  # noqa: E402

from benchmarks.provenance import provenance, train_once, write_json  # noqa: E402
from jaxirl import methods, scoring  # noqa: E402
from jaxirl.run_config import RunConfig  # noqa: E402


def run_one(env: str, method: str, seed: int, episodes: int, root: str) -> dict | None:
    """One run's figures; None where its process failed (its status printed)."""
    cfg = RunConfig(env=env, method=method, seed=seed).resolved()
    out = os.path.join(root, f"{cfg.spec.slug}-{method}-s{seed}")
    rc, row = train_once(out, ["--env", env, "--method", method, "--seed", str(seed),
                               "--eval-episodes", str(episodes), "--no-controls",
                               "--no-baseline", "--quiet", "--no-compile-cache"])
    if row is None:
        print(f"{env} {method} seed {seed}: the run failed (status {rc})",
              file=sys.stderr)
        return None
    wall = row["timings_s"]["total_s"]
    r = row["returns"]
    key = row["scored_policy"]
    score = r[key]["mean"]
    rand, expert = r["random_policy"]["mean"], r["expert"]["mean"]
    return {"env": env, "method": method, "seed": seed, "scored_policy": key,
            "score": score,
            "expert": expert, "random": rand,
            "normalised": scoring.normalised(score, rand, expert), "wall_s": wall,
            "epochs": cfg.epochs, "ppo_updates": cfg.ppo_updates,
            "epic": row.get("epic"), "corr_expert": row.get("corr_expert")}


def _ms(x) -> str:
    x = [v for v in x if v is not None]
    return "—" if not x else f"{np.mean(x):.3f} ± {np.std(x):.3f}"


def table(results: list[dict]) -> str:
    lines = [
        "| env | method | scored policy | return (mean ± std) | expert | random | "
        "normalised | worst seed | EPIC | wall s (all seeds) | s per seed |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for env in dict.fromkeys(r["env"] for r in results):
        for method in dict.fromkeys(r["method"] for r in results):
            rs = [r for r in results if r["env"] == env and r["method"] == method]
            if not rs:
                continue
            sc = [r["score"] for r in rs]
            norm = [r["normalised"] for r in rs if r["normalised"] is not None]
            walls = [r["wall_s"] for r in rs]
            epic = [r["epic"] for r in rs if r["epic"] is not None]
            cells = [
                env, method, methods.get_method(method).scored_policy,
                f"{np.mean(sc):.1f} ± {np.std(sc):.1f}",
                f"{np.mean([r['expert'] for r in rs]):.1f}",
                f"{np.mean([r['random'] for r in rs]):.1f}",
                _ms(norm), f"{min(norm):.3f}" if norm else "—",
                f"{np.mean(epic):.3f}" if epic else "—",
                f"{sum(walls):.0f}", " / ".join(f"{w:.0f}" for w in walls),
            ]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--envs", default="seals/CartPole-v0,Pendulum-v1")
    p.add_argument("--methods", default=",".join(methods.method_names()))
    p.add_argument("--seeds", type=int, default=3, help="seeds 0 .. N-1")
    p.add_argument("--episodes", type=int, default=100, help="gymnasium episodes")
    p.add_argument("--json", help="also write the per-seed results here")
    p.add_argument("--out", help="where the runs go (default: a temporary directory)")
    args = p.parse_args(argv)
    envs_ = [e.strip() for e in args.envs.split(",") if e.strip()]
    ms = [m.strip() for m in args.methods.split(",") if m.strip()]
    for m in ms:
        if m not in methods.method_names():
            p.error(f"unknown method {m!r}; valid: {', '.join(methods.method_names())}")
    print(f"jax {jax.__version__}, {jax.devices()[0].platform} x{len(jax.devices())}, "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores")
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        root = args.out or tmp
        for env in envs_:
            for m in ms:
                for seed in range(args.seeds):
                    r = run_one(env, m, seed, args.episodes, root)
                    if r is None:
                        return 1
                    results.append(r)
                    print(f"{env} {m} seed {seed}: {r['score']:.1f} (normalised "
                          f"{r['normalised']:.3f}, {r['epochs']} epochs x "
                          f"{r['ppo_updates']} updates) {r['wall_s']:.0f} s",
                          flush=True)
    print()
    print(table(results))
    if args.json:
        write_json(args.json, {"benchmark": "methods", "episodes": args.episodes,
                               "results": results,
                               **provenance("benchmarks/methods.py", argv)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
