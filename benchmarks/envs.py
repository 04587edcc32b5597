"""Environment steps per second: the ports against gymnasium, gymnax and a bare jnp loop.

    python benchmarks/envs.py [--repeats 5] [--batch-sizes 1,64,1024,4096] [--json FILE]

Every JAX contender runs random actions under ``jax.lax.scan`` with auto-reset on and
consumes every output it produces (rewards and observations summed into the result, so
XLA cannot drop the work). Repeats are interleaved (ours, bare, gymnax, ours, ...) and
medians reported; compile time is reported apart. Contenders:

- ``jaxirl``: ``envs.make_training_env`` (brax ``EpisodeWrapper`` + ``VmapWrapper`` +
  ``RandomAutoResetWrapper``), the configuration PPO trains on.
- ``bare``: the same dynamics functions, the same action sampling and a fresh reset
  where done (start states drawn for the whole batch, only on steps where some env is
  done), as plain arrays with no structs or wrappers: the practical ceiling. Ours can pass
  it on CartPole, where some env is done on most steps: ``RandomAutoResetWrapper`` then
  draws for a sixteenth of the batch.
- ``gymnax``: gymnax's port (optional ``bench`` extra), vmapped, its own auto-reset.
- ``gym``: gymnasium's own loop, one env; ``gym-vec``: gymnasium's numpy-vectorised env
  where it has one (CartPole only; Pendulum has no vector entry point).

``--json FILE`` also writes every repeat's figures with the command, commit, versions,
device and date.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import platform
import statistics
import sys
import time

# Run as a script, this file's folder comes first on sys.path and its name would shadow
# the `envs` package: put the repository root there instead.
sys.path[0] = str(pathlib.Path(__file__).resolve().parents[1])
# Compile times are part of what is measured: no persistent compilation cache.
os.environ.setdefault("JAXIRL_COMPILE_CACHE", "0")

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np

import envs
from benchmarks.provenance import provenance, write_json
from envs import cartpole, deps, pendulum

gymnax = None  # the reference, loaded by main (the ``bench`` extra) unless --no-gymnax


def _actions(name, key, batch):
    spec, env = envs.get_spec(name), envs.make(name)
    if not envs.is_discrete(env):
        lo, hi = spec.action_bounds
        return jax.random.uniform(key, (batch, env.action_size), minval=lo, maxval=hi)
    if env.action_size == 2:  # one random bit per env (cheaper than randint on threefry)
        return (jax.random.bits(key, (batch,), jnp.uint32) & 1).astype(jnp.int32)
    return jax.random.randint(key, (batch,), 0, env.action_size)


def make_ours(name, batch, steps):
    env = envs.make_training_env(name, batch)

    def run(key):
        def body(carry, _):  # one batched step, outputs summed into the carry
            state, key, acc = carry
            key, k = jax.random.split(key)
            state = env.step(state, _actions(name, k, batch))
            return (state, key, acc + state.reward.sum() + state.obs.sum()), None

        key, k = jax.random.split(key)
        carry = (env.reset(k), key, jnp.zeros(()))
        return jax.lax.scan(body, carry, None, steps)[0][2]

    return run


BARE = ("Pendulum-v1", "CartPole-v1")


def make_bare(name, batch, steps):
    limit = envs.get_spec(name).time_limit
    if name == "Pendulum-v1":
        p, high = pendulum.PendulumParams(), jnp.array([jnp.pi, 1.0])

        def dyn(s, a):
            s2, r = jax.vmap(lambda s, a: pendulum._dynamics(p, s, a))(s, a)
            return s2, r, jnp.zeros(batch, bool)

        def obs(s):
            return jnp.stack([jnp.cos(s[:, 0]), jnp.sin(s[:, 0]), s[:, 1]], -1)

        def fresh(k):
            return jax.random.uniform(k, (batch, 2), minval=-high, maxval=high)
    else:
        p = cartpole.CartPoleParams()

        def dyn(s, a):
            s2 = jax.vmap(lambda s, a: cartpole._dynamics(p, s, a))(s, a)
            return s2, jnp.ones(batch), cartpole.out_of_bounds(p, s2)

        def obs(s):
            return s

        def fresh(k):
            return jax.random.uniform(k, (batch, 4), minval=-0.05, maxval=0.05)

    def run(key):
        def body(carry, _):  # step, count time, reset where done
            s, t, key, acc = carry
            key, ka, kr = jax.random.split(key, 3)
            s, r, term = dyn(s, _actions(name, ka, batch))
            t = t + 1
            done = term | (t >= limit)
            acc = acc + r.sum() + obs(s).sum()
            # Draw start states only on steps where some env is done.
            new = jax.lax.cond(done.any(), fresh, lambda k: jnp.zeros_like(s), kr)
            s = jnp.where(done[:, None], new, s)
            return (s, jnp.where(done, 0, t), key, acc), None

        key, k = jax.random.split(key)
        carry = (fresh(k), jnp.zeros(batch, jnp.int32), key, jnp.zeros(()))
        return jax.lax.scan(body, carry, None, steps)[0][3]

    return run


def make_gymnax(name, batch, steps):
    env, params = gymnax.make(name)

    def run(key):
        def body(carry, _):  # gymnax step auto-resets
            obs, state, key, acc = carry
            key, ka, ks = jax.random.split(key, 3)
            acts = _actions(name, ka, batch)
            obs, state, r, _, _, _ = jax.vmap(env.step, (0, 0, 0, None))(
                jax.random.split(ks, batch), state, acts, params
            )
            return (obs, state, key, acc + r.sum() + obs.sum()), None

        key, k = jax.random.split(key)
        obs, state = jax.vmap(env.reset, (0, None))(jax.random.split(k, batch), params)
        return jax.lax.scan(body, (obs, state, key, jnp.zeros(())), None, steps)[0][3]

    return run


def gym_single(name, steps):
    env = gym.make(name)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    t0 = time.perf_counter()
    spec = envs.get_spec(name)
    acts = spec.random_actions(rng, steps)
    for a in acts:
        _, _, te, tr, _ = env.step(a if a.ndim else int(a))
        if te or tr:
            env.reset()
    return steps / (time.perf_counter() - t0)


def gym_vector(name, batch, steps):
    env = gym.make_vec(name, num_envs=batch, vectorization_mode="vector_entry_point")
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(rng.integers(0, 2, batch))  # autoreset inside
    return steps * batch / (time.perf_counter() - t0)


def compiled(fn):
    key = jax.random.key(0)
    t0 = time.perf_counter()
    exe = jax.jit(fn).lower(key).compile()
    return exe, time.perf_counter() - t0


def timed(exe, seed):
    t0 = time.perf_counter()
    exe(jax.random.key(seed)).block_until_ready()
    return time.perf_counter() - t0


def _fmt(v) -> str:
    """Steps per second in millions (M), or thousands (k) below 100k; "—" for none."""
    return "—" if v is None else (f"{v / 1e6:.2f}M" if v >= 1e5 else f"{v / 1e3:.0f}k")


def _ratio(a, b) -> str:
    return "—" if b is None else f"{a / b:.2f}"


def _row(name, batch, sps, comp, single, vec) -> str:
    """One environment and batch size as a markdown row."""
    ours, gx = sps["jaxirl"], sps.get("gymnax")
    return (
        f"| {name} | {batch} | {_fmt(ours)} | {comp['jaxirl']:.2f} s | "
        f"{_fmt(sps.get('bare'))} | {_ratio(ours, sps.get('bare'))} | {_fmt(gx)} | "
        f"{_ratio(ours, gx)} | {_fmt(single)} | "
        f"{ours / single:.0f} | {_fmt(vec)} | {_ratio(ours, vec)} |"
    )


def main(argv=None):
    global gymnax
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--batch-sizes", default="1,64,1024,4096")
    ap.add_argument("--envs", default="Pendulum-v1,CartPole-v1")
    ap.add_argument("--no-gymnax", dest="gymnax", action="store_false",
                    help="leave out the gymnax column (which needs the bench extra)")
    ap.add_argument("--json", help="also write every repeat's figures here")
    args = ap.parse_args(argv)
    if args.gymnax:
        try:
            gymnax = deps.load("gymnax", "gymnax", "benchmarks/envs.py")
        except deps.DependencyError as e:
            print(f"error: {e} (or leave it out: --no-gymnax)", file=sys.stderr)
            return 2
    batches = [int(b) for b in args.batch_sizes.split(",")]
    print(
        f"jax {jax.__version__}, device {jax.devices()[0].device_kind}, "
        f"{platform.processor() or platform.machine()}; medians of {args.repeats} "
        "interleaved repeats; steps/s in millions (M) unless marked k"
    )
    rows, record = [], []
    for name in args.envs.split(","):
        singles = [gym_single(name, 20_000) for _ in range(3)]
        single = statistics.median(singles)
        for batch in batches:
            steps = 20_000 if batch == 1 else max(500, 2_000_000 // batch)
            makers = {"jaxirl": make_ours}
            if name in BARE:  # hand-written jnp loops for the first two ports
                makers["bare"] = make_bare
            if gymnax is not None and name in gymnax.registered_envs:
                makers["gymnax"] = make_gymnax
            exes, comp = {}, {}
            for k, make in makers.items():
                exes[k], comp[k] = compiled(make(name, batch, steps))
                exes[k](jax.random.key(0)).block_until_ready()  # warm
            times = {k: [] for k in makers}
            for r in range(args.repeats):
                for k in makers:
                    times[k].append(timed(exes[k], r + 1))
            sps = {k: steps * batch / statistics.median(v) for k, v in times.items()}
            vec, vecs = None, None
            if name == "CartPole-v1" and batch > 1:
                vecs = [gym_vector(name, batch, max(50, 200_000 // batch))
                        for _ in range(3)]
                vec = statistics.median(vecs)
            rows.append((name, batch, sps, comp, single, vec))
            record.append({"env": name, "batch": batch, "steps": steps,
                           "seconds": times, "compile_s": comp,
                           "gym_steps_per_s": singles, "gym_vec_steps_per_s": vecs})
            print(_row(name, batch, sps, comp, single, vec), flush=True)
    print()
    print(
        "| env | batch | jaxirl steps/s | jaxirl compile | bare jnp | ÷bare | gymnax "
        "| ÷gymnax | gymnasium (1 env) | ÷gym | gymnasium vector | ÷gym-vec |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for row in rows:
        print(_row(*row))
    if args.json:
        # seconds: each contender's warm call of ``steps`` x ``batch`` steps, a repeat
        write_json(args.json, {"benchmark": "envs", "repeats": args.repeats,
                               "gymnax": getattr(gymnax, "__version__", None),
                               "results": record,
                               **provenance("benchmarks/envs.py", argv)})


if __name__ == "__main__":
    sys.exit(main())
