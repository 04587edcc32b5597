"""``python -m jaxirl.train``: the default run end to end, resume, and bad inputs."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from flax import traverse_util

import jaxirl
from envs.gymnasium_adapter import run_episodes
from jaxirl import checkpoint, demos, task_settings, train

RUN_FILES = [
    "config.json", "provenance.json", "bandit.json", "metrics.jsonl", "checkpoint.msgpack", "reward.msgpack",
    "reward.json", "table_row.json", "gap.png", "widths.png", "reward_progression.png",
    "expert_vs_learned.png",
]


SMALL = ["--k", "2", "--epochs", "3", "--ppo-updates", "4", "--eval-episodes", "3",
         "--no-controls", "--no-baseline", "--quiet"]


def test_resumed_run_equals_uninterrupted(demo_file, tmp_path, monkeypatch, capsys):
    full = tmp_path / "full"
    assert train.main(["--env", "CartPole-v1", "--demos", demo_file, "--out", str(full), *SMALL]) == 0

    part = tmp_path / "part"
    real_save = checkpoint.save
    calls = []

    def interrupt_after_first_epoch(path, tree):
        real_save(path, tree)
        calls.append(path)
        if len(calls) == 1:
            raise KeyboardInterrupt

    monkeypatch.setattr(checkpoint, "save", interrupt_after_first_epoch)
    assert train.main(["--env", "CartPole-v1", "--demos", demo_file, "--out", str(part), *SMALL]) == 130
    assert "--resume" in capsys.readouterr().err
    monkeypatch.setattr(checkpoint, "save", real_save)
    assert len(open(part / "metrics.jsonl").readlines()) == 1
    assert train.main(["--resume", str(part), "--quiet"]) == 0

    a = [json.loads(x) for x in open(full / "metrics.jsonl")]
    b = [json.loads(x) for x in open(part / "metrics.jsonl")]
    assert len(a) == len(b) == 3
    for ra, rb in zip(a, b):
        fa, fb = (traverse_util.flatten_dict(r, sep="/") for r in (ra, rb))
        assert fa.keys() == fb.keys()
        for k in fa:
            np.testing.assert_allclose(fa[k], fb[k], rtol=1e-6, err_msg=k)
    ta, tb = (json.load(open(d / "table_row.json")) for d in (full, part))
    assert ta["returns"] == tb["returns"] and ta["final_gap"] == tb["final_gap"]
    # Normalised returns: (score - random) / (expert - random), random = uniform actions.
    r = ta["returns"]
    rand, expert = r["random_policy"]["mean"], r["expert"]["mean"]
    assert 5 < rand < 50  # CartPole's random play falls within a few dozen steps
    fresh = r["learned_reward_policy"]["mean"]
    np.testing.assert_allclose(ta["normalised"]["learned_reward_policy"],
                               (fresh - rand) / (expert - rand))
    # The saved reward loads as a pure function of raw observations.
    f = jaxirl.load_reward(full)
    obs = np.zeros((5, 4), np.float32)
    assert f(obs).shape == (5,) and np.isfinite(np.asarray(f(obs))).all()


def test_evaluations_on_the_worker_thread_give_the_inline_numbers(demo_file, tmp_path,
                                                                   monkeypatch):
    # A run plays each policy's gymnasium episodes on a worker thread while the next
    # policy trains, and its polynomial baseline on a thread of its own; the returns
    # and the baseline are those of doing it all in turn on the main thread.
    from jaxirl import overlap

    args = [a for a in SMALL if a not in ("--no-controls", "--no-baseline")]
    assert train.main(["--env", "CartPole-v1", "--demos", demo_file, "--out", str(tmp_path / "a"), *args]) == 0
    monkeypatch.setattr(overlap, "inline", lambda: True)
    assert train.main(["--env", "CartPole-v1", "--demos", demo_file, "--out", str(tmp_path / "b"), *args]) == 0
    ta, tb = (json.load(open(tmp_path / d / "table_row.json")) for d in "ab")
    assert ta["returns"] == tb["returns"]
    assert ta["poly_baseline"] == tb["poly_baseline"]
    # CartPole-v1 terminates, and its ends are held (the bias learns nothing, so it
    # has no negated twin); it has no action that does nothing, so no still policy
    controls = ["bias_control", "random_control"]
    assert list(ta["returns"]) == ["expert", "irl_policy", "learned_reward_policy",
                                   *controls, "random_policy", "poly_baseline"]


def test_existing_run_dir_is_not_overwritten(demo_file, tmp_path, capsys):
    out = tmp_path / "r"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    assert train.main(["--env", "CartPole-v1", "--demos", demo_file, "--out", str(out), *SMALL]) == 2
    assert "exists and is not empty" in capsys.readouterr().err
    assert os.listdir(out) == ["keep.txt"]


def test_a_repeated_default_run_gets_a_new_directory(demo_file, tmp_path, monkeypatch,
                                                     capsys):
    monkeypatch.chdir(tmp_path)
    args = ["--env", "CartPole-v1", "--demos", demo_file, *SMALL]
    assert train.main(args) == 0
    assert train.main(args) == 0
    first = os.path.join("runs", "CartPole-v1-learned-s0")
    assert sorted(os.listdir("runs")) == ["CartPole-v1-learned-s0",
                                          "CartPole-v1-learned-s0-1"]
    assert f"run directory: {first}-1 " in capsys.readouterr().out
    a, b = (open(os.path.join(d, "metrics.jsonl")).read() for d in (first, first + "-1"))
    assert a == b  # the same config and seed: the same numbers, a new directory


def test_console_script_runs_each_command(capsys):
    from jaxirl import console

    assert console.main(["info"]) == 0
    assert "jax" in capsys.readouterr().out
    for command in ("train", "sweep"):
        assert console.main([command, "--env", "no-such-env", "--quiet"]) == 2
    assert console.main(["experts", "--env", "no-such-env", "--out", "x.npz"]) == 2
    assert "no-such-env" in capsys.readouterr().err
    assert console.main([]) == 2
    assert console.main(["nope"]) == 2
    assert "unknown command 'nope'" in capsys.readouterr().err
    script = os.path.join(os.path.dirname(sys.executable), "jaxirl")  # pip's entry point
    installed = subprocess.run([script, "--help"], capture_output=True, text=True)
    assert installed.returncode == 0 and "train" in installed.stdout


def test_the_summary_says_whether_the_reward_beats_the_controls():
    from jaxirl.outputs import verdict

    row = {"label": "RBF", "scored_policy": "learned_reward_policy",
           "normalised": {"learned_reward_policy": 0.99, "bias_control": -0.03,
                          "random_control": 0.15, "poly_baseline": 0.97}}
    assert verdict(row) == (
        "verdict: RBF's policy reaches 0.990 of the way from random actions to the "
        "expert, ahead of every control and reference (the learned bias alone -0.030, "
        "random state weights 0.150); it closes 0.99 of what random state weights "
        "leaves to the expert; the polynomial baseline 0.970")  # not a control
    row["normalised"]["bias_control"] = 1.0
    assert verdict(row).startswith("verdict: the learned bias alone does as well "
                                   "(1.000 against 0.990)")
    row["normalised"].update(learned_reward_policy=0.41, bias_control=0.0,
                             random_control=0.9, flipped_bias_control=0.45)
    assert verdict(row) == (
        "verdict: RBF's policy (0.410) does worse than random state weights (0.900); "
        "closest: the learned bias negated (0.450); the polynomial baseline 0.970")
    assert verdict({**row, "normalised": {"learned_reward_policy": 1.0}}) is None
    # the still policy is a reference too: far above random, it is what to beat
    row["normalised"] = {"learned_reward_policy": 0.97, "bias_control": 0.80,
                         "random_control": 0.5, "still_policy": 0.857}
    assert verdict(row) == (
        "verdict: RBF's policy reaches 0.970 of the way from random actions to the "
        "expert, ahead of every control and reference (the learned bias alone 0.800, "
        "random state weights 0.500, the still policy 0.857); it closes 0.79 of what "
        "the still policy leaves to the expert")
    row["normalised"]["learned_reward_policy"] = 0.9
    assert verdict(row).startswith("verdict: the still policy does as well (0.857")


def _bad_pendulum_demos(tmp_path):
    eps = run_episodes(
        "Pendulum-v1", lambda o: np.zeros((len(o), 1), np.float32), 2, max_steps=20
    )
    # Pendulum states ([cos, sin, thdot]) in a file that claims to be CartPole's.
    d = demos.from_episodes(eps, {"environment": "CartPole-v1", "seed": 0})
    p = tmp_path / "pendulum.npz"
    demos.save_demos(p, d)
    return str(p)


BAD_INPUTS = [
    ("dim", "observation"),
    ("method", "unknown width method 'wide'; valid methods: fixed, density"),
    ("k", "K"),
    ("missing", "no-such-file.npz"),
    ("env", "unknown environment 'NoSuchEnv-v0'"),
    ("coverage", "--coverage must be a finite number >= 0"),
    ("fresh", "--fresh-epochs must be >= 1"),
    ("ard", "--ard learns the metric with the widths: it needs --width-method learned"),
    ("option", "is an option of rbf; --method gail does not read it"),
]


def _bad_args(case, demo_file, tmp_path) -> list[str]:
    args = ["--env", "CartPole-v1", "--demos", demo_file, "--out",
            str(tmp_path / "run"), *SMALL]
    if case == "dim":
        args[3] = _bad_pendulum_demos(tmp_path)
    elif case == "method":
        args += ["--width-method", "wide"]
    elif case == "k":
        args += ["--k", "1"]
    elif case == "missing":
        args[3] = str(tmp_path / "no-such-file.npz")
    elif case == "env":
        args += ["--env", "NoSuchEnv-v0"]
    elif case == "coverage":
        args += ["--coverage", "-1"]
    elif case == "fresh":
        args += ["--fresh-epochs", "0"]
    elif case == "ard":
        args += ["--ard", "--width-method", "cluster"]
    elif case == "option":
        args += ["--method", "gail", "--ard"]
    return args


@pytest.mark.parametrize("case,message", BAD_INPUTS)
def test_bad_inputs_exit_with_one_line_and_no_run_dir(case, message, demo_file,
                                                      tmp_path, capsys):
    # In this process (the command's main): the exit status and the one line.
    assert train.main(_bad_args(case, demo_file, tmp_path)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and message in err[0], err
    assert not (tmp_path / "run").exists()


def test_a_bad_input_is_one_line_from_the_command_line(demo_file, tmp_path):
    # The same as a user sees it: a process of its own, no traceback, status 2.
    proc = subprocess.run(
        [sys.executable, "-m", "jaxirl.train", *_bad_args("dim", demo_file, tmp_path)],
        capture_output=True, text=True,
    )
    assert proc.returncode == 2, proc.stderr
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "observation" in err[0]
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_default_command_end_to_end(tmp_path):
    # The README's main command: exits 0, writes every file, and on seals/CartPole-v0
    # (where a constant reward earns nothing) the fresh policy on the learned reward
    # earns the expert's return, ahead of the constant control. (The random-weights
    # control draws the outside weight too, and on seed 0 draws one that keeps the
    # policy among the kernels: it ties there; over seeds 0-4 its IQM is 0.325, the
    # Results table.) The expert comes from the
    # usual cache (trained there the first time): the same expert either way, keyed by
    # the code that makes it; benchmarks/cold_run.py times a run with an empty cache.
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "jaxirl.train", "--out", str(out), "--quiet"],
        capture_output=True, text=True,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    for f in RUN_FILES:
        assert (out / f).exists(), f
    row = json.load(open(out / "table_row.json"))
    assert row["env"] == "seals/CartPole-v0"
    norm = row["normalised"]
    assert norm["learned_reward_policy"] >= 0.95, row["returns"]
    # seals/CartPole-v0 never terminates: one bias control, no negated twin; no still
    # policy (no action does nothing)
    assert "flipped_bias_control" not in norm and "still_policy" not in norm
    assert norm["bias_control"] < 0.5, norm
    assert row["k"] in task_settings.ARMS and row["k_source"] == "bandit"
    stop = row["stopping"]  # the run stopped when it had learnt, and says why
    assert stop["irl"]["reason"] in ("plateau", "maximum")
    assert task_settings.MIN_EPOCHS <= stop["learned_reward_policy"]["epochs"] <= 20
    assert "fresh PPO on learned reward" in proc.stdout
    assert "\nverdict: " in proc.stdout


@pytest.mark.parametrize("module", ["train", "sweep"])
def test_help_says_what_each_default_does(module, capsys):
    # No "(default: None)" after an option whose default comes from the environment,
    # no "(default: True)" after a --no-... flag that turns something off.
    import importlib

    cli = importlib.import_module(f"jaxirl.{module}")
    with pytest.raises(SystemExit):
        cli.build_parser().parse_args(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    for bad in ("(default: None)", "(default: True)", "(default: False)"):
        assert bad not in text, bad
    assert "(run by default)" in text and "(default: 1.0)" in text  # --lr


def test_a_bug_keeps_its_traceback(demo_file, tmp_path, monkeypatch, capsys):
    # A ValueError from inside the pipeline is not a user's input error: the command
    # must not turn it into a one-line "error:" and exit 2 (it propagates, so Python
    # prints its traceback).
    from jaxirl import pipeline

    def broken(*a, **k):
        raise ValueError("an internal bug")

    monkeypatch.setattr(pipeline, "make_machine", broken)
    with pytest.raises(ValueError, match="an internal bug"):
        train.main(["--env", "CartPole-v1", "--demos", demo_file, "--out",
                    str(tmp_path / "run"), "--quiet", "--k", "2"])
    assert "error: " not in capsys.readouterr().err


def test_input_errors_share_one_base():
    from jaxirl.checkpoint import CheckpointError
    from jaxirl.demos import DemosError
    from jaxirl.errors import UserError

    assert issubclass(DemosError, UserError) and issubclass(CheckpointError, UserError)
    assert issubclass(UserError, ValueError)
    from jaxirl import checks

    with pytest.raises(UserError, match="K"):
        checks.check_k(1, 10)


@pytest.mark.slow
def test_a_scripted_demonstrator_on_seals_gives_a_reward_that_transfers(tmp_path):
    # The hand-written state-feedback controller (500, not PPO) holds the pole within
    # a std of 0.0056 rad. With the start-state scale floor (the CartPoles' default)
    # the learned reward trains a fresh PPO policy to 95% of it (without the floor: 76%
    # on average over 5 seeds, 10% on the worst; CHANGELOG.md).
    from jaxirl import train

    out = tmp_path / "run"
    rc = train.main(["--env", "seals/CartPole-v0", "--demonstrator", "scripted",
                     "--cache-dir", str(tmp_path / "cache"),
                     "--no-controls",
                     "--no-baseline", "--eval-episodes", "20", "--out", str(out),
                     "--quiet"])
    assert rc == 0
    row = json.load(open(out / "table_row.json"))
    assert row["returns"]["learned_reward_policy"]["mean"] >= 0.95 * 500
