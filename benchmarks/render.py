"""The docs' tables, rendered from the benchmarks' results files.

    python benchmarks/render.py [--check] [--results benchmarks/results]
        [--readme README.md] [--docs docs]

Reads every ``*.json`` under ``--results`` (each names its ``benchmark``: the script
that wrote it with ``--json``) and writes

- ``docs/results.md``: what the learned rewards are worth: the headline table
  (``results``: normalised returns, environment x policy, IQM over seeds with the
  fresh policy's interval, worst seed and permutation test against the best control
  or reference), EPIC beside its scale, every policy's return, the reward's agreement
  and the
  wall time, and where their files are there the robustness, methods, controllers and
  dimension tables (with the figure ``<name>.png`` beside a ``dimension`` file);
- ``docs/benchmarks.md``: what they cost: a cold run, the compilation cache, sweeps,
  environment steps, PPO, brax's backends, the imitation library's reference;
- the README's headline table, ``results.json``'s: the lines between
  ``<!-- results:start -->`` and ``<!-- results:end -->`` (nothing else of the README
  changes).

Every figure is computed here from the per-seed (or per-repeat) figures in the files,
never copied from a summary beside them, so a table cannot disagree with its data;
each table names its file, the command, the commit and the date that made it. Means
and standard deviations are over seeds (the population std, as numpy's ``std``);
normalised returns and correlations have 3 decimals, returns 1. A benchmark without a
file has no section. ``--check`` writes nothing and exits 1, naming the files, where
what is on disk differs from what it would write (CI runs it). The standard library
and ``jaxirl.stats`` (numpy, scipy: the IQM, its bootstrap interval and the
permutation test, seeded, so a page renders the same on every machine).
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import sys
import tempfile
from collections.abc import Callable

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)  # noqa: E402  (jaxirl from this checkout)

from benchmarks.render_common import (  # noqa: E402
    END, GENERATED, HEADLINE, START, RenderError, Source,
)
from benchmarks.render_costs import (  # noqa: E402
    brax_backends_page, cold_run_page, compile_cache_page, envs_page, imitation_page,
    ppo_page, sweep_page,
)
from benchmarks.render_results import (  # noqa: E402
    controllers_page, dimension_page, headline, heldout_page, methods_page,
    results_page, robustness_page, user_task_page,
)
from jaxirl import stats  # noqa: E402,F401  (the bootstrap the pages use, for tests)


# ----------------------------------------------------------------- the pages
Renderer = Callable[[Source, str], str]
# benchmark -> (its page, its renderer); a page's sections come in this order
RENDERERS: dict[str, tuple[str, Renderer]] = {
    "results": ("results", results_page),
    "heldout": ("results", heldout_page),
    "user_task": ("results", user_task_page),
    "robustness": ("results", robustness_page),
    "methods": ("results", methods_page),
    "controllers": ("results", controllers_page),
    "dimension": ("results", dimension_page),
    "cold_run": ("benchmarks", cold_run_page),
    "compile_cache": ("benchmarks", compile_cache_page),
    "sweep": ("benchmarks", sweep_page),
    "envs": ("benchmarks", envs_page),
    "ppo": ("benchmarks", ppo_page),
    "brax_backends": ("benchmarks", brax_backends_page),
    "imitation_reference": ("benchmarks", imitation_page),
}
PAGES = {
    "results": ("Results",
                "What the learned rewards are worth, from `benchmarks/results/`."),
    "benchmarks": ("Benchmarks", "What the toolkit costs, from `benchmarks/results/`."),
}


def load(results_dir: str) -> list[Source]:
    """Every results file under ``results_dir``, sorted by name."""
    out = []
    for path in sorted(glob.glob(os.path.join(results_dir, "*.json"))):
        try:
            with open(path, encoding="utf-8") as f:
                rec = json.load(f)
        except (OSError, ValueError) as e:
            raise RenderError(f"{path}: not a results file ({e})") from e
        bench = rec.get("benchmark") if isinstance(rec, dict) else None
        if bench not in RENDERERS:
            raise RenderError(f"{path}: benchmark {bench!r} has no renderer; known: "
                              f"{', '.join(RENDERERS)}")
        out.append(Source(path, rec))
    return out


def _section(src: Source, page_dir: str) -> str:
    try:
        return RENDERERS[src.rec["benchmark"]][1](src, page_dir)
    except (KeyError, TypeError, ValueError, ZeroDivisionError, StopIteration) as e:
        raise RenderError(f"{src.path}: cannot render it ({type(e).__name__}: {e}); "
                          "is it the shape its benchmark writes?") from e


def page(name: str, sources: list[Source], page_dir: str) -> str:
    title, intro = PAGES[name]
    order = [b for b, (p, _) in RENDERERS.items() if p == name]
    mine = sorted((s for s in sources if RENDERERS[s.rec["benchmark"]][0] == name),
                  key=lambda s: (order.index(s.rec["benchmark"]),
                                 os.path.basename(s.path) != HEADLINE, s.path))
    counts = {b: sum(s.rec["benchmark"] == b for s in mine) for b in order}
    sections = []
    for s in mine:
        text = _section(s, page_dir)
        if counts[s.rec["benchmark"]] > 1:  # several files: headings name theirs
            text = "".join(
                f"{line.rstrip()} (`{os.path.basename(s.path)}`)\n"
                if line.startswith("## ") else line
                for line in text.splitlines(keepends=True))
        sections.append(text)
    return (GENERATED + f"\n# {title}\n\n{intro}\n\n"
            + ("\n".join(sections) or "No results files yet.\n"))


def readme_block(sources: list[Source], readme_dir: str) -> str:
    """What stands between the README's markers: the headline table of
    ``results.json`` (the README holds one; other ``results`` files go to the docs)."""
    heads = [s for s in sources if s.rec["benchmark"] == "results"
             and os.path.basename(s.path) == HEADLINE]
    if not heads:
        return (f"\nNo `{HEADLINE}` in `benchmarks/results/` yet: `python "
                f"benchmarks/results.py --json benchmarks/results/{HEADLINE}`, then "
                "`python benchmarks/render.py`.\n\n")
    (s,) = heads
    try:
        return "\n" + headline(s) + "\n" + s.note(readme_dir) + "\n"
    except (KeyError, TypeError, ValueError) as e:
        raise RenderError(f"{s.path}: cannot render it ({e})") from e


def splice(text: str, block: str, path: str) -> str:
    """``text`` with the lines between its one start and one end marker replaced by
    ``block``."""
    lines = text.splitlines(keepends=True)
    starts = [i for i, line in enumerate(lines) if line.strip() == START]
    ends = [i for i, line in enumerate(lines) if line.strip() == END]
    if len(starts) != 1 or len(ends) != 1 or ends[0] < starts[0]:
        raise RenderError(f"{path}: needs one line {START} and, after it, one line "
                          f"{END} (found {len(starts)} and {len(ends)})")
    return "".join(lines[: starts[0] + 1]) + block + "".join(lines[ends[0]:])


def render(results_dir: str, readme: str, docs_dir: str) -> dict[str, str]:
    """``{path: text}`` of every file this script writes."""
    sources = load(results_dir)
    try:
        with open(readme, encoding="utf-8") as f:
            text = f.read()
    except OSError as e:
        raise RenderError(f"{readme}: cannot read it ({e})") from e
    readme_dir = os.path.dirname(os.path.abspath(readme))
    docs_dir = os.path.abspath(docs_dir)
    return {
        os.path.join(docs_dir, "results.md"): page("results", sources, docs_dir),
        os.path.join(docs_dir, "benchmarks.md"): page("benchmarks", sources, docs_dir),
        readme: splice(text, readme_block(sources, readme_dir), readme),
    }


def _read(path: str) -> str | None:
    try:
        with open(path, encoding="utf-8") as f:
            return f.read()
    except FileNotFoundError:
        return None


def _write(path: str, text: str) -> None:
    """``text`` to ``path``: a temporary file beside it, then renamed."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=os.path.basename(path) + ".",
                               suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def _shown(path: str) -> str:
    rel = os.path.relpath(path)
    return path if rel.startswith("..") else rel


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true",
                   help="write nothing; exit 1 if any output differs from the disk")
    p.add_argument("--results", default=os.path.join(ROOT, "benchmarks", "results"))
    p.add_argument("--readme", default=os.path.join(ROOT, "README.md"))
    p.add_argument("--docs", default=os.path.join(ROOT, "docs"))
    a = p.parse_args(argv)
    try:
        outputs = render(a.results, a.readme, a.docs)
    except RenderError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    stale = [path for path, text in outputs.items() if _read(path) != text]
    if a.check:
        if stale:
            print(f"error: {', '.join(map(_shown, stale))} out of date with "
                  f"{_shown(a.results)}: run python benchmarks/render.py",
                  file=sys.stderr)
            return 1
        return 0
    for path in stale:
        _write(path, outputs[path])
        print(f"wrote {_shown(path)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
