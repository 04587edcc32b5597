"""The persistent compilation cache: the default ``python -m jaxirl.train`` three ways.

    python benchmarks/compile_cache.py [--repeats 2] [--args "..."] [--json FILE]

Each repeat runs, one after another in fresh processes: the command with the cache off
(``JAXIRL_COMPILE_CACHE=0``), with a cold cache (an empty folder) and with that same
cache warm (the run again). The expert and its demonstrations come from the usual
cache (made once, before timing), so only compilation differs. Prints the median wall
of each and the ratios against the cache-off run; the target is warm <= 0.7x cold.
``--json FILE`` also writes every repeat's wall time with the command, commit,
versions, device and date.
"""

from __future__ import annotations

import argparse
import os
import shlex
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[0] = ROOT

import envs  # noqa: E402
from benchmarks.provenance import provenance, write_json
from jaxirl.pipeline import load_data  # noqa: E402
from jaxirl.run_config import RunConfig  # noqa: E402


def _run(args: list[str], cache: str | None, experts: str, out: str) -> float:
    env = dict(os.environ)
    if cache is None:
        env["JAXIRL_COMPILE_CACHE"] = "0"
    else:
        env["JAXIRL_CACHE"] = cache
    cmd = [sys.executable, "-m", "jaxirl.train", "--quiet", "--cache-dir", experts,
           "--out", out, *args]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, cwd=ROOT, env=env, capture_output=True)
    return time.perf_counter() - t0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--args", default="", help="extra jaxirl.train arguments")
    p.add_argument("--json", help="also write every repeat's wall time here")
    a = p.parse_args(argv)
    args = shlex.split(a.args)
    experts = envs.cache_root()
    load_data(RunConfig(cache_dir=experts).resolved())  # the expert, before timing
    walls: dict[str, list[float]] = {"off": [], "cold": [], "warm": []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(a.repeats):
            cache = os.path.join(tmp, f"cache{r}")
            for kind, c in (("off", None), ("cold", cache), ("warm", cache)):
                out = os.path.join(tmp, f"{kind}{r}")
                walls[kind].append(_run(args, c, experts, out))
                print(f"repeat {r} {kind}: {walls[kind][-1]:.1f} s", file=sys.stderr)
    med = {k: statistics.median(v) for k, v in walls.items()}
    print(f"`python -m jaxirl.train {a.args}` (default CartPole-v1 run, expert cached), "
          f"median of {a.repeats} interleaved repeats\n")
    print("| compilation cache | wall s | / cache off | / cold |")
    print("|---|---|---|---|")
    for k in ("off", "cold", "warm"):
        print(f"| {k} | {med[k]:.1f} | {med[k] / med['off']:.2f}x | "
              f"{med[k] / med['cold']:.2f}x |")
    if a.json:
        write_json(a.json, {"benchmark": "compile_cache", "args": args,
                            "repeats": a.repeats, "wall_s": walls,
                            **provenance("benchmarks/compile_cache.py", argv)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
