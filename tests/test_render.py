"""benchmarks/render.py: the docs' tables rendered from results files, computed from
their per-seed figures, and ``--check`` failing exactly when the docs and the data
disagree. Small fake results files in a temporary folder; no benchmark runs."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
_spec = importlib.util.spec_from_file_location(
    "render", os.path.join(ROOT, "benchmarks", "render.py"))
render = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(render)

PROV = {"command": "python benchmarks/x.py --json f.json", "commit": "0123456789abcdef",
        "versions": {"python": "3.11.7", "jax": "0.10.2"}, "device": "x86_64, 2 CPUs",
        "date": "2026-12-18"}
README = "# jaxirl\n\nintro\n\n{}\n\nkept as it is\n{}\n\nthe rest\n"


def _seed(seed, fresh, k=3, wall=20.0):
    return {"seed": seed, "k": k,
            "returns": {"expert": 500.0, "irl_policy": 400.0 + seed,
                        "learned_reward_policy": 20.0 + 480.0 * (fresh or 0.0),
                        "random_policy": 20.0},
            "normalised": {"irl_policy": 0.5, "learned_reward_policy": fresh,
                           "bias_control": 0.1, "random_control": 0.2 + 0.1 * seed},
            "corr_expert": 0.5 + 0.1 * seed, "corr_grid": None, "epic": 0.3,
            "wall_s": wall}


def _results():
    return {"benchmark": "results", "cli_args": ["--epochs", "2"], **PROV,
            "rows": {"CartPole-v1": [_seed(0, 0.8), _seed(1, 0.9), _seed(2, 1.0)],
                     "Pendulum-v1": [_seed(0, 1.01), _seed(1, None)]}}


def _write(folder, name, rec):
    folder.mkdir(exist_ok=True)
    (folder / name).write_text(json.dumps(rec))


@pytest.fixture
def site(tmp_path):
    """A results folder, a README with the markers and a docs folder, all fake."""
    _write(tmp_path / "results", "results.json", _results())
    readme = tmp_path / "README.md"
    readme.write_text(README.format(render.START, render.END))
    args = ["--results", str(tmp_path / "results"), "--readme", str(readme),
            "--docs", str(tmp_path / "docs")]
    return tmp_path, args


def test_headline_comes_from_the_per_seed_figures(site) -> None:
    tmp, args = site
    assert render.main(args) == 0
    readme = (tmp / "README.md").read_text()
    # fresh policy, CartPole-v1: seeds 0.8, 0.9, 1.0: IQM (a quarter of 3 seeds trims
    # none) 0.900, its bootstrap interval, worst 0.800; the best reference is the
    # random control (0.2, 0.3, 0.4: IQM 0.300, above the bias control's 0.1), and
    # of the C(6, 3) = 20 splits of the six scores only the observed one puts the
    # three largest first: p = 1/20; the IRL policy's IQM 0.500
    lo, hi = render.stats.stratified_bootstrap_ci([0.8, 0.9, 1.0])
    assert (f"| CartPole-v1 | 3 | 0.900 [{lo:.3f}, {hi:.3f}] (0.800) | "
            "random-weights control 0.300 | 0.050 | 0.500 |") in readme
    # Pendulum-v1: one seed has no normalised score: the other's, no worst, no test
    assert "| Pendulum-v1 | 2 | 1.010 [1.010, 1.010] (—) | — | — |" in readme
    # only the lines between the markers changed
    before, rest = readme.split(render.START + "\n")
    block, after = rest.split(render.END + "\n")
    assert before == "# jaxirl\n\nintro\n\n" and after == "\nthe rest\n"
    assert "kept as it is" not in block
    assert ("Data: [`results.json`](results/results.json), written by "
            "`python benchmarks/x.py --json f.json` at commit `0123456`"
            " on 2026-12-18") in block

    page = (tmp / "docs" / "results.md").read_text()
    assert f"| CartPole-v1 | 3 | 0.900 [{lo:.3f}, {hi:.3f}] (0.800) |" in page
    # returns: IRL policy 400, 401, 402 -> 401.0 ± 0.8; corr (expert) 0.5, 0.6, 0.7
    # -> 0.600 ± 0.082; corr (grid) none -> —; K 3,3,3; wall 20 s each
    assert ("| CartPole-v1 | 0,1,2 | 3,3,3 | 500.0 ± 0.0 | 401.0 ± 0.8 | "
            "452.0 ± 39.2 | 20.0 ± 0.0 | 0.600 ± 0.082 | — | 20 ± 0 |") in page
    assert "(EPIC)" not in page  # no run with EPIC's scale: no EPIC table
    assert "(every run with `--epochs 2`)" in page
    assert "](../results/results.json)" in page  # the data, linked from docs/
    assert "No results files yet." in (tmp / "docs" / "benchmarks.md").read_text()


def test_check_fails_when_a_figure_changes_and_passes_after_rendering(
        site, capsys) -> None:
    tmp, args = site
    assert render.main(args) == 0
    assert render.main([*args, "--check"]) == 0
    rec = _results()
    rec["rows"]["CartPole-v1"][2]["normalised"]["learned_reward_policy"] = 0.7
    _write(tmp / "results", "results.json", rec)
    capsys.readouterr()
    on_disk = {p: p.read_text() for p in (tmp / "README.md", tmp / "docs" / "results.md")}
    assert render.main([*args, "--check"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "README.md" in err and "results.md" in err
    assert "benchmarks.md" not in err  # its text did not change
    assert all(p.read_text() == t for p, t in on_disk.items())  # --check wrote nothing
    assert render.main(args) == 0
    lo, hi = render.stats.stratified_bootstrap_ci([0.8, 0.9, 0.7])
    assert f"0.800 [{lo:.3f}, {hi:.3f}] (0.700)" in (tmp / "README.md").read_text()
    assert render.main([*args, "--check"]) == 0


def test_check_fails_where_an_output_is_missing(site, capsys) -> None:
    tmp, args = site
    assert render.main(args) == 0
    (tmp / "docs" / "benchmarks.md").unlink()
    assert render.main([*args, "--check"]) == 1
    assert "benchmarks.md" in capsys.readouterr().err


def test_the_readme_needs_its_markers(site, capsys) -> None:
    tmp, args = site
    (tmp / "README.md").write_text("# jaxirl\n\nno markers\n")
    assert render.main(args) == 2
    err = capsys.readouterr().err
    assert "README.md" in err and render.START in err
    assert not (tmp / "docs").exists()  # nothing written


def test_only_results_json_is_the_readme_s(site) -> None:
    """Another ``results`` file gets its own sections in the docs, headings naming
    it, and stays out of the README."""
    tmp, args = site
    rec = _results()
    rec["rows"] = {"Acrobot-v1": [_seed(0, 0.25)]}
    _write(tmp / "results", "results-acrobot.json", rec)
    assert render.main(args) == 0
    page = (tmp / "docs" / "results.md").read_text()
    assert "## Normalised returns (`results-acrobot.json`)" in page
    assert "## Returns (`results.json`)" in page
    assert "| Acrobot-v1 | 1 | 0.250 [0.250, 0.250] (0.250) |" in page
    assert "Acrobot-v1" not in (tmp / "README.md").read_text()


def test_an_unknown_benchmark_is_an_error(site, capsys) -> None:
    tmp, args = site
    _write(tmp / "results", "mystery.json", {"benchmark": "mystery", **PROV})
    assert render.main(args) == 2
    assert "mystery.json" in capsys.readouterr().err


def _run(wall, programs):
    return {"wall_s": wall, "programs": programs}


# benchmark file -> (record, a line its section must hold; figures derived by hand)
OTHERS = {
    "cold_run.json": (
        {"benchmark": "cold_run", "args": [], "repeats": 3, "same_numbers": [True] * 3,
         "old": {"ref": "290eb60", "commit": "290eb60" + "0" * 33,
                 "runs": [_run(58.0, 120), _run(60.0, 120), _run(59.0, 120)]},
         "new": {"commit": "abcdef1" + "0" * 33,
                 "runs": [_run(50.0, 38), _run(52.0, 38), _run(51.0, 38)]}},
        # medians 59.0 and 51.0: 51 / 59 = 0.864; 38 / 120 = 0.317
        ["| new / old | 0.86x | 0.32x |  |", "| old (290eb60, `290eb60`) | 59.0 | 120 |"],
        "benchmarks.md"),
    "compile_cache.json": (
        {"benchmark": "compile_cache", "args": [], "repeats": 2,
         "wall_s": {"off": [10.0, 12.0], "cold": [11.0, 13.0], "warm": [6.0, 8.0]}},
        # medians 11, 12, 7: warm / off 0.64, warm / cold 0.58
        ["| warm | 7.0 | 0.64x | 0.58x | 6.0, 8.0 |"], "benchmarks.md"),
    "sweep.json": (
        {"benchmark": "sweep", "env": "CartPole-v1", "epochs": 2, "ppo_updates": 4,
         "chunk": 20, "repeats": 2, "labels": {"loop": "loop", "sweep": "sweep"},
         "results": [
             {"n": 4, "path": "loop", "repeats": [
                 {"wall": 4.0, "compile": 2.0, "run": 2.0, "compiles": 2, "mib": 3.0},
                 {"wall": 6.0, "compile": 2.0, "run": 4.0, "compiles": 2, "mib": None}]},
             {"n": 4, "path": "sweep", "repeats": [
                 {"wall": 1.0, "compile": 0.5, "run": 0.5, "compiles": 1, "mib": 9.0},
                 {"wall": 3.0, "compile": 0.5, "run": 2.5, "compiles": 1, "mib": None}]}],
         "peak_rss_mib": 500.0},
        # loop median 5.0, sweep 2.0: 2.50x; 2.0 / 4 configurations = 0.500 s
        ["| 4 | sweep | 1 | 0.50 | 1.50 | 2.00 | 2.50x | 0.500 | 9 |"], "benchmarks.md"),
    "envs.json": (
        {"benchmark": "envs", "repeats": 3, "gymnax": "1.1.0", "results": [
            {"env": "CartPole-v1", "batch": 64, "steps": 1000,
             "seconds": {"jaxirl": [0.03, 0.02, 0.01], "bare": [0.04, 0.04, 0.04]},
             "compile_s": {"jaxirl": 1.5, "bare": 1.0},
             "gym_steps_per_s": [80e3, 90e3, 100e3], "gym_vec_steps_per_s": None}]},
        # 64 x 1000 steps / 0.02 s = 3.2M; bare 1.6M: 2.00x; gymnasium 90k: 36x
        ["| CartPole-v1 | 64 | 3.20M | 1.50 s | 1.60M | 2.00x | — | — | 90k | 36x | — |"],
        "benchmarks.md"),
    "ppo.json": (
        {"benchmark": "ppo", "window": 5, "eval_episodes": 100, "sb3_steps": 100000,
         "results": [{"env": "CartPole-v1", "target": 500.0, "sb3": [], "runs": [
             {"seed": s, "steps": 100000, "compile": 5.0 + s, "train": 10.0,
              "total": 15.0 + s, "sps": 10000.0, "t_target": None if s else 8.0,
              "eval": 500.0 - 10 * s, "eval_std": 0.0} for s in range(3)]}]},
        # compile 5, 6, 7 -> 6.0; target reached by seed 0 alone; met by seed 0 alone
        [("| CartPole-v1 | 500 | 100,000 | 6.0 | 10.0 | 16.0 | 10,000 | 8.0 (1/3) | "
          "490.0 [500.0, 490.0, 480.0] | 1/3 |")], "benchmarks.md"),
    "brax.json": (
        {"benchmark": "brax_backends", "num_envs": 16, "num_steps": 128, "repeats": 3,
         "seeds": 2, "eval_episodes": 20, "results": [
             {"env": "inverted_pendulum", "default_backend": "positional",
              "ppo_steps": 1000, "backends": [
                  {"backend": "spring", "step_s": [0.1, 0.2, 0.3], "compile_s": 2.0,
                   "train_s": 10.0, "seed_returns": [1000.0, 500.0]},
                  {"backend": "positional", "step_s": [0.4, 0.4, 0.4],
                   "compile_s": 3.0, "train_s": 20.0,
                   "seed_returns": [1000.0, 1000.0]}]}]},
        # 16 x 128 / 0.2 s = 10,240 steps/s, 2.00x positional's; train 0.50x
        [("| brax/inverted_pendulum | spring | 10,240 | 2.00x | 2.0 | 10.0 | 0.50x | "
          "750.0 | 500.0 |")], "benchmarks.md"),
    "imitation.json": (
        {"benchmark": "imitation_reference", "env": "seals/CartPole-v0", "seed": 42,
         "episodes": 100, "results": [
             {"method": "gail", "steps": 200000, "train_s": 300.0,
              "return_stochastic": 400.0, "std_stochastic": 50.0,
              "return_greedy": 260.0, "std_greedy": 10.0, "expert": 500.0,
              "random": 20.0, "imitation": "1.0.1", "torch": "2.5"}]},
        # (260 - 20) / (500 - 20) = 0.5
        ["| gail | 200,000 | 300 | 400.0 ± 50.0 | 260.0 ± 10.0 | 0.500 |"],
        "benchmarks.md"),
    "methods.json": (
        {"benchmark": "methods", "episodes": 100, "results": [
            {"env": "Pendulum-v1", "method": "gail", "seed": s,
             "scored_policy": "irl_policy", "score": -150.0 - 10 * s,
             "expert": -148.0, "random": -1200.0, "normalised": 0.9 + 0.05 * s,
             "wall_s": 100.0 - 50 * s, "epic": None} for s in range(2)]},
        # normalised 0.90, 0.95: 0.925 ± 0.025, IQM 0.925 (the interval spans both
        # seeds), worst 0.900; wall 100 + 50
        [("| Pendulum-v1 | gail | irl_policy | 0,1 | -155.0 ± 5.0 | -148.0 | -1200.0 | "
          "0.925 ± 0.025 | 0.925 [0.900, 0.950] | 0.900 | — | 150 | 100 / 50 |")],
         "results.md"),
    "robustness.json": (
        {"benchmark": "robustness", "cli_args": [], "results": [
            {"env": "CartPole-v1", "source": "few-1", "demonstrator_return": 480.0,
             "clean_expert_return": 500.0,
             "seeds": [_seed(0, 0.5), _seed(1, 1.0)]}]},
        # fresh returns 20 + 480 x (0.5, 1.0) = 260, 500: 380.0 ± 120.0, worst 260
        [("| CartPole-v1 | few-1 | 480.0 | 500.0 | 0,1 | 380.0 ± 120.0 | 260.0 | "
          "0.750 ± 0.250 (0.500) | — | — | — |")], "results.md"),
    "controllers.json": (
        {"benchmark": "controllers", "env": "seals/CartPole-v0", "results": [
            {"controller": "linear", "geometry": "expert", "demonstrator_return": 400.0,
             "fresh_policy_returns": [400.0, 200.0], "share_of_demonstrator": [1, 0.5],
             "worst": 0.5},
            {"controller": "linear", "geometry": "expert", "demonstrator_return": 400.0,
             "fresh_epochs": 10, "fresh_policy_returns": [400.0, 400.0],
             "share_of_demonstrator": [1, 1], "worst": 1}]},
        # a file of before the budget column: the run's own budget
        ["| linear | expert | the run's | 400.0 | 400.0, 200.0 | 0.750 ± 0.250 | 0.500 |",
         "| linear | expert | 10 | 400.0 | 400.0, 400.0 | 1.000 ± 0.000 | 1.000 |"],
        "results.md"),
    "dimension.json": (
        {"benchmark": "dimension", "eval_episodes": 100, "epoch_cost_s": {"16": 0.2,
                                                                          "4": 0.1},
         "results": [{"env": "reach/d4", "d": 4, "relevant": "all", "method": "rbf",
                      "seeds": [0, 1], "mean": 0.0, "worst": 0.0,  # not read
                      "per_seed": [0.9, 0.7], "constant_control": 0.3}]},
        ["| reach/d4 | rbf | 0,1 | 0.800 ± 0.100 | 0.800 [0.700, 0.900] | 0.700 | 0.300 | — "
         "| — |",
         "| 4 | 0.100 |\n| 16 | 0.200 |", "](../results/dimension.png)"], "results.md"),
}


def test_every_benchmark_renders_from_its_own_figures(tmp_path) -> None:
    """Each benchmark's file as its script writes it: its section's figures derived
    from the per-seed or per-repeat ones (the summaries beside them are not read)."""
    for name, (rec, _, _) in OTHERS.items():
        _write(tmp_path / "results", name, {**rec, **PROV})
    (tmp_path / "results" / "dimension.png").write_bytes(b"png")
    readme = tmp_path / "README.md"
    readme.write_text(README.format(render.START, render.END))
    assert render.main(["--results", str(tmp_path / "results"), "--readme", str(readme),
                        "--docs", str(tmp_path / "docs")]) == 0
    for name, (_, lines, page) in OTHERS.items():
        text = (tmp_path / "docs" / page).read_text()
        for line in lines:
            assert line in text, (name, line)
        assert f"[`{name}`](../results/{name})" in text
    # no results.json: the README says how to make it
    assert "benchmarks/results.py --json" in readme.read_text()


def test_results_script_writes_every_seed_of_finished_runs(tmp_path) -> None:
    """``benchmarks/results.py --json`` over runs that are there (nothing trains): the
    table_row.json figures per seed, the options passed through, the provenance; then
    the README's table from it."""
    from jaxirl.provenance import provenance

    made_by = provenance()  # runs of this code: results.py reuses them
    out = tmp_path / "runs"
    for seed, fresh in ((0, 450.0), (1, 500.0)):
        row = {"env": "CartPole-v1", "method": "rbf", "k": 2 + seed,
               "returns": {"expert": {"mean": 500.0, "std": 0.0},
                           "learned_reward_policy": {"mean": fresh, "std": 3.0},
                           "random_policy": {"mean": 20.0, "std": 8.0}},
               "normalised": {"learned_reward_policy": (fresh - 20.0) / 480.0},
               "corr_expert": None, "corr_grid": None, "epic": None,
               "timings_s": {"irl_s": 10.0, "total_s": 30.0 + seed},
               "learnability": {"fresh": [1.0], "true_reward": [2.0],
                                "auc_ratio": 0.5 + 0.25 * seed},
               "provenance": made_by}
        (out / f"CartPole-v1-s{seed}").mkdir(parents=True)
        (out / f"CartPole-v1-s{seed}" / "table_row.json").write_text(json.dumps(row))
    path = tmp_path / "results" / "results.json"
    subprocess.run([sys.executable, "benchmarks/results.py", "--envs", "CartPole-v1",
                    "--seeds", "0,1", "--out", str(out), "--json", str(path),
                    "--epochs", "3"], cwd=ROOT, check=True, capture_output=True)
    rec = json.loads(path.read_text())
    assert rec["benchmark"] == "results" and rec["cli_args"] == ["--epochs", "3"]
    assert rec["commit"] and "--json" in rec["command"] and rec["date"]
    s0, s1 = rec["rows"]["CartPole-v1"]
    assert s0 == {"seed": 0, "k": 2,
                  "returns": {"expert": 500.0, "learned_reward_policy": 450.0,
                              "random_policy": 20.0},
                  "normalised": {"learned_reward_policy": 430.0 / 480.0},
                  "corr_expert": None, "corr_grid": None, "epic": None,
                  "epic_ci": None, "epic_scale": None,
                  "learnability": {"fresh": [1.0], "true_reward": [2.0],
                                   "auc_ratio": 0.5},
                  "wall_s": 30.0, "source_hash": made_by["source_hash"]}
    assert rec["source_hash"] == made_by["source_hash"]
    assert rec["cpu"]["model"] and "numpy" in rec["versions"]
    assert s1["seed"] == 1 and s1["k"] == 3 and s1["wall_s"] == 31.0
    readme = tmp_path / "README.md"
    readme.write_text(README.format(render.START, render.END))
    assert render.main(["--results", str(path.parent), "--readme", str(readme),
                        "--docs", str(tmp_path / "docs")]) == 0
    # (430 / 480, 1): IQM (nothing trimmed of 2) 0.948, worst 0.896; learnability
    # 0.5 and 0.75: IQM 0.625
    lo, hi = render.stats.stratified_bootstrap_ci([430.0 / 480.0, 1.0])
    assert (f"| CartPole-v1 | 2 | 0.948 [{lo:.3f}, {hi:.3f}] (0.896) | — | — | 0.625 |"
            in readme.read_text())


def test_epic_stands_beside_its_scale_with_its_rank_correlation(site) -> None:
    tmp, args = site
    rec = _results()
    for i, r in enumerate(rec["rows"]["CartPole-v1"]):  # EPIC falls as the score rises
        r["epic"] = 0.5 - 0.1 * i
        r["epic_scale"] = {"shaped_true": {"epic": 0.001},
                           "random_control": {"epic": 0.70 + 0.01 * i},
                           "poly_baseline": {"epic": 0.6}}
    for r in rec["rows"]["Pendulum-v1"]:
        r["epic"] = None
    _write(tmp / "results", "results.json", rec)
    assert render.main(args) == 0
    page = (tmp / "docs" / "results.md").read_text()
    lo, hi = render.stats.stratified_bootstrap_ci([0.5, 0.4, 0.3])
    assert (f"| CartPole-v1 | 0.400 [{lo:.3f}, {hi:.3f}] | 0.001 | 0.710 | 0.600 |"
            in page)
    # EPIC 0.5, 0.4, 0.3 against 0.8, 0.9, 1.0 (Pendulum has no EPIC): ranks reversed
    assert "every seed of every environment: -1.000." in page


def test_the_repository_docs_agree_with_its_results(capsys) -> None:
    """``python benchmarks/render.py --check`` on the repository: the committed README
    and docs are what benchmarks/results/ renders to."""
    rc = render.main(["--check"])
    assert rc == 0, capsys.readouterr().err
