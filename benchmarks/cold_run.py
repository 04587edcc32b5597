"""A cold default run, old code against new: wall time and programs compiled.

    python benchmarks/cold_run.py --old <git ref> [--repeats 3] [--args "..."]
                                  [--json cold_run.json]

Each repeat runs ``python -m jaxirl.train --quiet`` (the default CartPole-v1 run) with
an empty persistent compilation cache (a new ``$JAXIRL_CACHE``: a first run on a new
machine) once with the code of ``--old`` (``git archive`` of that ref into a temporary
folder) and once with this checkout, in fresh processes, alternating which goes
first. The expert and its demonstrations come from one shared cache (``--cache-dir``),
made before timing, so both runs do the same work. A run's compiled programs are
counted from JAX's own compile log (``JAX_LOG_COMPILES=1``: one "Finished XLA
compilation" line a program; a program the run compiled already and finds in its
cache is not counted). Prints the
medians and the ratios new / old, and whether each repeat's two runs wrote the same
``metrics.jsonl``, ``reward.msgpack`` and returns (``table_row.json`` without its
timings); ``--json`` writes every repeat's figures with the config, command, commits,
versions, device and date. The targets: at most half the
programs and at most 0.75x the wall time of the old code.
"""

from __future__ import annotations

import argparse
import json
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

COMPILED = "Finished XLA compilation of "
SAME_FILES = ("metrics.jsonl", "reward.msgpack", "bandit.json")


def _same(a: str, b: str) -> bool:
    """Whether two run directories hold the same numbers (every file but timings)."""
    for name in SAME_FILES:
        with open(os.path.join(a, name), "rb") as fa:
            with open(os.path.join(b, name), "rb") as fb:
                if fa.read() != fb.read():
                    return False
    rows = []
    for d in (a, b):
        with open(os.path.join(d, "table_row.json")) as f:
            row = json.load(f)
        rows.append({k: row.get(k) for k in ("returns", "normalised", "corr_expert",
                                             "corr_grid", "epic", "final_gap", "k")})
    return rows[0] == rows[1]


def _commit(ref: str) -> str:
    return subprocess.run(["git", "rev-parse", ref], cwd=ROOT, check=True,
                          capture_output=True, text=True).stdout.strip()


def _export(ref: str, dest: str) -> None:
    """The tree of ``ref`` in ``dest`` (``git archive``)."""
    archive = subprocess.run(["git", "archive", ref], cwd=ROOT, check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "xf", "-", "-C", dest], input=archive, check=True)


def _run(src: str, args: list[str], experts: str, out: str) -> dict:
    """One cold run of the code in ``src``: wall seconds and programs compiled."""
    cache = out + "-cache"  # empty: nothing compiled yet
    env = dict(os.environ, JAX_LOG_COMPILES="1", PYTHONPATH=src, JAXIRL_CACHE=cache)
    cmd = [sys.executable, "-m", "jaxirl.train", "--quiet", "--cache-dir", experts,
           "--out", out, *args]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=src, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"error: {' '.join(cmd)} in {src} failed:\n"
                         f"{proc.stderr[-2000:]}")
    return {"wall_s": round(wall, 2), "programs": proc.stderr.count(COMPILED)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--old", required=True, help="git ref of the code to compare with")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--args", default="", help="extra jaxirl.train arguments")
    p.add_argument("--json", help="write the figures here")
    a = p.parse_args(argv)
    args = shlex.split(a.args)
    experts = envs.cache_root()
    load_data(RunConfig(cache_dir=experts, **_env(args)).resolved())  # before timing
    runs: dict[str, list[dict]] = {"old": [], "new": []}
    with tempfile.TemporaryDirectory() as tmp:
        old_src = os.path.join(tmp, "old")
        os.makedirs(old_src)
        _export(a.old, old_src)
        srcs = {"old": old_src, "new": ROOT}
        same = []
        for r in range(a.repeats):
            order = ("old", "new") if r % 2 == 0 else ("new", "old")
            for kind in order:
                res = _run(srcs[kind], args, experts, os.path.join(tmp, f"{kind}{r}"))
                runs[kind].append(res)
                print(f"repeat {r} {kind}: {res['wall_s']:.1f} s, {res['programs']} "
                      "programs", file=sys.stderr)
            same.append(_same(*(os.path.join(tmp, f"{k}{r}") for k in ("old", "new"))))
    med = {k: {m: statistics.median(x[m] for x in v) for m in ("wall_s", "programs")}
           for k, v in runs.items()}
    ratio = {m: med["new"][m] / med["old"][m] for m in ("wall_s", "programs")}
    print(f"`python -m jaxirl.train {a.args}` with an empty compilation cache, median "
          f"of {a.repeats} interleaved repeats\n")
    print("| code | wall s | programs compiled |")
    print("|---|---|---|")
    for k in ("old", "new"):
        print(f"| {k} | {med[k]['wall_s']:.1f} | {med[k]['programs']:.0f} |")
    print(f"| new / old | {ratio['wall_s']:.2f}x | {ratio['programs']:.2f}x |")
    print("\nthe same numbers (metrics.jsonl, reward.msgpack, returns) in every "
          f"repeat: {all(same)}")
    if a.json:
        write_json(a.json, {
            "benchmark": "cold_run", "args": args, "repeats": a.repeats,
            "old": {"ref": a.old, "commit": _commit(a.old), "runs": runs["old"]},
            "new": {"commit": _commit("HEAD"), "runs": runs["new"]},
            "median": med, "ratio": ratio, "same_numbers": same,
            **provenance("benchmarks/cold_run.py", argv)})
    return 0


def _env(args: list[str]) -> dict:
    """``{"env": ...}`` where ``args`` name one."""
    return {"env": args[args.index("--env") + 1]} if "--env" in args else {}


if __name__ == "__main__":
    sys.exit(main())
