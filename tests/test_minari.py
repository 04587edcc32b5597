"""Minari datasets in and out: ``python -m jaxirl.experts --format minari``, ``--demos``
on a dataset (by id or directory), and every rejection as one ``error:`` line.

Every dataset lives under a temporary ``$MINARI_DATASETS_PATH``. minari is in the
``test`` extra, so it is imported here unconditionally: a missing package fails this
module rather than skipping it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import minari
import numpy as np
import pytest
from gymnasium import spaces
from minari.data_collector import EpisodeBuffer

from envs.cartpole import state_feedback
from envs.gymnasium_adapter import run_episodes
from jaxirl import demos as dm
from jaxirl import demos_minari, train
from jaxirl.experts import minari_writer
from jaxirl.experts.__main__ import main as experts_main

# Minari's reminders of optional fields a test dataset does not fill in.
pytestmark = pytest.mark.filterwarnings(
    "ignore:.*is set to None:UserWarning", "ignore:env_spec is None:UserWarning"
)

# The cheapest run that goes through every stage (test_train's SMALL, cut to one epoch).
TINY = ["--k", "2", "--epochs", "1", "--ppo-updates", "1", "--eval-episodes", "1",
        "--rollout-envs", "4", "--no-controls", "--no-baseline", "--quiet"]
RECORD = ["--demonstrator", "scripted", "--episodes", "3", "--max-steps", "40"]


@pytest.fixture(autouse=True)
def minari_root(tmp_path, monkeypatch):
    """A fresh Minari datasets root for each test; nothing is written outside it."""
    root = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root


def _episodes(n=3, steps=20):
    """CartPole-v1 episodes of the scripted controller, cut at ``steps``."""
    return run_episodes("CartPole-v1", state_feedback, n, seed=0, max_steps=steps)


def _write(dataset_id, eps, **kw):
    """A dataset made directly with ``minari.create_dataset_from_buffers`` (no jaxirl
    metadata: a dataset from elsewhere); ``kw`` overrides ``env="CartPole-v1"``."""
    buffers = [
        EpisodeBuffer(observations=o, actions=a, rewards=r, terminations=t,
                      truncations=u)
        for o, a, r, t, u in zip(*eps)
    ]
    kw = kw or {"env": "CartPole-v1"}
    minari.create_dataset_from_buffers(dataset_id, buffers, **kw)


def _one_line_error(capsys, message):
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert message in err, err
    assert "Traceback" not in err


@pytest.mark.parametrize("env", ["CartPole-v1", "seals/CartPole-v0"])
def test_experts_minari_dataset_round_trips_to_the_npz_arrays(env, tmp_path, capsys):
    # The same recording written both ways reads back as the same arrays and the same
    # metadata (expert return included); Minari's own loader reads the dataset too.
    npz = tmp_path / "demos.npz"
    assert experts_main(["--env", env, *RECORD, "--out", str(npz)]) == 0
    assert experts_main(["--env", env, *RECORD, "--format", "minari",
                         "--out", "jaxirl/scripted-v0"]) == 0
    assert "jaxirl/scripted-v0" in capsys.readouterr().out
    a = demos_minari.load(npz, env_name=env)
    b = demos_minari.load("jaxirl/scripted-v0", env_name=env)
    for field in dm.ARRAY_FIELDS:
        x, y = getattr(a, field), getattr(b, field)
        assert x.dtype == y.dtype, field
        np.testing.assert_array_equal(x, y, err_msg=field)
    assert b.metadata.pop("minari_dataset") == "jaxirl/scripted-v0"
    assert b.metadata == a.metadata and a.metadata["expert_mean_return"] == 500.0

    ds = minari.load_dataset("jaxirl/scripted-v0")
    assert ds.total_episodes == 3 and ds.total_steps == 120
    # gymnasium's own CartPole is recorded as its env spec; seals' variant (CartPole
    # physics, a fixed horizon) is not gymnasium's, so only its spaces are.
    assert getattr(ds.env_spec, "id", None) == ("CartPole-v1" if env == "CartPole-v1"
                                                else None)
    assert ds.storage.metadata["jaxirl"]["environment"] == env


@pytest.mark.parametrize("made_by", ["experts", "buffers"])
def test_a_dataset_trains_through_demos(made_by, minari_root, tmp_path):
    # One written by the experts command (read by its id) and one written directly by
    # minari (read by its directory) both train; the run reports the expert return
    # the dataset records (the scripted controller's 500, evaluated) or, for a dataset
    # that records none, the demonstrations' own (6 episodes cut at 100 steps: 100).
    if made_by == "experts":
        source, expert = "cartpole/scripted-v0", 500.0
        assert experts_main(["--env", "CartPole-v1", *RECORD, "--format", "minari",
                             "--out", source]) == 0
    else:
        _write("cartpole/buffers-v0", _episodes(6, 100))
        source, expert = str(minari_root / "cartpole" / "buffers-v0"), 100.0
    out = tmp_path / "run"
    assert train.main(["--env", "CartPole-v1", "--demos", source, "--out", str(out),
                       *TINY]) == 0
    with open(out / "table_row.json") as f:
        assert json.load(f)["returns"]["expert"]["mean"] == expert
    with open(out / "config.json") as f:
        assert json.load(f)["demos"] == source


def _nan(eps):
    obs = [o.copy() for o in eps.observations]
    obs[1][3, 2] = np.nan
    return eps._replace(observations=obs)


def _unended(eps):
    trunc = [t.copy() for t in eps.truncations]
    trunc[0][-1] = False
    return eps._replace(truncations=trunc)


def _ragged(eps):
    obs = list(eps.observations)
    obs[1] = obs[1][:-1]
    return eps._replace(observations=obs)


def _bad_dataset(case, minari_root, tmp_path):
    """``(--env, --demos, message)`` of one malformed dataset or source."""
    eps, src = _episodes(), "bad/case-v0"
    path = minari_root / "bad" / "case-v0" / "data"
    if case == "missing":
        return "CartPole-v1", "no/such-v0", "no such .npz file, Minari dataset "
    if case == "not a dataset":
        (tmp_path / "plain").mkdir()
        return "CartPole-v1", str(tmp_path / "plain"), "not a Minari dataset"
    if case == "nan":
        _write(src, _nan(eps))
        # episode 1's row 3, after episode 0's 21 rows
        message = ("bad/case-v0: field 'observations' has a non-finite value (nan) at "
                   "index [24, 2]")
        return "CartPole-v1", src, message
    if case == "observation shape":
        obs = [o[:, :3] for o in eps.observations]
        _write(src, eps._replace(observations=obs), action_space=spaces.Discrete(2),
               observation_space=spaces.Box(-np.inf, np.inf, (3,), np.float32))
        message = ("field 'observation_space' is Box(3,), but CartPole-v1 "
                   "observations have 4 coordinates")
        return "CartPole-v1", src, message
    if case == "action space":
        _write(src, eps, action_space=spaces.Discrete(3),
               observation_space=spaces.Box(-np.inf, np.inf, (4,), np.float32))
        message = ("field 'action_space' is Discrete(3), but CartPole-v1 takes "
                   "Discrete(2)")
        return "CartPole-v1", src, message
    if case == "env":
        _write(src, eps)
        message = ("recorded for environment 'CartPole-v1', expected "
                   "'seals/CartPole-v0'")
        return "seals/CartPole-v0", src, message
    if case == "episode end":
        _write(src, _unended(eps))
        return ("CartPole-v1", src,
                "episode 0 does not end with a termination or truncation")
    if case == "ragged":
        _write(src, _ragged(eps))
        message = ("bad/case-v0 episode 1: field 'observations' has 20 entries, "
                   "expected 21 (20 actions + 1)")
        return "CartPole-v1", src, message
    if case == "no spaces":
        _write(src, eps)
        meta = json.loads((path / "metadata.json").read_text())
        del meta["observation_space"]
        (path / "metadata.json").write_text(json.dumps(meta))
        return "CartPole-v1", src, "Minari metadata lacks 'observation_space'"
    if case == "truncated file":
        _write(src, eps)
        data = (path / "main_data.hdf5").read_bytes()
        (path / "main_data.hdf5").write_bytes(data[: len(data) // 2])
        return "CartPole-v1", src, "bad/case-v0: unreadable Minari"
    raise AssertionError(case)


@pytest.mark.parametrize("case", [
    "missing", "not a dataset", "nan", "observation shape", "action space", "env",
    "episode end", "ragged", "no spaces", "truncated file",
])
def test_bad_datasets_are_one_line_errors(case, minari_root, tmp_path, capsys):
    env, source, message = _bad_dataset(case, minari_root, tmp_path)
    out = tmp_path / "run"
    assert train.main(["--env", env, "--demos", source, "--out", str(out), *TINY]) == 2
    _one_line_error(capsys, message)
    assert not out.exists()


def test_the_commands_exit_2_with_one_line(minari_root, tmp_path):
    # The real commands, as a user runs them: no traceback, no run directory.
    out = tmp_path / "run"
    env = dict(os.environ, MINARI_DATASETS_PATH=str(minari_root))
    for argv, message in [
        (["jaxirl.train", "--env", "CartPole-v1", "--demos", "cartpole/none-v0",
          "--out", str(out), *TINY], "cartpole/none-v0: no such .npz file"),
        (["jaxirl.experts", "--env", "CartPole-v1", "--format", "minari", "--out",
          "no version"], "is not a Minari dataset id"),
    ]:
        proc = subprocess.run([sys.executable, "-m", *argv], capture_output=True,
                              text=True, env=env, check=False)
        assert proc.returncode == 2, proc.stderr
        err = proc.stderr.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("error: "), proc.stderr
        assert message in err[0] and "Traceback" not in proc.stderr
    assert not out.exists()


def test_experts_refuses_an_existing_dataset_before_recording(capsys, monkeypatch):
    _write("cartpole/taken-v0", _episodes())
    from jaxirl import experts

    def never(*args, **kwargs):
        raise AssertionError("recorded before the --out check")

    monkeypatch.setattr(experts, "scripted_demonstrator", never)
    argv = ["--env", "CartPole-v1", *RECORD, "--format", "minari",
            "--out", "cartpole/taken-v0"]
    assert experts_main(argv) == 2
    _one_line_error(capsys, "'cartpole/taken-v0' already exists")


def test_a_failed_write_leaves_no_dataset(minari_root, monkeypatch):
    real = minari.create_dataset_from_buffers

    def fails_after_writing(*args, **kwargs):
        real(*args, **kwargs)
        raise OSError("disk full")

    monkeypatch.setattr(minari, "create_dataset_from_buffers", fails_after_writing)
    demos = dm.from_episodes(_episodes(), {"environment": "CartPole-v1"})
    with pytest.raises(OSError, match="disk full"):
        minari_writer.save_minari("cartpole/half-v0", demos)
    assert not (minari_root / "cartpole" / "half-v0").exists()
    assert not list(minari_root.glob(".jaxirl-*"))  # nor the temporary root
    with pytest.raises(dm.DemosError, match="no such .npz file"):
        demos_minari.load("cartpole/half-v0")


def test_a_missing_id_is_never_downloaded(monkeypatch):
    from minari.storage import hosting

    def no_download(*args, **kwargs):
        raise AssertionError("tried to download")

    monkeypatch.setattr(hosting, "download_dataset", no_download)
    monkeypatch.setattr(minari, "download_dataset", no_download)
    with pytest.raises(dm.DemosError, match="never downloaded"):
        demos_minari.load("D4RL/door/human-v2", env_name="CartPole-v1")


def test_without_minari_a_dataset_is_a_one_line_error(monkeypatch, capsys, tmp_path):
    _write("cartpole/any-v0", _episodes())
    monkeypatch.setitem(sys.modules, "minari", None)  # import minari -> ImportError
    assert train.main(["--env", "CartPole-v1", "--demos", "cartpole/any-v0",
                       "--out", str(tmp_path / "run"), *TINY]) == 2
    _one_line_error(capsys, "optional 'minari' package")
    assert experts_main(["--env", "CartPole-v1", "--format", "minari",
                         "--out", "cartpole/new-v0"]) == 2
    _one_line_error(capsys, "optional 'minari' package")
