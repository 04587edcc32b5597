"""Does the learned reward transfer whatever the demonstrator? (the demonstrator study)

    python benchmarks/robustness.py [--envs seals/CartPole-v0,Pendulum-v1]
        [--sources ppo,scripted,noisy-actions,sensor-noise,few-1,few-3]
        [--seeds 0,1,2,3,4] [--out runs/robustness] [--json FILE]
        [extra jaxirl.train options]

Per environment, one demonstrations file per source (``jaxirl.experts``, demonstrator
seed 0), then one default ``python -m jaxirl.train --demos FILE --seed S`` per seed
(finished runs are reused). Sources:

- ``ppo``: the toolkit's PPO expert (the default demonstrations);
- ``scripted``: the environment's hand-written controller (``--demonstrator scripted``);
- ``noisy-actions``: the PPO expert with 25% of its actions replaced by random ones;
- ``scripted-noisy``: the scripted controller with 25% random actions;
- ``sensor-noise``: the PPO expert's observations with Gaussian noise of 0.1 standard
  deviations per coordinate;
- ``few-1``, ``few-3``: 1 and 3 episodes of the PPO expert.

The table (Markdown on stdout and in ``<out>/robustness.md``) gives, per environment and
source, the demonstrator's return, the fresh policy's return on the learned reward
(mean ± std and the worst seed; 100 gymnasium episodes each), as a share of the
demonstrator's and of the clean PPO expert's return, its normalised return, and the
constant / random controls and the polynomial baseline beside it. ``--json FILE`` also
writes every seed's figures (``benchmarks.results.seed_record``) with the command,
commit, versions, device and date.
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
from benchmarks.results import seed_record
from jaxirl import demos as demos_lib  # noqa: E402
from jaxirl import experts  # noqa: E402

# name -> make_demos keyword arguments
SOURCES = {
    "ppo": {},
    "scripted": dict(demonstrator="scripted"),
    "noisy-actions": dict(action_noise=0.25),
    "scripted-noisy": dict(demonstrator="scripted", action_noise=0.25),
    "sensor-noise": dict(obs_noise=0.1),
    "few-1": dict(episodes=1),
    "few-3": dict(episodes=3),
}


def demos_file(out: str, env: str, source: str) -> str:
    path = os.path.join(out, "demos", f"{envs.get_spec(env).slug}-{source}.npz")
    if not os.path.exists(path):
        os.makedirs(os.path.dirname(path), exist_ok=True)
        experts.make_demos(env, seed=0, out=path, **SOURCES[source])
    return path


def _mean(rows, key):
    xs = [r["returns"].get(key, {}).get("mean") for r in rows]
    xs = [x for x in xs if x is not None]
    return (float(np.mean(xs)), float(np.std(xs)), float(np.min(xs))) if xs else None


def table(results) -> str:
    head = ["env", "source", "demonstrator", "seeds", "fresh PPO, learned reward",
            "worst seed", "% of demonstrator (worst)", "% of clean expert (worst)",
            "normalised (worst)", "bias control (or constant +1)", "random control",
            "polynomial baseline"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for (env, source), (demo_ret, clean_ret, rows) in results.items():
        fresh = _mean(rows, "learned_reward_policy")
        norm = [r["normalised"].get("learned_reward_policy") for r in rows]
        cells = [env, source, f"{demo_ret:.1f}", str(len(rows))]
        cells += [f"{fresh[0]:.1f} ± {fresh[1]:.1f}", f"{fresh[2]:.1f}"]
        for ref in (demo_ret, clean_ret):  # shares of a negative return read inverted
            share = lambda x, ref=ref: 100 * (x / ref if ref > 0 else ref / x)  # noqa
            cells.append(f"{share(fresh[0]):.0f}% ({share(fresh[2]):.0f}%)")
        cells.append(f"{np.mean(norm):.3f} ({np.min(norm):.3f})")
        for key in ("bias_control", "random_control", "poly_baseline"):
            m = _mean(rows, key) or (key == "bias_control"
                                     and _mean(rows, "constant_control")) or None
            cells.append("—" if m is None else f"{m[0]:.1f} ± {m[1]:.1f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", default="seals/CartPole-v0,Pendulum-v1")
    p.add_argument("--sources", default="ppo,scripted,noisy-actions,sensor-noise,"
                   "few-1,few-3")
    p.add_argument("--seeds", default="0,1,2,3,4")
    p.add_argument("--out", default="runs/robustness")
    p.add_argument("--json", help="also write every seed's figures here")
    args, extra = p.parse_known_args(argv)
    unknown = set(args.sources.split(",")) - set(SOURCES)
    if unknown:
        p.error(f"unknown sources {sorted(unknown)}; known: {', '.join(SOURCES)}")
    results = {}
    seeds = [int(s) for s in args.seeds.split(",")]
    for env in args.envs.split(","):
        clean = demos_lib.load_demos(demos_file(args.out, env, "ppo"), env_name=env)
        for source in args.sources.split(","):
            path = demos_file(args.out, env, source)
            demos = demos_lib.load_demos(path, env_name=env)
            rows = []
            for seed in seeds:
                out = os.path.join(args.out, f"{envs.get_spec(env).slug}-{source}-s{seed}")
                rc, row = train_once(  # reused if this code made it
                    out, ["--demos", path, "--env", env, "--seed", str(seed),
                          "--quiet", *extra])
                if rc != 0:
                    return rc
                rows.append(row)
            # The demonstrator's return as recorded (noisy sources: the noisy one's).
            results[env, source] = (demos.metadata["demo_mean_return"],
                                    clean.metadata["expert_mean_return"], rows)
    md = table(results)
    with open(os.path.join(args.out, "robustness.md"), "w") as f:
        f.write(md)
    print(md)
    if args.json:
        record = [{"env": env, "source": source, "demonstrator_return": demo_ret,
                   "clean_expert_return": clean_ret,
                   "seeds": [seed_record(s, r) for s, r in zip(seeds, rows)]}
                  for (env, source), (demo_ret, clean_ret, rows) in results.items()]
        write_json(args.json, {"benchmark": "robustness", "results": record,
                               "cli_args": extra,
                               **provenance("benchmarks/robustness.py", argv)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
