"""A user's own task through the public API alone, with the defaults.

    python benchmarks/user_task.py --dims 20,32 --seeds 0,1,2 --json benchmarks/results/user_task.json

An ``n``-dimensional double integrator (``n / 2`` positions and their velocities,
every coordinate relevant) defined as a user would: a ``brax.envs.Env`` of its own, an
``envs.EnvSpec`` with a hand-written PD demonstrator and the true reward, then
``RunConfig(env=SPEC, demonstrator="scripted")`` and ``jaxirl.runs.run`` with nothing
else set. Nothing of it is registered or known to the toolkit's settings beyond what
the spec says. Each run is a process of its own; a finished run of this code under
``--out`` is reused.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[0] = ROOT  # noqa: E402

import envs  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from brax.envs.base import Env, State  # noqa: E402

DT = 0.1
HORIZON = 100


class DoubleIntegrator(Env):
    """``[p, v]`` in ``R^(n/2) x R^(n/2)``: ``v' = v + DT a``, ``p' = p + DT v'``;
    reward ``-||p'||``; starts ``p ~ U(-1, 1)``, ``v = 0``."""

    discrete_actions = False
    max_episode_steps = HORIZON

    def __init__(self, dim: int):
        self.dim, self.half = dim, dim // 2

    def reset(self, rng):
        p = jax.random.uniform(rng, (self.half,), jnp.float32, -1.0, 1.0)
        x = jnp.concatenate([p, jnp.zeros_like(p)])
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=x, obs=x, reward=zero, done=zero)

    def step(self, state, action):
        h, x = self.half, state.pipeline_state
        v = x[h:] + DT * jnp.clip(action, -1.0, 1.0)
        p = x[:h] + DT * v
        new = jnp.concatenate([p, v])
        return state.replace(pipeline_state=new, obs=new, reward=reward(new, h))

    @property
    def observation_size(self):
        return self.dim

    @property
    def action_size(self):
        return self.half

    @property
    def backend(self):
        return "jax"


def reward(obs, half):
    return -jnp.sqrt(jnp.sum(obs[..., :half] ** 2, -1) + 1e-12)


def spec(dim: int) -> envs.EnvSpec:
    half = dim // 2

    def pd(obs):
        obs = np.asarray(obs)
        return np.clip(-2.0 * obs[:, :half] - 2.5 * obs[:, half:], -1, 1).astype(
            np.float32)

    return envs.EnvSpec(
        name=f"user/double-integrator-{dim}", make=lambda **_: DoubleIntegrator(dim),
        time_limit=HORIZON, terminates=False,
        transition_reward=lambda obs, action, next_obs: reward(next_obs, half),
        state_reward=lambda obs: reward(obs, half), scripted_policy=pd)


def one(dim: int, seed: int, out: str) -> int:
    """The run itself (in this process): the defaults, the public API."""
    from jaxirl import runs
    from jaxirl.run_config import RunConfig

    runs.run(RunConfig(env=spec(dim), demonstrator="scripted", seed=seed, out=out,
                       baseline=False), progress=False, log=lambda *_: None)
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dims", default="20,32")
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--out", default="runs/user_task")
    p.add_argument("--json")
    p.add_argument("--one", nargs=3, metavar=("DIM", "SEED", "OUT"), help="internal")
    a = p.parse_args(argv)
    if a.one:
        return one(int(a.one[0]), int(a.one[1]), a.one[2])
    from benchmarks.provenance import finished_row, provenance, write_json

    records = []
    for dim in (int(d) for d in a.dims.split(",")):
        for seed in (int(s) for s in a.seeds.split(",")):
            out = os.path.join(a.out, f"d{dim}-s{seed}")
            row = finished_row(out)
            if row is None:
                rc = subprocess.run([sys.executable, __file__, "--one", str(dim),
                                     str(seed), out], check=False).returncode
                if rc != 0:
                    return rc
                row = finished_row(out)
            norm = row["normalised"]
            controls = {k: v for k, v in norm.items()
                        if k.endswith("_control") or k == "still_policy"}
            records.append({"dim": dim, "seed": seed, "normalised": norm,
                            "stopping": {k: v["epochs"] for k, v in
                                         row["stopping"].items()},
                            "ahead_of_controls": all(
                                norm["learned_reward_policy"] > v
                                for v in controls.values() if v is not None),
                            "wall_s": row["timings_s"]["total_s"]})
            print(json.dumps(records[-1]), flush=True)
    if a.json:
        write_json(a.json, {"benchmark": "user_task", "horizon": HORIZON,
                            "rows": records, **provenance("benchmarks/user_task.py",
                                                          argv)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
