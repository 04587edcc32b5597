"""Sweeps: one vmapped step over stacked configurations, sharded over devices."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from jaxirl import pipeline, runs, train, widths
from jaxirl.families import RBF
from jaxirl.run_config import RunConfig, run_keys

SETTINGS = dict(epochs=2, ppo_updates=3, eval_episodes=2, baseline=False)


@pytest.fixture(scope="module")
def small_sweep(demo_file, tmp_path_factory):
    rc = RunConfig(demos=demo_file, out="unused", **SETTINGS).resolved()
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
    args = ["--demos", demo_file, "--out", str(out), "--k", "3", "--seed", "1",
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
    rc = cfg.run
    expert = pipeline.load_data(rc).expert_obs
    machine = pipeline.make_machine(rc, RBF)
    states = pipeline.stack([
        machine.irl.init(run_keys(s).irl, widths.init_rbf(expert, k, m, s, k_max=3),
                         pipeline.run_hparams(rc, m == "learned"))
        for m, k, s in runs.configurations(cfg)
    ])
    _, chunked = pipeline.run_epochs(machine.irl.step, states, expert, rc.epochs,
                                     chunk_size)
    np.testing.assert_allclose(chunked["gap"], res["metrics"]["gap"], rtol=2e-3, atol=1e-6)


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
        f"rc = RunConfig(demos={demo_file!r}, out='unused', **{SETTINGS!r}).resolved()\n"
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
