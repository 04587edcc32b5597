"""Demonstrations from hand-written controllers that are not the spec's own.

    python benchmarks/controllers.py [--controllers linear,lookahead,switching]
        [--geometries expert,relevance] [--seeds 0,1,2] [--fresh-epochs default,10]
        [--eval-episodes 100] [--out runs/controllers] [--json FILE]

seals/CartPole-v0 with three balancing controllers of other gains and other structure
than the spec's ``state_feedback`` (``theta + 0.5 theta_dot + 0.01 x_dot > 0``):

- ``linear``: LQR-like full state feedback, ``x + 1.5 x_dot + 18 theta + 3 theta_dot``;
- ``lookahead``: pushes toward where the pole will be in 0.1 s, with cart centring,
  ``theta + 0.1 theta_dot + 0.02 (x + x_dot) > 0``;
- ``switching``: not linear: near upright it damps the pole's velocity alone, further
  out it pushes toward the side the pole leans to.

Each controller records the spec's 10 x 500-step demonstrations (seed 0, gymnasium);
then one default ``python -m jaxirl.train --demos FILE --geometry G --seed S
[--fresh-epochs F]`` per geometry, fresh budget (``default``: the run's own epochs) and
seed (finished runs reused). The figure is the fresh policy's return on the learned
reward as a share of the demonstrator's, every seed.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[0] = ROOT

import numpy as np  # noqa: E402

import envs  # noqa: E402
from benchmarks.provenance import finished_row, provenance, write_json  # noqa: E402
from jaxirl.errors import UserError  # noqa: E402

ENV = "seals/CartPole-v0"


def linear(obs: np.ndarray) -> np.ndarray:
    x, xd, th, thd = obs.T
    return (x + 1.5 * xd + 18.0 * th + 3.0 * thd > 0).astype(np.int32)


def lookahead(obs: np.ndarray) -> np.ndarray:
    x, xd, th, thd = obs.T
    return (th + 0.1 * thd + 0.02 * (x + xd) > 0).astype(np.int32)


def switching(obs: np.ndarray) -> np.ndarray:
    _, xd, th, thd = obs.T
    near = np.abs(th) < 0.02
    return np.where(near, thd + 0.05 * xd > 0, th > 0).astype(np.int32)


CONTROLLERS = {"linear": linear, "lookahead": lookahead, "switching": switching}


def demos_file(out: str, name: str) -> tuple[str, float]:
    """The controller's demonstrations (made unless there) and its mean return."""
    from jaxirl import demos as demos_lib
    from jaxirl import experts

    path = os.path.join(out, "demos", f"{name}.npz")
    if not os.path.exists(path):
        os.makedirs(os.path.dirname(path), exist_ok=True)
        spec = dataclasses.replace(envs.get_spec(ENV), scripted_policy=CONTROLLERS[name])
        experts.make_demos(spec, demonstrator="scripted", seed=0, out=path)
    meta = demos_lib.load_demos(path, env_name=ENV).metadata
    return path, float(meta["expert_mean_return"])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--controllers", default=",".join(CONTROLLERS))
    p.add_argument("--geometries", default="expert,relevance")
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--fresh-epochs", default="default",
                   help="fresh budgets, comma-separated: default or a number of epochs")
    p.add_argument("--eval-episodes", type=int, default=100)
    p.add_argument("--out", default=os.path.join("runs", "controllers"))
    p.add_argument("--json")
    a = p.parse_args(argv)
    results = []
    for name in a.controllers.split(","):
        path, demo_return = demos_file(a.out, name)
        for g, fresh in ((g, f) for g in a.geometries.split(",")
                         for f in a.fresh_epochs.split(",")):
            fresh_epochs = None if fresh == "default" else int(fresh)
            extra = [] if fresh_epochs is None else ["--fresh-epochs", str(fresh_epochs)]
            rets = []
            for s in (int(x) for x in a.seeds.split(",")):
                tag = "" if fresh_epochs is None else f"-f{fresh_epochs}"
                run_dir = os.path.join(a.out, f"{name}-{g}{tag}-s{s}")
                row = finished_row(run_dir)
                if row is None:
                    subprocess.run(
                        [sys.executable, "-m", "jaxirl.train", "--env", ENV, "--demos",
                         path, "--geometry", g, "--seed", str(s), "--quiet",
                         "--eval-episodes", str(a.eval_episodes), "--out", run_dir,
                         *extra],
                        cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
                    row = finished_row(run_dir)
                rets.append(row["returns"]["learned_reward_policy"]["mean"])
            share = [r / demo_return for r in rets]
            results.append({"controller": name, "demonstrator_return": demo_return,
                            "geometry": g, "fresh_epochs": fresh_epochs,
                            "fresh_policy_returns": rets,
                            "share_of_demonstrator": share, "worst": min(share)})
            print(f"{name:10s} ({demo_return:6.1f}) {g:9s} {fresh:>7s} "
                  + " ".join(f"{r:6.1f}" for r in rets) + f"  worst {min(share):.0%}",
                  flush=True)
    if a.json:
        write_json(a.json, {"benchmark": "controllers", "env": ENV, "results": results,
                            "eval_episodes": a.eval_episodes,
                            **provenance("benchmarks/controllers.py", argv)})
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except UserError as e:  # a finished run of other code (finished_row)
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
