"""Demonstrations I/O: round trip, layout, and every rejection with its message."""

from __future__ import annotations

import json
import os
import zipfile

import numpy as np
import pytest

from envs.gymnasium_adapter import Episodes
from jaxirl import demos as dm
from jaxirl import demos_minari


def _episodes(lengths=(3, 5, 2), d=4, discrete=True, seed=0) -> Episodes:
    """Synthetic ragged episodes: the last is terminated, the others truncated."""
    rng = np.random.default_rng(seed)
    obs, act, rew, term, trunc = [], [], [], [], []
    for i, n in enumerate(lengths):
        obs.append(rng.normal(size=(n + 1, d)).astype(np.float32))
        if discrete:
            act.append(rng.integers(0, 2, size=n).astype(np.int32))
        else:
            act.append(rng.uniform(-2, 2, size=(n, 1)).astype(np.float32))
        rew.append(np.ones(n))
        last = np.zeros(n, bool)
        last[-1] = True
        term.append(last if i == len(lengths) - 1 else np.zeros(n, bool))
        trunc.append(np.zeros(n, bool) if i == len(lengths) - 1 else last)
    return Episodes(obs, act, rew, term, trunc)


def _demos(**kw) -> dm.Demonstrations:
    return dm.from_episodes(_episodes(**kw), {"environment": "CartPole-v1", "seed": 3})


def _write_raw(path, arrays: dict) -> None:
    """Writes an npz directly (bypassing save_demos' validation)."""
    with open(path, "wb") as f:
        np.savez(f, **arrays)


def _raw(demos: dm.Demonstrations) -> dict:
    arrays = {f: getattr(demos, f) for f in dm.ARRAY_FIELDS}
    arrays["metadata"] = np.array(json.dumps(demos.metadata))
    return arrays


def test_supported_states_masks_only_an_excursion_no_other_episode_makes():
    eps = _episodes(lengths=(50,) * 6, d=3, seed=1)
    far = eps.observations[2].copy()
    far[30:, 1] += 40.0  # episode 2 leaves the others' support after step 30
    eps = eps._replace(observations=[*eps.observations[:2], far, *eps.observations[3:]])
    demo = dm.from_episodes(eps, {"environment": "CartPole-v1", "seed": 3})
    mask = dm.supported_states(demo)
    assert mask.shape == (300,)
    assert np.array_equal(np.flatnonzero(~mask), np.arange(100 + 30, 150))
    # the features are fitted on the supported states; the expert's feature
    # expectation still averages over all of them
    from jaxirl import pipeline

    data = pipeline.run_data(demo, 50)
    assert data.fit_obs.shape == (280, 3) and data.expert.obs.shape == (300, 3)
    # episodes drawn from one distribution lose no state
    assert dm.supported_states(_demos(lengths=(50,) * 6)).all()
    # too few episodes to tell: every state counts
    few = dm.from_episodes(
        eps._replace(**{f: getattr(eps, f)[1:3] for f in eps._fields}),
        {"environment": "CartPole-v1", "seed": 3},
    )
    assert dm.supported_states(few).all()


def test_from_episodes_layout():
    eps = _episodes()
    d = dm.from_episodes(eps, {"environment": "CartPole-v1"})
    # lengths 3, 5, 2: 10 transitions, 13 observations, starts 0, 4, 10.
    assert d.observations.shape == (13, 4) and d.observations.dtype == np.float32
    assert d.actions.shape == (10,) and d.actions.dtype == np.int64
    np.testing.assert_array_equal(d.episode_starts, [0, 4, 10])
    np.testing.assert_array_equal(d.episode_lengths, [3, 5, 2])
    np.testing.assert_allclose(d.returns, [3, 5, 2])
    for i in range(3):
        ep = d.episode(i)
        np.testing.assert_array_equal(ep["observations"], eps.observations[i])
        np.testing.assert_array_equal(ep["actions"], eps.actions[i])
    states = dm.expert_states(d)
    assert states.shape == (10, 4)
    np.testing.assert_array_equal(
        states, np.concatenate([o[:-1] for o in eps.observations])
    )
    assert dm.expert_states(d, include_final=True).shape == (13, 4)
    idx = dm.transition_obs_index(d)
    np.testing.assert_array_equal(
        d.observations[idx + 1], np.concatenate([o[1:] for o in eps.observations])
    )
    assert d.metadata["format_version"] == dm.FORMAT_VERSION
    assert d.metadata["expert_mean_return"] == pytest.approx(10 / 3)


@pytest.mark.parametrize("discrete", [True, False])
def test_round_trip(tmp_path, discrete):
    d = _demos(discrete=discrete)
    env = "CartPole-v1" if discrete else "Pendulum-v1"
    d = d._replace(metadata={**d.metadata, "environment": env})
    if not discrete:
        d = d._replace(observations=d.observations[:, :3])
    path = tmp_path / "demos.npz"
    dm.save_demos(path, d)
    assert sorted(os.listdir(tmp_path)) == ["demos.npz"]  # no temp file left
    back = dm.load_demos(path, env_name=env)
    for f in dm.ARRAY_FIELDS:
        np.testing.assert_array_equal(getattr(back, f), getattr(d, f))
        assert getattr(back, f).dtype == getattr(d, f).dtype
    assert back.metadata == d.metadata


def test_save_overwrites_atomically(tmp_path):
    path = tmp_path / "d.npz"
    dm.save_demos(path, _demos(lengths=(2,)))
    dm.save_demos(path, _demos(lengths=(4, 4)))
    assert dm.load_demos(path).num_episodes == 2
    assert os.listdir(tmp_path) == ["d.npz"]


def test_save_rejects_invalid_and_leaves_nothing(tmp_path):
    d = _demos()
    bad = d._replace(rewards=d.rewards.copy())
    bad.rewards[4] = np.nan
    with pytest.raises(dm.DemosError, match=r"'rewards'.*non-finite.*index \[4\]"):
        dm.save_demos(tmp_path / "x.npz", bad)
    assert os.listdir(tmp_path) == []


def test_missing_file(tmp_path):
    path = tmp_path / "nope.npz"
    with pytest.raises(dm.DemosError, match=r"nope\.npz: no such demonstrations file"):
        dm.load_demos(path)


def test_not_an_npz(tmp_path):
    path = tmp_path / "text.npz"
    path.write_text("hello, not a zip\n")
    with pytest.raises(dm.DemosError, match=r"text\.npz: not an \.npz \(zip\) archive"):
        dm.load_demos(path)
    np.save(tmp_path / "arr.npy", np.zeros(3))
    with pytest.raises(dm.DemosError, match=r"arr\.npy: not an \.npz"):
        dm.load_demos(tmp_path / "arr.npy")


def test_truncated_file(tmp_path):
    path = tmp_path / "demos.npz"
    dm.save_demos(path, _demos())
    data = path.read_bytes()
    cut = tmp_path / "cut.npz"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(dm.DemosError, match=r"cut\.npz: truncated or corrupt"):
        dm.load_demos(cut)


def test_corrupt_member(tmp_path):
    path = tmp_path / "demos.npz"
    _write_raw(path, _raw(_demos()))
    # Flip bytes inside the stored 'rewards' member: the zip directory is intact, the
    # CRC check fails when the field is read.
    with zipfile.ZipFile(path) as z:
        info = z.getinfo("rewards.npy")
    data = bytearray(path.read_bytes())
    pos = info.header_offset + 30 + len(info.filename) + 200
    data[pos : pos + 8] = b"\xff" * 8
    path.write_bytes(bytes(data))
    with pytest.raises(dm.DemosError, match=r"field 'rewards' unreadable"):
        dm.load_demos(path)


def test_member_that_is_not_npy(tmp_path):
    # A zip member without the .npy format (numpy hands back raw bytes for it).
    path = tmp_path / "demos.npz"
    _write_raw(path, _raw(_demos()))
    with zipfile.ZipFile(path, "a") as z:
        z.writestr("rewards", b"not an array")  # shadows rewards.npy for np.load
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
    assert "rewards" in names
    with pytest.raises(dm.DemosError, match=r"field 'rewards' is not a numpy array"):
        dm.load_demos(path)


def test_missing_key(tmp_path):
    arrays = _raw(_demos())
    del arrays["truncations"]
    path = tmp_path / "m.npz"
    _write_raw(path, arrays)
    with pytest.raises(dm.DemosError, match=r"m\.npz: missing key 'truncations'"):
        dm.load_demos(path)


def test_wrong_dtype(tmp_path):
    arrays = _raw(_demos())
    arrays["terminations"] = arrays["terminations"].astype(np.float32)
    path = tmp_path / "w.npz"
    _write_raw(path, arrays)
    with pytest.raises(
        dm.DemosError,
        match=r"w\.npz: field 'terminations' has dtype float32, expected bool",
    ):
        dm.load_demos(path)
    arrays = _raw(_demos())
    arrays["observations"] = arrays["observations"].astype(np.int64)
    _write_raw(path, arrays)
    with pytest.raises(dm.DemosError, match=r"'observations' has dtype int64"):
        dm.load_demos(path)


def test_nan_with_first_index(tmp_path):
    arrays = _raw(_demos())
    obs = arrays["observations"].copy()
    obs[5, 2] = np.nan
    obs[7, 0] = np.inf
    arrays["observations"] = obs
    path = tmp_path / "n.npz"
    _write_raw(path, arrays)
    with pytest.raises(
        dm.DemosError,
        match=r"n\.npz: field 'observations' has a non-finite value \(nan\) at index "
        r"\[5, 2\] \(2 bad values in all\)",
    ):
        dm.load_demos(path)


def test_pickled_object_array(tmp_path):
    arrays = _raw(_demos())
    arrays["actions"] = np.array([{"a": 1}] * 10, dtype=object)
    path = tmp_path / "p.npz"
    with open(path, "wb") as f:
        np.savez(f, **arrays)  # object arrays are pickled inside the npz
    with pytest.raises(
        dm.DemosError, match=r"p\.npz: field 'actions' is a pickled object array"
    ):
        dm.load_demos(path)


def test_wrong_state_dim(tmp_path):
    d = _demos(d=3)  # recorded as CartPole-v1, whose states have 4 entries
    path = tmp_path / "s.npz"
    dm.save_demos(path, d)
    dm.load_demos(path)  # fine without an environment to check against
    with pytest.raises(
        dm.DemosError,
        match=r"s\.npz: field 'observations' has state dimension 3, but CartPole-v1 "
        r"observations have 4",
    ):
        dm.load_demos(path, env_name="CartPole-v1")


def test_wrong_environment(tmp_path):
    path = tmp_path / "e.npz"
    dm.save_demos(path, _demos())
    with pytest.raises(dm.DemosError, match=r"recorded for environment 'CartPole-v1'"):
        dm.load_demos(path, env_name="seals/CartPole-v0")


def test_unknown_environment_names_the_registry(tmp_path):
    path = tmp_path / "u.npz"
    d = _demos()
    dm.save_demos(path, d._replace(metadata={**d.metadata, "environment": "NoSuch-v0"}))
    dm.load_demos(path)  # fine without an environment to check against
    with pytest.raises(
        dm.DemosError,
        match=r"^unknown environment 'NoSuch-v0'; known environments: .*CartPole-v1",
    ):
        dm.load_demos(path, env_name="NoSuch-v0")


def test_validation_names_are_reexported():
    from jaxirl import demos_validation as dv

    for name in ("ARRAY_FIELDS", "FORMAT_VERSION", "REQUIRED_METADATA"):
        assert getattr(dm, name) == getattr(dv, name)
    assert dm.DemosError is dv.DemosError and dm.validate is dv.validate


@pytest.mark.parametrize(
    "field, edit, message",
    [
        ("episode_starts", lambda a: a + 1, r"'episode_starts' is inconsistent"),
        ("episode_lengths", lambda a: a[:2], r"'episode_starts' has 3 entries"),
        ("rewards", lambda a: a[:-1], r"'rewards' has shape \(9,\), expected \(10,\)"),
        ("observations", lambda a: a[:-1], r"'observations' has 12 rows, expected 13"),
        ("truncations", lambda a: np.ones_like(a), r"both set|before its episode"),
    ],
)
def test_inconsistent_boundaries(tmp_path, field, edit, message):
    arrays = _raw(_demos())
    arrays[field] = edit(arrays[field])
    path = tmp_path / "b.npz"
    _write_raw(path, arrays)
    with pytest.raises(dm.DemosError, match=message):
        dm.load_demos(path)


def test_bad_metadata(tmp_path):
    arrays = _raw(_demos())
    arrays["metadata"] = np.array(json.dumps({"seed": 1}))
    path = tmp_path / "md.npz"
    _write_raw(path, arrays)
    with pytest.raises(dm.DemosError, match=r"'metadata' lacks the key 'environment'"):
        dm.load_demos(path)
    arrays["metadata"] = np.array("{not json")
    _write_raw(path, arrays)
    with pytest.raises(dm.DemosError, match=r"'metadata' is not valid JSON"):
        dm.load_demos(path)


def test_demos_error_is_value_error():
    assert issubclass(dm.DemosError, ValueError)


@pytest.mark.filterwarnings("ignore:.*is set to None:UserWarning",
                            "ignore:env_spec is None:UserWarning")
def test_load_minari_needs_package(tmp_path, monkeypatch):
    # minari is in the test extra, so both paths run here (a missing package fails,
    # it does not skip); tests/test_minari.py has the rest.
    import sys

    import minari
    from gymnasium import spaces
    from minari.data_collector import EpisodeBuffer

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    with pytest.raises(dm.DemosError, match="no such .npz file, Minari dataset"):
        demos_minari.load_minari("no-such-namespace/no-such-dataset-v0")
    buffers = [EpisodeBuffer(observations=o, actions=a, rewards=r, terminations=t,
                             truncations=u) for o, a, r, t, u in zip(*_episodes())]
    minari.create_dataset_from_buffers(
        "cartpole/synthetic-v0", buffers, action_space=spaces.Discrete(2),
        observation_space=spaces.Box(-np.inf, np.inf, (4,), np.float32),
    )
    synthetic = demos_minari.load_minari("cartpole/synthetic-v0", "CartPole-v1")
    assert synthetic.num_transitions == 10
    monkeypatch.setitem(sys.modules, "minari", None)  # as if not installed
    with pytest.raises(dm.DemosError, match="optional 'minari' package"):
        demos_minari.load_minari("cartpole/synthetic-v0")


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--env", "NoSuchEnv-v0", "--out", "x.npz"], "unknown environment 'NoSuchEnv-v0'"),
        (["--env", "CartPole-v1"], "required: --out"),
        (["--env", "CartPole-v1", "--out", "x.npz", "--episodes", "0"], "--episodes"),
        (["--env", "Pendulum-v1", "--out", "x.npz", "--max-steps", "201"], "[1, 200]"),
        (["--env", "CartPole-v1", "--out", "x.npz", "--steps", "10"], "one PPO batch"),
        (["--env", "CartPole-v1", "--out", "x.npz", "--seed", "a"], "invalid int"),
    ],
)
def test_experts_cli_rejects_bad_arguments(tmp_path, capsys, argv, message):
    from jaxirl.experts.__main__ import main

    argv = [str(tmp_path / a) if a == "x.npz" else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert message in err
    assert os.listdir(tmp_path) == []


def test_experts_cli_rejects_a_directory(tmp_path, capsys):
    from jaxirl.experts.__main__ import main

    assert main(["--env", "CartPole-v1", "--out", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err


@pytest.mark.slow
def test_make_demos_cartpole_end_to_end(tmp_path):
    from jaxirl import experts

    path = tmp_path / "cp.npz"
    d = experts.make_demos("CartPole-v1", episodes=3, max_steps=50, seed=0, out=path)
    back = dm.load_demos(path, env_name="CartPole-v1")
    assert back.num_episodes == 3 and back.num_transitions == 150
    np.testing.assert_array_equal(back.truncations.sum(), 3)  # cut at 50 steps
    assert back.metadata["expert_mean_return"] == 500.0
    assert back.metadata == d.metadata
    assert dm.expert_states(back).shape == (150, 4)


@pytest.mark.parametrize("name", ["CartPole-v1", "Pendulum-v1"])
def test_scripted_demonstrator_makes_a_valid_file(tmp_path, name):
    from jaxirl import experts

    path = tmp_path / "scripted.npz"
    d = experts.make_demos(name, episodes=2, max_steps=30, seed=1, out=path,
                           demonstrator="scripted")
    back = dm.load_demos(path, env_name=name)
    assert back.metadata == d.metadata and back.num_transitions == 60
    assert back.metadata["policy"].startswith("scripted: ")
    assert back.metadata["ppo_config"] is None
    # 100 gymnasium episodes of the controller: CartPole 500; Pendulum about -149.
    threshold = {"CartPole-v1": 499.0, "Pendulum-v1": -200.0}[name]
    assert back.metadata["expert_mean_return"] >= threshold


def test_scripted_demonstrator_needs_a_controller():
    import dataclasses

    import envs
    from jaxirl import experts

    spec = dataclasses.replace(envs.get_spec("CartPole-v1"), scripted_policy=None)
    with pytest.raises(ValueError, match="no scripted demonstrator"):
        experts.scripted_demonstrator(spec)
    with pytest.raises(ValueError, match="unknown demonstrator"):
        experts.make_demos("CartPole-v1", demonstrator="oracle")


@pytest.mark.parametrize("name", ["seals/CartPole-v0", "Pendulum-v1"])
def test_noisy_demonstrators_make_valid_files(tmp_path, name):
    # Action noise replaces about the given fraction of actions (same seeds, so the
    # first step's observations agree and the actions differ only where swapped);
    # observation noise perturbs every recorded coordinate; both files validate.
    from jaxirl import experts

    clean = experts.make_demos(name, episodes=2, max_steps=40, seed=3,
                               demonstrator="scripted")
    path = tmp_path / "noisy.npz"
    experts.make_demos(name, episodes=2, max_steps=40, seed=3, out=path,
                       demonstrator="scripted", action_noise=1.0)
    noisy = dm.load_demos(path, env_name=name)
    assert noisy.metadata["action_noise"] == 1.0
    np.testing.assert_array_equal(noisy.observations[0], clean.observations[0])
    assert noisy.metadata["demo_mean_return"] != clean.metadata["demo_mean_return"]
    path = tmp_path / "sensor.npz"
    experts.make_demos(name, episodes=2, max_steps=40, seed=3, out=path,
                       demonstrator="scripted", obs_noise=0.1)
    sensor = dm.load_demos(path, env_name=name)
    diff = np.abs(dm.expert_states(sensor) - dm.expert_states(clean))
    scale = dm.expert_states(clean).std(0)
    assert (diff > 0).all() and np.allclose(diff.mean(0) / scale, 0.08, rtol=0.5)
    np.testing.assert_array_equal(sensor.actions, clean.actions)


@pytest.mark.parametrize("flag, value, match", [
    ("--action-noise", "1.5", "--action-noise must be in"),
    ("--obs-noise", "-1", "--obs-noise must be"),
    ("--obs-noise", "nan", "--obs-noise must be"),
])
def test_bad_noise_options_are_one_line_errors(tmp_path, capsys, flag, value, match):
    from jaxirl.experts.__main__ import main

    argv = ["--env", "CartPole-v1", "--out", str(tmp_path / "x.npz"), flag, value]
    assert main(argv) == 2
    assert match in capsys.readouterr().err
    assert not (tmp_path / "x.npz").exists()


def test_held_ends_are_each_terminated_episodes_last_state_and_the_steps_left():
    # lengths 3 and 5 truncated, 2 terminated: only the last episode's final
    # observation is held, for the horizon's 10 - 2 steps; a horizon the terminated
    # episode fills holds nothing.
    eps = _episodes(lengths=(3, 5, 2))
    demo = dm.from_episodes(eps, {"environment": "CartPole-v1", "seed": 3})
    ends, held = dm.held_ends(demo, 10)
    np.testing.assert_array_equal(ends, eps.observations[2][-1:])
    np.testing.assert_array_equal(held, [8.0])
    assert ends.dtype == held.dtype == np.float32
    ends, held = dm.held_ends(demo, 2)
    assert ends.shape == (0, 4) and held.shape == (0,)
