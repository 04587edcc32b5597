"""Which brax backend trains fastest on this machine: spring, positional, generalized.

    python benchmarks/brax_backends.py [--envs inverted_pendulum,inverted_double_pendulum]
        [--backends spring,positional,generalized] [--repeats 5] [--seeds 6]
        [--eval-episodes 20] [--json FILE]

Per environment and backend, side by side in one process:
  - env steps/s of a jitted scan of 16 environments x 128 random steps (the PPO
    rollout's shape), median of ``--repeats`` interleaved repeats, compile excluded;
  - ``--seeds`` PPO experts with the environment's default config
    (``envs/brax_suite.py``), trained at once (vmapped over seeds): compile and
    training wall time, and each seed's greedy return over ``--eval-episodes`` episodes
    in the JAX environment, as the mean over seeds and the worst seed. One seed can
    hide a backend whose physics makes PPO unreliable (spring on inverted_pendulum).
Ratios are against the environment's default backend (``brax_suite.default_backend``).
``--json FILE`` also writes every repeat's and every seed's figures with the command,
commit, versions, device and date.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import envs  # noqa: E402
from benchmarks.provenance import provenance, write_json
from envs import brax_suite  # noqa: E402
from envs import episodes as episodes_lib  # noqa: E402
from jaxirl import ppo  # noqa: E402
from jaxirl.evaluation import as_numpy_policy  # noqa: E402

NUM_ENVS, NUM_STEPS = 16, 128


def stepper(name: str):
    env = envs.make(name, episode_length=1000, batch_size=NUM_ENVS, auto_reset=True)
    size = env.action_size

    def roll(key):
        def body(s, k):
            a = jax.random.uniform(k, (NUM_ENVS, size), minval=-1.0, maxval=1.0)
            s = env.step(s, a)
            return s, s.obs.sum() + s.reward.sum()

        s, out = jax.lax.scan(body, env.reset(key), jax.random.split(key, NUM_STEPS))
        return out.sum()

    return jax.jit(roll).lower(jax.random.key(0)).compile()


def train(name: str, seeds: int):
    """``seeds`` PPO experts of ``name``'s default config, vmapped over seeds 0..n-1:
    ``(cfg, stacked state, compile s, train s)``."""
    cfg = ppo.default_config(name)
    init, train_fn = ppo.make_ppo(name, cfg)
    keys = jax.vmap(jax.random.key)(jnp.arange(seeds))
    t0 = time.perf_counter()
    compiled = jax.jit(jax.vmap(lambda k: train_fn(init(k), None)[0])).lower(keys).compile()
    t1 = time.perf_counter()
    state = jax.block_until_ready(compiled(keys))
    return cfg, state, t1 - t0, time.perf_counter() - t1


def seed_returns(name: str, cfg, state, seeds: int, episodes: int) -> np.ndarray:
    """``[seeds]`` mean greedy returns over ``episodes`` JAX episodes, one a seed."""
    out = []
    for i in range(seeds):
        one = jax.tree.map(lambda x: x[i], state)
        policy = as_numpy_policy(name, cfg, one)
        out.append(episodes_lib.evaluate_policy(name, policy, episodes, seed=100_000).mean())
    return np.array(out)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--envs", default="inverted_pendulum,inverted_double_pendulum")
    p.add_argument("--backends", default=",".join(brax_suite.BACKENDS))
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--seeds", type=int, default=6, help="PPO experts a backend")
    p.add_argument("--eval-episodes", type=int, default=20)
    p.add_argument("--json", help="also write every repeat's and seed's figures here")
    args = p.parse_args(argv)
    backends = args.backends.split(",")
    print(f"jax {jax.__version__} on {jax.devices()[0].device_kind}, "
          f"{os.cpu_count()} CPUs; default backend {brax_suite.DEFAULT_BACKEND} "
          f"(per environment: brax_suite.default_backend)")
    record = []
    for env_name in args.envs.split(","):
        names = {b: f"brax/{env_name}@{b}" for b in backends}
        steppers = {b: stepper(n) for b, n in names.items()}
        times = {b: [] for b in backends}
        for r in range(args.repeats):  # interleaved
            for b, f in steppers.items():
                t0 = time.perf_counter()
                jax.block_until_ready(f(jax.random.key(r)))
                times[b].append(time.perf_counter() - t0)
        rows = {}
        for b, n in names.items():
            cfg, state, compile_s, train_s = train(n, args.seeds)
            ret = seed_returns(n, cfg, state, args.seeds, args.eval_episodes)
            rate = NUM_ENVS * NUM_STEPS / statistics.median(times[b])
            rows[b] = (rate, compile_s, train_s, ret, cfg.total_steps)
        ref = rows.get(brax_suite.default_backend(env_name), next(iter(rows.values())))
        print(f"\nbrax/{env_name}: {args.seeds} PPO experts of {ref[4]} steps at once; "
              f"steps/s of {NUM_ENVS} envs x {NUM_STEPS} random steps (median of "
              f"{args.repeats}); greedy returns over {args.eval_episodes} episodes")
        print(f"{'backend':<12}{'steps/s':>10}{'ratio':>7}{'compile s':>11}{'train s':>9}"
              f"{'ratio':>7}{'mean of seeds':>15}{'worst seed':>12}")
        for b, (rate, cs, ts, ret, _) in rows.items():
            print(f"{b:<12}{rate:>10.0f}{rate / ref[0]:>7.2f}{cs:>11.1f}{ts:>9.1f}"
                  f"{ts / ref[2]:>7.2f}{ret.mean():>15.1f}{ret.min():>12.1f}")
        record.append({
            "env": env_name, "default_backend": brax_suite.default_backend(env_name),
            "ppo_steps": ref[4],
            "backends": [{"backend": b, "step_s": times[b], "compile_s": cs,
                          "train_s": ts, "seed_returns": ret}
                         for b, (_, cs, ts, ret, _) in rows.items()]})
    if args.json:
        write_json(args.json, {
            "benchmark": "brax_backends", "num_envs": NUM_ENVS, "num_steps": NUM_STEPS,
            "repeats": args.repeats, "seeds": args.seeds,
            "eval_episodes": args.eval_episodes, "results": record,
            **provenance("benchmarks/brax_backends.py", argv)})


if __name__ == "__main__":
    main()
