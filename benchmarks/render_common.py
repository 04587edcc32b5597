"""The renderer's shared pieces: a results file (``Source``), its provenance note,
the number formats and Markdown tables (``benchmarks/render.py``)."""

from __future__ import annotations

import os
import statistics
import sys
from typing import NamedTuple

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)  # noqa: E402  (jaxirl from this checkout)

START, END = "<!-- results:start -->", "<!-- results:end -->"
HEADLINE = "results.json"  # the README's table: this file's (a ``results`` benchmark)
GENERATED = ("<!-- Written by benchmarks/render.py from benchmarks/results/*.json: "
             "edit those (or the renderer), not this page. -->\n")


class RenderError(Exception):
    """A results file or the README that cannot be rendered; the message names it."""


class Source(NamedTuple):
    """One results file: its path and its record."""

    path: str
    rec: dict

    def note(self, page_dir: str) -> str:
        """The line under a table: the file (linked from ``page_dir``), the command,
        the commit and the date that made it."""
        r = self.rec
        link = os.path.relpath(self.path, page_dir).replace(os.sep, "/")
        commit = f"`{(r.get('commit') or '')[:7] or 'unknown'}`"
        if r.get("source_hash"):  # records that pin the code
            commit += (f" (source `{r['source_hash']}`"
                       + (", uncommitted changes)" if r.get("dirty") else ")"))
        jax = r.get("versions", {}).get("jax")
        cpu = r.get("cpu") or {}
        chip = cpu.get("model") and ", ".join(
            str(x) for x in (cpu["model"], cpu.get("vector_isa"),
                             cpu.get("cores") and f"{cpu['cores']} CPUs") if x)
        where = "; ".join(x for x in (jax and f"jax {jax}", chip or r.get("device"))
                          if x)
        text = (f"Data: [`{os.path.basename(self.path)}`]({link}), written by "
                f"`{r.get('command', '?')}` at commit {commit} on "
                f"{r.get('date', '?')}" + (f" ({where})" if where else "") + ".")
        for e in r.get("earlier", []):  # rows kept from before (``--update``)
            text += (f" The rows it did not make: `{e['command']}` at commit "
                     f"`{e['commit'][:7]}` on {e['date']}.")
        return text + "\n"


# ------------------------------------------------------------------ numbers
def num(x: float | None, nd: int) -> str:
    """``x`` with ``nd`` decimals; "—" for none, and never "-0.000"."""
    if x is None:
        return "—"
    s = f"{x:.{nd}f}"
    return s[1:] if s.startswith("-") and float(s) == 0 else s


def present(xs) -> list[float]:
    return [x for x in xs if x is not None]


def mean_std(xs, nd: int) -> str:
    """Mean ± (population) std of the values that are there."""
    xs = present(xs)
    if not xs:
        return "—"
    return f"{num(statistics.fmean(xs), nd)} ± {num(statistics.pstdev(xs), nd)}"


def worst(xs, nd: int) -> str:
    """The smallest value, where every seed has one ("—" otherwise)."""
    return "—" if not xs or None in xs else num(min(xs), nd)


def median(xs) -> float | None:
    xs = present(xs)
    return statistics.median(xs) if xs else None


def ratio(a: float | None, b: float | None, nd: int = 2) -> str:
    return "—" if a is None or not b else f"{num(a / b, nd)}x"


def rate(x: float | None) -> str:
    """Steps per second: millions (M) from 1e5 up, else thousands (k)."""
    if x is None:
        return "—"
    return f"{x / 1e6:.2f}M" if x >= 1e5 else f"{x / 1e3:.0f}k"


def table(head: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def seed_list(rows: list[dict]) -> str:
    return ",".join(str(r.get("seed", "?")) for r in rows)
