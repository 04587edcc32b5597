"""Sweep benchmark: N configurations in one vmapped IRL step against N runs in a loop.

    python benchmarks/sweep.py [--env CartPole-v1] [--ns 1,4,20,60] [--repeats 3]
                               [--epochs 2] [--ppo-updates 4] [--chunk 20]
                               [--json FILE]

For each N, side by side in this one process and interleaved over repeats (N=1 loop,
N=1 sweep, N=4 loop, ...), the same configurations (width method x K in {2, 3} x seed)
trained for ``--epochs`` IRL epochs by:

- loop: one after another through one ``jax.jit(irl.step)``, each with its own K, as
  ``jaxirl.train`` runs them (the reference). It compiles once per distinct K: the
  step's shapes depend on K. (Separate ``python -m jaxirl.train`` processes would
  compile once per configuration; this loop is the cheaper, in-process one.)
- loop, K padded: the same loop with every K padded to the largest (the sweep's trick),
  so it compiles once: the best a loop can do.
- sweep: the configurations stacked into one pytree and run by
  ``jaxirl.pipeline.run_epochs`` (the code path of ``python -m jaxirl.sweep``): one
  ``jax.jit(jax.vmap(irl.step))``, or for N = 1 the unbatched step; plus, where
  N > ``--chunk``, the chunked sweep (equal chunks: one compiled shape, bounded memory).

Each measurement starts from ``jax.clear_caches()``, so compilation counts in the wall
time. Compilation is also shown alone, as JAX reports it (``jax.monitoring``: tracing
the step, lowering and XLA's compile of every program the path compiled), with the
number of compiled IRL-step programs; "run s" is the rest of the wall. Memory: XLA's own account of one compiled step (arguments +
outputs + temporaries, ``Compiled.memory_analysis()``), i.e. the peak one call needs,
and the process's peak RSS at the end. Medians over repeats; "loop / this" = loop wall
over this path's wall (above 1: faster than the loop). The IRL budget per configuration
is small (``--epochs`` x ``--ppo-updates``): the benchmark measures the machinery's
scaling, not the learning. ``--json FILE`` also writes every repeat's figures with the
command, commit, versions, device and date.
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
# Compile times are part of what is measured: no persistent compilation cache.
os.environ.setdefault("JAXIRL_COMPILE_CACHE", "0")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from benchmarks.provenance import provenance, write_json
from jaxirl import pipeline, widths  # noqa: E402
from jaxirl.families import RBF  # noqa: E402
from jaxirl.run_config import RunConfig  # noqa: E402
from jaxirl.seeds import run_keys  # noqa: E402

K_VALUES = (2, 3)
_EVENTS: list[tuple[str, float, str]] = []
_COMPILE_EVENTS = (
    "/jax/core/compile/jaxpr_trace_duration",
    "/jax/core/compile/jaxpr_to_mlir_module_duration",
    "/jax/core/compile/backend_compile_duration",
)


def _listen(event, duration, **kw):
    name = str(kw.get("fun_name", ""))
    # Tracing: only the step's own (a nested jit's trace happens inside it).
    if event in _COMPILE_EVENTS[1:] or (event == _COMPILE_EVENTS[0] and "step" in name):
        _EVENTS.append((event, duration, name))


jax.monitoring.register_event_duration_secs_listener(_listen)


def configurations(n: int) -> list[tuple[str, int, int]]:
    grid = [(m, k) for m in widths.WIDTH_METHODS for k in K_VALUES]
    return [(*grid[i % len(grid)], i // len(grid)) for i in range(n)]


def initial_states(machine, rc, expert, confs, pad: bool):
    out = []
    for method, k, seed in confs:
        params = widths.init_rbf(expert, k, method, seed, covariance=True,
                                 k_max=max(K_VALUES) if pad else None)
        hp = pipeline.run_hparams(rc, method == "learned")
        out.append(machine.init(run_keys(seed).irl, params, hp))
    return out


def _mib(fn, *args) -> float | None:
    try:
        m = fn.lower(*args).compile().memory_analysis()
        b = (m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes
             - m.alias_size_in_bytes)
        return b / 2**20
    except Exception:  # not every backend reports it
        return None


def _fresh_machine(rc):
    jax.clear_caches()
    pipeline.machine._machine.cache_clear()
    pipeline.chunk_step.cache_clear()
    return pipeline.make_machine(rc, RBF).irl


def _measure(run, memory) -> dict:
    """Wall, compile time and compiled IRL-step programs of ``run()``; then, untimed,
    ``memory()`` (the step's XLA memory, or None to skip)."""
    _EVENTS.clear()
    t0 = time.perf_counter()
    run()
    wall = time.perf_counter() - t0
    compile_s = sum(d for _, d, _ in _EVENTS)
    compiles = sum(1 for e, _, name in _EVENTS
                   if e.endswith("backend_compile_duration") and "step" in name)
    return dict(wall=wall, compile=compile_s, run=wall - compile_s, compiles=compiles,
                mib=memory() if memory else None)


def time_loop(rc, expert, confs, pad: bool, memory: bool) -> dict:
    machine = _fresh_machine(rc)
    states = initial_states(machine, rc, expert, confs, pad)
    x = jnp.asarray(expert)
    step = jax.jit(machine.step)

    def run():
        for s in states:
            for _ in range(rc.epochs):
                s, m = step(s, x)
            jax.block_until_ready(m)

    return _measure(run, memory and (lambda: _mib(step, states[-1], x)))


def time_sweep(rc, expert, confs, chunk: int | None, memory: bool) -> dict:
    machine = _fresh_machine(rc)
    stacked = pipeline.stack(initial_states(machine, rc, expert, confs, pad=True))
    n = len(confs)
    size = chunk if chunk and chunk < n else n

    def run():
        final, metrics = pipeline.run_epochs(machine.step, stacked, expert, rc.epochs,
                                             size)
        jax.block_until_ready(final)
        assert metrics["gap"].shape[:2] == (rc.epochs, n)

    def mem():
        first = jax.tree.map(lambda a: a[:size], stacked)
        return _mib(pipeline.chunk_step(machine.step, size), first, jnp.asarray(expert))

    return _measure(run, memory and mem)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="CartPole-v1")
    p.add_argument("--ns", default="1,4,20,60")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--epochs", type=int, default=2)
    p.add_argument("--ppo-updates", type=int, default=4)
    p.add_argument("--chunk", type=int, default=20)
    p.add_argument("--json", help="also write every repeat's figures here")
    args = p.parse_args(argv)
    rc = RunConfig(env=args.env, epochs=args.epochs, ppo_updates=args.ppo_updates,
                   out="unused").resolved()
    expert = pipeline.load_data(rc).expert_obs
    ns = [int(n) for n in args.ns.split(",")]
    kinds = ["loop", "loop-padded", "sweep"] + (
        ["sweep-chunked"] if any(n > args.chunk for n in ns) else [])
    res: dict[tuple[int, str], list[dict]] = {}
    for rep in range(args.repeats):
        for n in ns:
            confs = configurations(n)
            for kind in kinds:
                if kind == "sweep-chunked" and n <= args.chunk:
                    continue
                memory = rep == 0
                if kind.startswith("loop"):
                    r = time_loop(rc, expert, confs, kind == "loop-padded", memory)
                else:
                    r = time_sweep(rc, expert, confs,
                                   args.chunk if kind != "sweep" else None, memory)
                res.setdefault((n, kind), []).append(r)
                print(f"  N={n:<3} {kind:<14} {r['wall']:7.2f} s", file=sys.stderr, flush=True)

    med = {k: {f: statistics.median(r[f] for r in v) for f in ("wall", "compile", "run")}
           | {"mib": v[0]["mib"], "compiles": v[0]["compiles"]} for k, v in res.items()}
    labels = {"loop": "loop (as jaxirl.train)", "loop-padded": "loop, K padded",
              "sweep": "sweep", "sweep-chunked": f"sweep, chunks of {args.chunk}"}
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
            label = labels[kind]
            mib = "—" if m["mib"] is None else f"{m['mib']:.0f}"
            print(f"| {n} | {label} | {m['compiles']} | {m['compile']:.2f} | {m['run']:.2f} | "
                  f"{m['wall']:.2f} | {loop / m['wall']:.2f}x | {m['wall'] / n:.3f} | {mib} |")
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\nprocess peak RSS {rss:.0f} MiB")
    if args.json:
        write_json(args.json, {
            "benchmark": "sweep", "env": args.env, "epochs": args.epochs,
            "ppo_updates": args.ppo_updates, "chunk": args.chunk,
            "repeats": args.repeats, "labels": labels,
            # every repeat: wall, compile and run s, compiled step programs, XLA MiB
            # (measured on the first repeat only)
            "results": [{"n": n, "path": kind, "repeats": v}
                        for (n, kind), v in res.items()],
            "peak_rss_mib": rss, **provenance("benchmarks/sweep.py", argv)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
