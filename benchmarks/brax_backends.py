"""Which brax backend trains fastest on this machine: spring, positional, generalized.

    python benchmarks/brax_backends.py [--envs inverted_pendulum,inverted_double_pendulum]
        [--backends spring,positional,generalized] [--repeats 5] [--eval-episodes 20]

Per environment and backend, side by side in one process:
  - env steps/s of a jitted scan of 16 environments x 128 random steps (the PPO
    rollout's shape), median of ``--repeats`` interleaved repeats, compile excluded;
  - one PPO expert with the environment's default config (``envs/brax_suite.py``):
    compile and training wall time, and its greedy return over ``--eval-episodes``
    episodes in the JAX environment.
Ratios are against the default backend (``envs.brax_suite.DEFAULT_BACKEND``).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import jax  # noqa: E402

import envs  # noqa: E402
from envs import brax_suite  # noqa: E402
from envs import episodes as episodes_lib  # noqa: E402
from jaxirl import ppo  # noqa: E402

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


def train(name: str):
    cfg = ppo.default_config(name)
    init, train_fn = ppo.make_ppo(name, cfg)
    t0 = time.perf_counter()
    compiled = jax.jit(lambda k: train_fn(init(k), None)[0]).lower(
        jax.random.key(0)).compile()
    t1 = time.perf_counter()
    state = jax.block_until_ready(compiled(jax.random.key(0)))
    return cfg, state, t1 - t0, time.perf_counter() - t1


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--envs", default="inverted_pendulum,inverted_double_pendulum")
    p.add_argument("--backends", default=",".join(brax_suite.BACKENDS))
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--eval-episodes", type=int, default=20)
    args = p.parse_args(argv)
    backends = args.backends.split(",")
    print(f"jax {jax.__version__} on {jax.devices()[0].device_kind}, "
          f"{os.cpu_count()} CPUs; default backend {brax_suite.DEFAULT_BACKEND}")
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
            cfg, state, compile_s, train_s = train(n)
            policy = ppo.as_numpy_policy(n, cfg, state)
            ret = episodes_lib.evaluate_policy(n, policy, args.eval_episodes, seed=100_000)
            rate = NUM_ENVS * NUM_STEPS / statistics.median(times[b])
            rows[b] = (rate, compile_s, train_s, ret.mean(), ret.std(), cfg.total_steps)
        ref = rows.get(brax_suite.DEFAULT_BACKEND, next(iter(rows.values())))
        print(f"\nbrax/{env_name}: PPO expert {ref[5]} steps; steps/s of {NUM_ENVS} envs "
              f"x {NUM_STEPS} random steps (median of {args.repeats})")
        print(f"{'backend':<12}{'steps/s':>10}{'ratio':>7}{'compile s':>11}{'train s':>9}"
              f"{'ratio':>7}{'expert return':>20}")
        for b, (rate, cs, ts, mean, std, _) in rows.items():
            print(f"{b:<12}{rate:>10.0f}{rate / ref[0]:>7.2f}{cs:>11.1f}{ts:>9.1f}"
                  f"{ts / ref[2]:>7.2f}{mean:>12.1f} ± {std:<6.1f}")


if __name__ == "__main__":
    main()
