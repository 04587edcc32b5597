"""Provenance: the source hash, the expert cache's code key, reuse of finished runs,
run directories claimed atomically."""

import dataclasses
import json
import os
import shutil
import subprocess
import sys
import threading

import pytest

from jaxirl import provenance

TINY = ["--epochs", "1", "--ppo-updates", "2", "--eval-episodes", "2", "--quiet",
        "--no-controls", "--no-baseline", "--k", "2"]


def test_the_source_hash_follows_the_files_not_where_they_are(tmp_path):
    root = provenance._ROOT
    for part in provenance.SOURCE:
        shutil.copytree(os.path.join(root, part), tmp_path / part,
                        ignore=shutil.ignore_patterns("__pycache__"))
    here = provenance.code_hash(provenance.SOURCE)
    assert provenance.hash_files(provenance.SOURCE, str(tmp_path)) == here
    with open(tmp_path / "envs" / "spec.py", "a") as f:
        f.write("\n# one more line\n")
    assert provenance.hash_files(provenance.SOURCE, str(tmp_path)) != here
    # a file outside the expert's code leaves the expert's hash alone
    expert = provenance.hash_files(provenance.EXPERT_CODE, str(tmp_path))
    with open(tmp_path / "jaxirl" / "outputs.py", "a") as f:
        f.write("\n# one more line\n")
    assert provenance.hash_files(provenance.EXPERT_CODE, str(tmp_path)) == expert
    assert provenance.hash_files(provenance.SOURCE, str(tmp_path)) != here


def _files_run(fn) -> set[str]:
    """The project's files (relative paths) whose code ran during ``fn()``."""
    seen: set[str] = set()
    root = provenance._ROOT + os.sep

    def profile(frame, event, arg):
        if event == "call":
            name = frame.f_code.co_filename
            if name.startswith(root):
                seen.add(os.path.relpath(name, provenance._ROOT).replace(os.sep, "/"))

    threading.setprofile(profile)
    sys.setprofile(profile)
    try:
        fn()
    finally:
        sys.setprofile(None)
        threading.setprofile(None)
    return seen


def test_the_expert_cache_key_covers_all_the_code_that_makes_an_expert(tmp_path):
    # A PPO expert trained and recorded, and a scripted one: every project file whose
    # code runs is in EXPERT_CODE, so the cache key changes with any of them.
    from envs.cartpole import SPEC
    from jaxirl.experts import make_demos

    spec = dataclasses.replace(SPEC, name="provenance/CartPole", expert_ppo={
        **SPEC.expert_ppo, "num_updates": 2, "num_envs": 4, "num_steps": 8})

    def record():
        make_demos(spec, episodes=2, max_steps=20, out=str(tmp_path / "a.npz"))
        make_demos(spec, episodes=2, max_steps=20, out=str(tmp_path / "b.npz"),
                   demonstrator="scripted")

    ran = _files_run(record)
    assert "jaxirl/ppo/train.py" in ran and "envs/cartpole.py" in ran  # it traced
    covered = provenance._files(provenance.EXPERT_CODE)
    assert {f for f in ran if f.startswith(("jaxirl/", "envs/"))} <= set(covered), (
        sorted(set(ran) - set(covered)))


def test_the_cache_path_changes_with_the_experts_code(tmp_path, monkeypatch):
    from jaxirl import pipeline
    from jaxirl.run_config import RunConfig

    cfg = RunConfig(env="Pendulum-v1", cache_dir=str(tmp_path)).resolved()
    before = pipeline.demos_path(cfg)
    monkeypatch.setattr(pipeline.data, "code_hash", lambda parts: "another-code")
    assert pipeline.demos_path(cfg) != before


def test_a_record_names_the_code_the_packages_and_the_cpu():
    rec = provenance.provenance()
    assert rec["source_hash"] == provenance.source_hash()
    assert len(rec["source_hash"]) == 16
    assert rec["versions"]["jax"] and rec["versions"]["numpy"]
    assert "brax" in rec["versions"] and "python" in rec["versions"]
    assert rec["cpu"]["cores"] >= 1 and rec["cpu"]["model"]
    with open("/proc/cpuinfo") as f:
        flags = f.read()
    if " avx2 " in flags:
        assert rec["cpu"]["vector_isa"] in ("avx2", "avx512f")
    if rec["commit"] is not None:  # a git checkout
        assert len(rec["commit"]) == 40 and isinstance(rec["dirty"], bool)


def test_a_finished_run_of_other_code_is_refused(tmp_path, capsys):
    # results.py reuses a finished run only if the code that made it is this code
    sys.path.insert(0, provenance._ROOT)
    from benchmarks import results

    run = tmp_path / "CartPole-v1-s0"
    run.mkdir()
    row = {"provenance": {"source_hash": "0123456789abcdef"}}
    (run / "table_row.json").write_text(json.dumps(row))
    assert results.main(["--envs", "CartPole-v1", "--seeds", "0",
                         "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ")
    assert "made by other code (source hash 0123456789abcdef" in err[0]
    with pytest.raises(provenance.UserError, match="unrecorded"):
        provenance.check_reusable(str(run), {})
    provenance.check_reusable(str(run), {"provenance": provenance.provenance()})
    resumed = {**provenance.provenance(), "resumed_from": {"source_hash": "x"}}
    with pytest.raises(provenance.UserError, match="source hash x"):
        provenance.check_reusable(str(run), {"provenance": resumed})


def test_an_out_that_cannot_be_created_is_one_line(demo_file, tmp_path, capsys):
    from jaxirl import train

    (tmp_path / "file").write_text("x")
    out = tmp_path / "file" / "run"
    assert train.main(["--env", "CartPole-v1", "--demos", demo_file, "--out", str(out),
                       *TINY]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"error: cannot create the run directory {out}: ")


def test_concurrent_claims_get_one_winner(tmp_path):
    from jaxirl import runs
    from jaxirl.run_config import RunConfig

    out = str(tmp_path / "r")
    results = []
    barrier = threading.Barrier(8)

    def claim():
        barrier.wait()
        results.append(runs._claim(out, RunConfig()))

    threads = [threading.Thread(target=claim) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(results) == [False] * 7 + [True]
    assert os.listdir(out) == ["config.json"]  # and no temporary file left


@pytest.mark.slow
def test_two_default_runs_at_once_with_an_empty_cache_both_finish(tmp_path):
    # Both make the same demonstrations into one empty cache and pick one run
    # directory name each; BC, the method with the fewest programs to compile, is
    # enough for that.
    env = dict(os.environ, JAXIRL_CACHE=str(tmp_path / "cache"))
    cmd = [sys.executable, "-m", "jaxirl.train", "--env", "CartPole-v1",
           "--demonstrator", "scripted", "--expert-episodes", "2", *TINY[:-2],
           "--method", "bc"]  # TINY less --k 2, an option bc does not read
    procs = [subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [e[-2000:] for _, e in outs]
    runs = sorted(os.listdir(tmp_path / "runs"))
    assert runs == ["CartPole-v1-bc-s0", "CartPole-v1-bc-s0-1"]
    said = sorted(o.splitlines()[-1].split()[2] for o, _ in outs)
    assert said == [os.path.join("runs", r) for r in runs]
    for r in runs:  # each finished, with its own record
        assert (tmp_path / "runs" / r / "table_row.json").exists()
        assert json.load(open(tmp_path / "runs" / r / "config.json"))["out"] == \
            os.path.join("runs", r)
