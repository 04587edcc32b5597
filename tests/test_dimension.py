"""A small run of benchmarks/dimension.py: the relevance geometry on a reach task with
distractors, end to end through the CLI, and its results file."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.mark.slow
def test_the_default_learns_a_reward_among_distractors(tmp_path) -> None:
    """reach/d12-r2 (2 relevant coordinates of 12), the default geometry: a fresh
    policy on the learned reward earns at least 0.85 of the way from random to the
    expert, far above the constant control; the results file holds the per-seed
    figure (an epoch's cost is the benchmark's to time, ``--cost-dims``, not a
    test's)."""
    out = tmp_path / "dim.json"
    subprocess.run(
        [sys.executable, "benchmarks/dimension.py", "--dims", "12", "--relevant", "2",
         "--methods", "rbf", "--seeds", "0", "--eval-episodes", "20",
         "--out", str(tmp_path / "runs"), "--json", str(out), "--cost-dims", ""],
        cwd=ROOT, check=True, env=dict(os.environ, JAXIRL_CACHE=str(tmp_path / "cache")),
    )
    rec = json.loads(out.read_text())
    (row,) = rec["results"]
    assert row["env"] == "reach/d12-r2" and row["per_seed"] == [row["worst"]]
    assert row["worst"] >= 0.85
    assert row["bias_control"] < 0.5
    assert rec["epoch_cost_s"] == {} and rec["commit"] and rec["command"]


def test_the_variants_name_reach_and_goal_tasks(tmp_path, capsys) -> None:
    saved = list(sys.path)
    sys.path.insert(0, ROOT)
    try:
        from benchmarks import dimension  # it sets sys.path[0] itself, as a script
    finally:
        sys.path[:] = saved
    assert dimension.env_name(8, "all") == "reach/d8"
    assert dimension.env_name(8, "2") == "reach/d8-r2"
    assert dimension.env_name(4, "goal") == "goal/d4"
    assert dimension.env_name(4, "goal-rel-cost") == "goal/d4-rel-cost"
    assert dimension.applies(4, "goal") and not dimension.applies(2, "2")
    assert dimension.main(["--relevant", "goal-abs", "--out", str(tmp_path / "runs")]) == 2
    assert capsys.readouterr().err.startswith("error: unknown variants goal-abs")
    assert not (tmp_path / "runs").exists()
