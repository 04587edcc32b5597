"""Whether the PPO expert of a locomotion task moves: its greedy return as it trains.

    python benchmarks/locomotion_expert.py [--env seals-brax/hopper] [--updates N]
        [--chunk 20] [--seed 0] [--max-seconds 3600] [--json FILE]
        [--ppo FIELD=VALUE ...]

Trains ``ppo.default_config(env)`` (the spec's expert settings, ``--ppo`` over them,
``--updates`` PPO updates in all, default the settings' own) ``--chunk`` updates at a
time and after each chunk plays the greedy policy for one
1,000-step episode in 16 environments; prints the environment steps, the wall time
(compilation included) and the mean return, and stops at the settings' budget or after
``--max-seconds``. On ``seals-brax/hopper`` and ``walker2d`` a body that stands still
earns about 1,000 (the healthy reward); an expert that moves earns well above it.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[0] = ROOT

import jax  # noqa: E402

from benchmarks.provenance import provenance, write_json  # noqa: E402
from jaxirl import ppo  # noqa: E402
from jaxirl.cli import ppo_settings  # noqa: E402
from jaxirl.errors import UserError  # noqa: E402
from jaxirl.ppo.rollout import first_episodes_return, make_rollout  # noqa: E402

EVAL_ENVS = 16
EVAL_STEPS = 1000


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="seals-brax/hopper")
    p.add_argument("--updates", type=int, help="PPO updates in all")
    p.add_argument("--chunk", type=int, default=20, help="PPO updates between returns")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-seconds", type=float, default=3600.0)
    p.add_argument("--ppo", action="append", default=[], metavar="FIELD=VALUE",
                   help="a PPOConfig field over the expert's settings")
    p.add_argument("--json", help="write the curve here")
    a = p.parse_args(argv)
    cfg = dataclasses.replace(ppo.default_config(a.env), **dict(ppo_settings(a.ppo)))
    if a.chunk < 1 or (a.updates is not None and a.updates < a.chunk):
        raise UserError("--chunk must be >= 1 and --updates at least --chunk")
    total = cfg.num_updates if a.updates is None else a.updates
    chunks = max(total // a.chunk, 1)
    cfg = dataclasses.replace(cfg, num_updates=a.chunk)
    init, train = ppo.make_ppo(a.env, cfg)
    step = jax.jit(lambda s: train(s, None)[0])
    play = jax.jit(make_rollout(a.env, cfg, EVAL_ENVS, EVAL_STEPS, deterministic=True))
    state = init(jax.random.key(a.seed))
    t0, curve = time.perf_counter(), []
    for i in range(chunks):
        state = step(state)
        ret = float(first_episodes_return(play(state, jax.random.key(10_000 + i))))
        steps = (i + 1) * a.chunk * cfg.num_envs * cfg.num_steps
        curve.append({"steps": steps, "wall_s": round(time.perf_counter() - t0, 1),
                      "greedy_return": ret})
        print(f"{steps / 1e6:7.2f}M steps  {curve[-1]['wall_s']:7.0f} s  "
              f"greedy return {ret:8.1f}", flush=True)
        if curve[-1]["wall_s"] > a.max_seconds:
            break
    if a.json:
        write_json(a.json, {"benchmark": "locomotion_expert", "env": a.env,
                            "ppo": {**dataclasses.asdict(cfg), "num_updates": total},
                            "chunk_updates": a.chunk, "curve": curve,
                            **provenance("benchmarks/locomotion_expert.py", argv)})
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except (UserError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
