"""Sweeps: one vmapped step over stacked configurations, sharded over devices."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from jaxirl import methods, pipeline, runs, sweep, train, widths
from jaxirl.families import RBF
from jaxirl.run_config import RunConfig
from jaxirl.seeds import run_keys

SETTINGS = dict(epochs=2, ppo_updates=3, eval_episodes=2, baseline=False)


@pytest.fixture(scope="module")
def small_sweep(demo_file, tmp_path_factory):
    rc = RunConfig(env="CartPole-v1", demos=demo_file, out="unused", **SETTINGS).resolved()
    out = tmp_path_factory.mktemp("sweep")
    cfg = runs.SweepConfig(run=rc, ks=(2, 3), width_methods=("cluster", "learned"),
                           seeds=2, out=str(out))
    return cfg, runs.sweep(cfg, progress=False)


def test_sweep_outputs_and_table(small_sweep):
    cfg, res = small_sweep
    assert len(res["rows"]) == 4
    for f in ("table.md", "table.csv", "table_i.json", "gaps.png", "config.json",
              "metrics.npz"):
        assert os.path.exists(os.path.join(cfg.out, f)), f
    assert res["metrics"]["gap"].shape == (2, 8)  # epochs x (2 methods * 2 K * 2 seeds)
    t = res["table_i"]
    assert t["best_k"] in (2, 3) and 0 < t["silhouette"] <= 1


def test_configuration_equals_single_run(small_sweep, demo_file, tmp_path):
    # Configuration (learned, K=3, seed 1) of the sweep against `jaxirl.train` alone.
    cfg, res = small_sweep
    i = runs.configurations(cfg).index(("learned", 3, 1))
    out = tmp_path / "single"
    args = ["--env", "CartPole-v1", "--demos", demo_file, "--out", str(out), "--k", "3", "--seed", "1",
            "--width-method", "learned", "--epochs", "2", "--ppo-updates", "3",
            "--eval-episodes", "2", "--no-baseline", "--no-controls", "--quiet"]
    assert train.main(args) == 0
    single = [json.loads(x) for x in open(out / "metrics.jsonl")]
    for e, row in enumerate(single):
        for k in ("gap", "loss", "rollout_return"):
            np.testing.assert_allclose(res["metrics"][k][e, i], row[k], rtol=2e-3,
                                       atol=1e-5, err_msg=k)
        np.testing.assert_allclose(res["metrics"]["reward_params"].weights[e, i][:3],
                                   row["reward_params"]["weights"], rtol=2e-3, atol=1e-6)


@pytest.mark.parametrize("chunk_size", [3, 1])
def test_chunked_sweep_equals_whole(small_sweep, chunk_size):
    # 3: equal chunks, the last padded; 1: the unbatched step, one configuration a call.
    cfg, res = small_sweep
    data = pipeline.load_data(cfg.run)
    rc = pipeline.with_demonstrations(cfg.run, data)  # as the sweep's own
    expert = data.expert_obs
    machine = pipeline.make_machine(rc, RBF)
    std = pipeline.reward_standardiser(rc, expert)
    states = pipeline.stack([
        machine.irl.init(run_keys(s).irl,
                         widths.init_rbf(expert, k, m, s, k_max=3, standardiser=std),
                         pipeline.run_hparams(rc, m == "learned"))
        for m, k, s in runs.configurations(cfg)
    ])
    _, chunked = pipeline.run_epochs(machine.irl.step, states, expert, rc.epochs,
                                     chunk_size)
    np.testing.assert_allclose(chunked["gap"], res["metrics"]["gap"], rtol=2e-3, atol=1e-6)


# ------------------------------------------------------------- --methods
TINY = ["--epochs", "2", "--ppo-updates", "3", "--eval-episodes", "2", "--quiet"]


@pytest.fixture(scope="module")
def methods_sweep(demo_file, tmp_path_factory):
    # small_sweep's rbf configurations (the same compiled programs) beside poly and bc.
    out = tmp_path_factory.mktemp("methods")
    args = ["--env", "CartPole-v1", "--demos", demo_file, "--k", "2,3",
            "--width-methods", "cluster,learned", "--seeds", "2", "--no-baseline",
            "--methods", "rbf,poly,bc", "--out", str(out), *TINY]
    cfg = sweep.config_from_args(sweep.build_parser().parse_args(args))
    return out, runs.sweep(cfg, progress=False)


def test_methods_give_a_row_each_over_every_seed(methods_sweep, small_sweep):
    out, res = methods_sweep
    rows = res["rows"]
    assert [r["method"] for r in rows] == ["cluster"] * 2 + ["learned"] * 2 + [
        "polynomial", "bc"]
    for a, b in zip(rows[:4], small_sweep[1]["rows"], strict=True):  # rbf as before
        assert a["return_mean"] == pytest.approx(b["return_mean"])
        assert a["gap_mean"] == pytest.approx(b["gap_mean"], rel=1e-5)
    for r, m in zip(rows[4:], ("poly", "bc"), strict=True):
        assert r["k"] is None and len(r["seed_returns"]) == 2
        assert res["method_metrics"][m]["returns"].shape == (2, 2)  # seeds x episodes
        assert r["return_mean"] == pytest.approx(np.mean(r["seed_returns"]))
    assert res["method_metrics"]["bc"]["loss"].shape == (2, 2)  # epochs x seeds
    csv_rows = open(out / "table.csv").read().splitlines()
    assert csv_rows[-1].startswith("bc,,,,,") and csv_rows[-2].startswith("polynomial,,,")
    assert "| BC | — | — |" in open(out / "table.md").read()
    assert json.load(open(out / "config.json"))["methods"] == ["rbf", "poly", "bc"]
    assert "bc/returns" in np.load(out / "metrics.npz").files
    assert res["table_i"]["configurations"] == 8 + 2 * 2


def test_method_row_equals_single_run(methods_sweep, demo_file, tmp_path):
    # Seed 1 of the sweep's BC row (both seeds in one vmapped program) against
    # `jaxirl.train --method bc --seed 1` alone.
    _, res = methods_sweep
    out = tmp_path / "bc"
    assert train.main(["--env", "CartPole-v1", "--demos", demo_file, "--method", "bc", "--seed", "1",
                       "--out", str(out), "--no-controls", *TINY]) == 0
    row = json.load(open(out / "table_row.json"))
    ret, sweep_ret = row["returns"]["bc_policy"], res["method_metrics"]["bc"]["returns"]
    assert ret["mean"] == pytest.approx(sweep_ret[1].mean())
    assert ret["std"] == pytest.approx(sweep_ret[1].std())
    single = [json.loads(x) for x in open(out / "metrics.jsonl")]
    for e, r in enumerate(single):
        for k in ("loss", "nll", "rollout_return"):
            np.testing.assert_allclose(res["method_metrics"]["bc"][k][e, 1], r[k],
                                       rtol=2e-3, atol=1e-5, err_msg=k)


def test_methods_argument(demo_file, capsys):
    # An unknown name: one line naming the valid ones, before any work.
    assert sweep.main(["--env", "CartPole-v1", "--demos", demo_file, "--methods", "rbf,foo", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == ("error: unknown method 'foo'; valid methods: rbf, poly, gail, airl, "
                   "bc, nearest, pwil"), err
    # 'all', and jaxirl.train's default epochs (twice the environment's for gail, airl).
    args = sweep.build_parser().parse_args(["--env", "CartPole-v1", "--methods", "all"])
    cfg = sweep.config_from_args(args)
    assert cfg.methods == methods.method_names()
    e = cfg.run.epochs
    assert cfg.method_epochs == {"rbf": e, "poly": e, "gail": 2 * e, "airl": 2 * e,
                                 "bc": e, "nearest": e, "pwil": e}
    assert runs.method_config(cfg, "gail").epochs == 2 * e
    assert sweep.config_from_args(sweep.build_parser().parse_args([])).methods == ("rbf",)


@pytest.mark.slow
def test_four_cpu_devices_give_the_same_numbers(small_sweep, demo_file, tmp_path):
    # The same sweep in a process with four CPU devices: the configuration axis is
    # sharded over a Mesh of all four (checked on the step's output), and every gap
    # matches the one-device sweep.
    cfg, res = small_sweep
    code = (
        "import json, sys, numpy as np\n"
        "import jax, jaxirl\n"
        "from jaxirl import pipeline, runs, widths\n"
        "from jaxirl.families import RBF\n"
        "from jaxirl.run_config import RunConfig\n"
        "assert len(jax.devices()) == 4, jax.devices()\n"
        # the gaps do not depend on the controls: the child skips them
        f"rc = RunConfig(env='CartPole-v1', demos={demo_file!r}, out='unused', "
        f"**{dict(SETTINGS, controls=False)!r}).resolved()\n"
        f"cfg = runs.SweepConfig(run=rc, ks=(2, 3), width_methods=('cluster', 'learned'),"
        f" seeds=2, out={str(tmp_path)!r})\n"
        "r = runs.sweep(cfg, progress=False)\n"
        "machine = pipeline.make_machine(rc, RBF)\n"
        "expert = pipeline.load_data(rc).expert_obs\n"
        "s = machine.irl.init(jax.random.key(0), widths.init_rbf(expert, 3, 'cluster', 0),"
        " pipeline.run_hparams(rc, False))\n"
        "final, _ = pipeline.run_epochs(machine.irl.step, pipeline.stack([s] * 8), expert, 1)\n"
        "sh = final.epoch.sharding\n"
        "assert len(sh.device_set) == 4 and not sh.is_fully_replicated, sh\n"
        "assert r['table_i']['devices'] == 4\n"
        "print(json.dumps(r['metrics']['gap'].tolist()))\n"
    )
    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4").strip()
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    gaps = np.asarray(json.loads(proc.stdout.strip().splitlines()[-1]))
    np.testing.assert_allclose(gaps, res["metrics"]["gap"], rtol=2e-3, atol=1e-6)
