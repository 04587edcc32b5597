"""Sweeps over several processes (``jaxirl.distributed``): the same numbers as one."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from envs.cartpole import state_feedback
from envs.gymnasium_adapter import run_episodes
from jaxirl import demos, distributed, sweep

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# The smallest sweep of tests/test_sweep.py: 2 methods x 2 K x 2 seeds, 2 epochs,
# without the controls (what is compared is how the processes split the work). With
# the absorbing state: a split changes XLA's float32 reductions in their last bits,
# and with held ends (the default) these tiny policies' PPO turns those bits into a
# different fresh return on CartPole-v1 (478.0 against 500.0 over 2 episodes); the
# absorbing state's learned constant leaves the outcome where it is.
SMALL = ["--env", "CartPole-v1", "--k", "2,3", "--width-methods", "cluster,learned",
         "--seeds", "2", "--epochs", "2", "--ppo-updates", "3", "--eval-episodes", "2",
         "--absorbing", "--no-baseline", "--no-controls", "--quiet"]


# ------------------------------------------------------------- user mistakes
@pytest.mark.parametrize("argv, message", [
    (["--coordinator", "h:1", "--num-processes", "2", "--process-id", "2"],
     "--process-id must be in [0, 2)"),
    (["--coordinator", "h:1", "--num-processes", "2", "--process-id", "-1"],
     "--process-id must be in [0, 2)"),
    (["--coordinator", "h:1", "--num-processes", "0", "--process-id", "0"],
     "--num-processes must be >= 1"),
    (["--num-processes", "2", "--process-id", "0"],
     "--num-processes and --process-id need --coordinator HOST:PORT"),
    (["--process-id", "1"], "--process-id needs --coordinator HOST:PORT"),
    (["--coordinator", "h:1", "--num-processes", "2"],
     "needs --num-processes N and --process-id I"),
    (["--coordinator", "h", "--num-processes", "2", "--process-id", "0"],
     "must be HOST:PORT"),
    (["--coordinator", "h:99999", "--num-processes", "2", "--process-id", "0"],
     "must be HOST:PORT"),
    (["--local-processes", "2", "--coordinator", "h:1"],
     "cannot be combined with --coordinator"),
    (["--local-processes", "2", "--distributed", "auto"],
     "cannot be combined with --distributed"),
    (["--local-processes", "0"], "--local-processes must be >= 1"),
    (["--distributed", "auto", "--process-id", "0"], "drop --process-id"),
])
def test_bad_process_options_are_one_error_line(argv, message, capsys, tmp_path):
    out = tmp_path / "sweep"
    assert sweep.main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and message in err[0], err
    assert not out.exists()


def test_local_processes_check_the_arguments_before_launching(capsys, tmp_path):
    # A bad --k is reported once, by the launcher, and no process starts.
    argv = ["--env", "CartPole-v1", "--k", "two", "--local-processes", "2",
            "--out", str(tmp_path / "sweep")]
    t0 = time.perf_counter()
    assert sweep.main(argv) == 2
    assert time.perf_counter() - t0 < 5
    assert capsys.readouterr().err.count("error: --k must be") == 1


def test_distributed_auto_outside_a_cluster(tmp_path):
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("SLURM_", "OMPI_", "PMI_", "TPU_"))}
    proc = subprocess.run(
        [sys.executable, "-m", "jaxirl.sweep", "--env", "CartPole-v1", "--distributed",
         "auto", "--out", str(tmp_path / "sweep")],
        check=False, capture_output=True, text=True, env=env, cwd=ROOT, timeout=120,
    )
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "error: --distributed auto:" in proc.stderr
    assert "no cluster environment detected" in proc.stderr
    assert not (tmp_path / "sweep").exists()


def test_strip_option():
    strip = distributed.strip_option
    opt = "--local-processes"
    assert strip(["--k", "2", "--local-processes", "2", "--quiet"], opt) == [
        "--k", "2", "--quiet"]
    assert strip(["--local-processes=3", "--lr", "1"], opt) == ["--lr", "1"]
    assert strip(["--local", "2", "--lr", "1"], opt) == ["--lr", "1"]  # a prefix
    assert strip(["--lr", "1", "--", "--local-processes"], opt) == [
        "--lr", "1", "--", "--local-processes"]


# ------------------------------------------------------------ the launcher
CHILD = """\
import json, sys, time
i = int(sys.argv[sys.argv.index("--process-id") + 1])
json.dump(sys.argv[1:], open(sys.argv[sys.argv.index("--log") + 1] + str(i), "w"))
if "--fail" in sys.argv and i == 1:
    sys.exit(3)
if "--fail" in sys.argv:
    time.sleep(300)
"""


def test_launcher_passes_the_process_options_and_forwards_a_failure(
        tmp_path, monkeypatch, capfd):
    (tmp_path / "fake_child.py").write_text(CHILD)
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    log = str(tmp_path / "argv")
    argv = ["--log", log, "--local-processes", "2"]
    assert distributed.launch_local(2, "fake_child", argv) == 0
    for i in range(2):
        got = json.loads(Path(log + str(i)).read_text())
        assert got[:2] == ["--log", log] and "--local-processes" not in got
        assert got[got.index("--num-processes") + 1] == "2"
        assert got[got.index("--process-id") + 1] == str(i)
        assert got[got.index("--coordinator") + 1].startswith("127.0.0.1:")
    # Child 1 exits 3 at once: its status comes back, and child 0 (asleep) is stopped.
    t0 = time.perf_counter()
    capfd.readouterr()
    assert distributed.launch_local(2, "fake_child", [*argv, "--fail"]) == 3
    assert time.perf_counter() - t0 < 60
    assert capfd.readouterr().err == ("error: process 1 of 2 exited with status 3; "
                                      "the others were stopped\n")


KILLED_CHILD = """
import os, signal, sys, time
i = int(sys.argv[sys.argv.index("--process-id") + 1])
if i == 1:
    time.sleep(0.5)
    os.kill(os.getpid(), signal.SIGKILL)
time.sleep(300)
"""


def test_the_launcher_names_a_killed_process(tmp_path, monkeypatch, capfd):
    (tmp_path / "killed_child.py").write_text(KILLED_CHILD)
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    code = distributed.launch_local(2, "killed_child", ["--local-processes", "2"])
    assert code == 128 + signal.SIGKILL
    assert capfd.readouterr().err == ("error: process 1 of 2 was killed by SIGKILL; "
                                      "the others were stopped\n")


def test_a_survivor_names_the_lost_peer_in_one_line(monkeypatch):
    # What a process of a --local-processes sweep raised inside a collective once
    # process 1 was killed (SIGKILL).
    gloo = RuntimeError("UNKNOWN: Gloo AllGather failed: [external/gloo/gloo/transport/"
                        "tcp/pair.cc:547] Connection closed by peer [127.0.0.1]:12450\n"
                        "more lines")
    assert distributed.lost_peer(gloo) is None  # one process: not a lost peer
    monkeypatch.setattr("jax.process_count", lambda: 2)
    monkeypatch.setattr("jax.process_index", lambda: 0)
    assert distributed.lost_peer(gloo) == (
        "process 0 of 2 lost another process of the run (UNKNOWN: Gloo AllGather "
        "failed: [external/gloo/gloo/transport/tcp/pair.cc:547] Connection closed by "
        "peer [127.0.0.1]:12450)")
    oom = RuntimeError("RESOURCE_EXHAUSTED: out of memory")
    assert distributed.lost_peer(oom) is None  # a bug's or the machine's: traceback


def test_failing_processes_give_the_exit_status(tmp_path):
    # Both children fail on the missing demonstrations file (process 0 first, then
    # process 1); the launcher exits with their status 2 and nothing is written.
    proc = subprocess.run(
        [sys.executable, "-m", "jaxirl.sweep", *SMALL, "--demos",
         str(tmp_path / "missing.npz"), "--out", str(tmp_path / "sweep"),
         "--local-processes", "2"],
        check=False, capture_output=True, text=True, cwd=ROOT, timeout=300,
    )
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "error: " in proc.stderr and "no such demonstrations file" in proc.stderr
    assert not (tmp_path / "sweep").exists()


def test_processes_with_other_demonstrations_stop(demo_file, tmp_path):
    # The --coordinator form by hand: process 1 reads other demonstrations (and has
    # another --out): both stop with the same error line, and nothing is written.
    eps = run_episodes("CartPole-v1", state_feedback, 6, seed=1, max_steps=100)
    other = tmp_path / "other.npz"
    demos.save_demos(other, demos.from_episodes(eps, {
        "environment": "CartPole-v1", "seed": 1, "expert_mean_return": 100.0,
        "expert_std_return": 0.0}))
    address = f"127.0.0.1:{distributed.free_port()}"
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "jaxirl.sweep", *SMALL, "--demos", path, "--out",
             str(tmp_path / f"out{i}"), "--coordinator", address, "--num-processes",
             "2", "--process-id", str(i)],
            stderr=subprocess.PIPE, text=True, cwd=ROOT,
        )
        for i, path in enumerate([demo_file, str(other)])
    ]
    errs = [p.communicate(timeout=300)[1] for p in procs]
    assert [p.returncode for p in procs] == [2, 2], errs
    for err in errs:
        assert "error: processes [1] have other demonstrations than process 0" in err
    assert not (tmp_path / "out0").exists() and not (tmp_path / "out1").exists()


# ------------------------------------------------------------ the numbers
@pytest.fixture(scope="module")
def one_process(demo_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("one") / "sweep"
    assert sweep.main([*SMALL, "--demos", demo_file, "--out", str(out)]) == 0
    return out


def _comparable(table_i: dict) -> dict:
    """Table I without what depends on the machine (times, devices, processes)."""
    return {k: v for k, v in json.loads(json.dumps(table_i)).items()
            if k not in ("wall_s", "irl_wall_s", "devices", "processes")}


def _assert_close(a, b, rtol: float, where: str = "") -> None:
    """``a == b`` for JSON values, floats to ``rtol``."""
    if isinstance(a, float) and isinstance(b, float):
        np.testing.assert_allclose(a, b, rtol=rtol, err_msg=where)
    elif isinstance(a, dict) and isinstance(b, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            _assert_close(a[k], b[k], rtol, f"{where}/{k}")
    elif isinstance(a, list) and isinstance(b, list):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_close(x, y, rtol, f"{where}[{i}]")
    else:
        assert a == b, where


def _csv_rows(path) -> list[dict]:
    with open(path / "table.csv", newline="") as f:
        return list(csv.DictReader(f))


def _table_i(path) -> dict:
    return json.loads((path / "table_i.json").read_text())


def _sweep_process(argv, env=None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "jaxirl.sweep", *SMALL, *argv], check=False,
        capture_output=True, text=True, cwd=ROOT, env=env, timeout=600,
    )


@pytest.fixture(scope="module")
def two_processes(demo_file, tmp_path_factory):
    """The small sweep as 2 processes of 1 CPU device each: (its directory, stdout)."""
    two = tmp_path_factory.mktemp("two") / "sweep"
    proc = _sweep_process(["--demos", demo_file, "--out", str(two),
                           "--local-processes", "2"])
    assert proc.returncode == 0, proc.stderr[-3000:]
    return two, proc.stdout


@pytest.mark.slow
def test_two_processes_give_the_one_process_table(one_process, two_processes):
    # 25-45 s with the compilation cache warm on the 2-core CPU, about 60 s cold.
    two, stdout = two_processes
    assert stdout.count("| RBF | learned | 3 |") == 1  # process 0 alone prints
    assert "8 configurations on 2 device(s)" in stdout
    # The table as printed, number for number; at full precision, the same to float32
    # rounding: each device runs the vmapped step over 4 configurations, not 8, and
    # XLA's float32 reductions may differ in the last bit (two processes give bit for
    # bit what one process with two devices gives).
    assert (two / "table.md").read_text() == (one_process / "table.md").read_text()
    rows1, rows2 = _csv_rows(one_process), _csv_rows(two)
    assert [list(r) for r in rows2] == [list(r) for r in rows1]
    for r1, r2 in zip(rows1, rows2):
        for k in r1:
            if r1[k] and k not in ("method", "k"):
                np.testing.assert_allclose(float(r2[k]), float(r1[k]), rtol=1e-5,
                                           err_msg=k)
            else:
                assert r2[k] == r1[k], k
    t1, t2 = _table_i(one_process), _table_i(two)
    _assert_close(_comparable(t2), _comparable(t1), 1e-5)
    assert (t2["devices"], t2["processes"], t1["processes"]) == (2, 2, 1)
    m1, m2 = np.load(one_process / "metrics.npz"), np.load(two / "metrics.npz")
    assert sorted(m1.files) == sorted(m2.files)
    for k in m1.files:
        np.testing.assert_allclose(m2[k], m1[k], rtol=1e-5, atol=1e-6, err_msg=k)


def test_other_processes_write_nothing(one_process, demo_file, tmp_path, monkeypatch,
                                      capsys):
    # A process other than 0 (here one told it is not the main one) computes the same
    # Table I but prints nothing and creates no directory.
    monkeypatch.setattr(distributed, "is_main", lambda: False)
    seen = {}
    real_sweep = sweep.sweep
    monkeypatch.setattr(sweep, "sweep", lambda *a, **k: seen.setdefault(
        "res", real_sweep(*a, **k)))
    out = tmp_path / "sweep"
    capsys.readouterr()
    assert sweep.main([*SMALL, "--demos", demo_file, "--out", str(out)]) == 0
    assert capsys.readouterr().out == ""
    assert not out.exists()
    assert _comparable(seen["res"]["table_i"]) == _comparable(_table_i(one_process))


@pytest.mark.slow
def test_two_processes_are_bit_for_bit_one_process_with_two_devices(
    two_processes, demo_file, tmp_path
):
    # The same device layout (2 devices, 4 configurations each) in one process gives
    # every number bit for bit: the processes only split the work.
    two, _ = two_processes
    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "")
                        + " --xla_force_host_platform_device_count=2").strip()
    one = tmp_path / "one"
    proc = _sweep_process(["--demos", demo_file, "--out", str(one)], env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "8 configurations on 2 device(s)" in proc.stdout
    assert (two / "table.csv").read_text() == (one / "table.csv").read_text()
    m1, m2 = np.load(one / "metrics.npz"), np.load(two / "metrics.npz")
    assert sorted(m1.files) == sorted(m2.files)
    for k in m1.files:
        np.testing.assert_array_equal(m2[k], m1[k], err_msg=k)
    assert _comparable(_table_i(two)) == _comparable(_table_i(one))
