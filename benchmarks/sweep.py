"""Sweep benchmark: N configurations in one vmapped IRL step against N runs in a loop.

    python benchmarks/sweep.py [--env CartPole-v1] [--ns 1,4,20,60] [--repeats 3]
                               [--epochs 2] [--ppo-updates 4] [--chunk 20]

For each N, side by side in this one process and interleaved over repeats (N=1 loop,
N=1 sweep, N=4 loop, ...):

- loop: the configurations one after another through ``jax.jit(irl.step)`` (what N
  calls of ``python -m jaxirl.train`` would compile and run, without their I/O);
- sweep: the same configurations stacked into one pytree and run through
  ``jax.jit(jax.vmap(irl.step))`` by ``jaxirl.sweep.run_stacked`` (the code path of
  ``python -m jaxirl.sweep``), plus, where N > ``--chunk``, the chunked sweep (equal
  chunks of ``--chunk`` configurations: one compiled shape, bounded memory).

Each measurement builds its step afresh after ``jax.clear_caches()``, so compile time
counts (it is also shown alone), and each path compiles exactly once: it calls a single
``Compiled`` object, which refuses arguments of any other shape. The
configurations cycle through width method x K in {2, 3} x seed, K padded to 3.
Memory: XLA's own account of one compiled call (arguments + outputs + temporaries,
``Compiled.memory_analysis()``), i.e. the peak the step needs, and the process's peak
RSS at the end. Medians over repeats; ratio = loop / sweep wall (above 1: the sweep is
faster). The IRL budget per configuration is small (``--epochs`` x ``--ppo-updates``):
the benchmark measures the machinery's scaling, not the learning.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import statistics
import sys
import time

sys.path[0] = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jaxirl import demos, sweep, train, widths  # noqa: E402

K_VALUES = (2, 3)


def configurations(n: int) -> list[tuple[str, int, int]]:
    grid = [(m, k) for m in widths.WIDTH_METHODS for k in K_VALUES]
    return [(*grid[i % len(grid)], i // len(grid)) for i in range(n)]


def initial_states(machine, rc, expert, confs):
    out = []
    for method, k, seed in confs:
        params = widths.init_rbf(expert, k, method, seed, k_max=max(K_VALUES))
        hp = train.run_hparams(rc, method == "learned")
        out.append(machine.init(jax.random.key(seed), params, hp))
    return out


def _mib(compiled) -> float | None:
    try:
        m = compiled.memory_analysis()
        b = (m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes
             - m.alias_size_in_bytes)
        return b / 2**20
    except Exception:  # not every backend reports it
        return None


def time_loop(rc, expert, confs) -> dict:
    jax.clear_caches()
    machine, _, _ = train.make_machine(rc)
    states = initial_states(machine, rc, expert, confs)
    x = jnp.asarray(expert)
    t0 = time.perf_counter()
    compiled = jax.jit(machine.step).lower(states[0], x).compile()
    t_compile = time.perf_counter() - t0
    t1 = time.perf_counter()
    for s in states:
        for _ in range(rc.epochs):
            s, m = compiled(s, x)
        jax.block_until_ready(m)
    return dict(wall=time.perf_counter() - t0, compile=t_compile,
                run=time.perf_counter() - t1, mib=_mib(compiled), compiles=1)


def time_sweep(rc, expert, confs, chunk: int | None) -> dict:
    jax.clear_caches()
    machine, _, _ = train.make_machine(rc)
    stacked = sweep._stack(initial_states(machine, rc, expert, confs))
    n = len(confs)
    size = chunk if chunk and chunk < n else n
    vstep = jax.jit(jax.vmap(machine.step, (0, None)))
    first = jax.tree.map(lambda a: a[:size], stacked)
    t0 = time.perf_counter()
    compiled = vstep.lower(first, jnp.asarray(expert)).compile()
    t_compile = time.perf_counter() - t0
    t1 = time.perf_counter()
    final, metrics = sweep.run_stacked(compiled, stacked, expert, rc.epochs, size)
    jax.block_until_ready(final)
    assert metrics["gap"].shape[:2] == (rc.epochs, n)
    return dict(wall=time.perf_counter() - t0, compile=t_compile,
                run=time.perf_counter() - t1, mib=_mib(compiled), compiles=1)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="CartPole-v1")
    p.add_argument("--ns", default="1,4,20,60")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--epochs", type=int, default=2)
    p.add_argument("--ppo-updates", type=int, default=4)
    p.add_argument("--chunk", type=int, default=20)
    args = p.parse_args(argv)
    rc = train.RunConfig(env=args.env, epochs=args.epochs, ppo_updates=args.ppo_updates,
                         out="unused").resolved()
    expert = demos.expert_states(train.load_or_make_demos(rc)).astype(np.float32)
    ns = [int(n) for n in args.ns.split(",")]
    kinds = ["loop", "sweep"] + (["sweep-chunked"] if any(n > args.chunk for n in ns) else [])
    res: dict[tuple[int, str], list[dict]] = {}
    for _ in range(args.repeats):
        for n in ns:
            confs = configurations(n)
            for kind in kinds:
                if kind == "sweep-chunked" and n <= args.chunk:
                    continue
                if kind == "loop":
                    r = time_loop(rc, expert, confs)
                else:
                    r = time_sweep(rc, expert, confs, args.chunk if kind != "sweep" else None)
                res.setdefault((n, kind), []).append(r)
                print(f"  N={n:<3} {kind:<14} {r['wall']:7.2f} s", file=sys.stderr, flush=True)

    med = {k: {f: statistics.median(r[f] for r in v) for f in ("wall", "compile", "run")}
           | {"mib": v[0]["mib"], "compiles": v[0]["compiles"]} for k, v in res.items()}
    dev = jax.devices()[0]
    print(f"\n{args.env}, {args.epochs} IRL epochs x {args.ppo_updates} PPO updates per "
          f"configuration; {len(jax.devices())} x {dev.platform} ({dev.device_kind}), "
          f"{os.cpu_count()} cores, {platform.processor() or platform.machine()}; medians of "
          f"{args.repeats} interleaved repeats\n")
    print("| N | path | compiles | compile s | run s | wall s | loop / this | "
          "per config s | XLA peak MiB |")
    print("|---|---|---|---|---|---|---|---|---|")
    for n in ns:
        loop = med[(n, "loop")]["wall"]
        for kind in kinds:
            m = med.get((n, kind))
            if m is None:
                continue
            label = kind if kind != "sweep-chunked" else f"sweep, chunks of {args.chunk}"
            mib = "—" if m["mib"] is None else f"{m['mib']:.0f}"
            print(f"| {n} | {label} | {m['compiles']} | {m['compile']:.2f} | {m['run']:.2f} | "
                  f"{m['wall']:.2f} | {loop / m['wall']:.2f}x | {m['wall'] / n:.3f} | {mib} |")
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\nprocess peak RSS {rss:.0f} MiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
