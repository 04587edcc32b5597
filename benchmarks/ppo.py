"""PPO wall-clock benchmark: jaxirl.ppo (default configs) against SB3 / rl-zoo.

    python benchmarks/ppo.py [--repeats 3] [--envs CartPole-v1,Pendulum-v1] [--seed 0]
                             [--json FILE]

For each environment and repeat (interleaved: env A, env B, env A, ...), one full
expert run of ``ppo.default_config(env)``: compile time (``lower().compile()`` after
``jax.clear_caches()``), training wall time (warm call, ``block_until_ready``),
training steps per second, the in-training time to the target (compile plus the
fraction of training until the mean true return of the episodes finished in the last
``--window`` updates first reaches it; stochastic policy), and the greedy policy's mean
return over 100 episodes in the gymnasium original at the end (the check that counts).
Medians over repeats. Targets: CartPole-v1 500, Pendulum-v1 -150.

Where ``stable_baselines3`` is importable, the same for SB3 PPO with rl-zoo's tuned
hyperparameters (1e5 steps, gymnasium envs, CPU) side by side, with ratios; otherwise a
line says so and quotes reference figures measured on this kind of machine.
``--json FILE`` also writes every repeat's figures (a repeat is a seed) with the
command, commit, versions, device and date.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import platform
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
# Compile times are part of what is measured: no persistent compilation cache.
os.environ.setdefault("JAXIRL_COMPILE_CACHE", "0")

import jax
import numpy as np

from benchmarks.provenance import provenance, write_json
from envs import gymnasium_adapter
from jaxirl import ppo
from jaxirl.evaluation import as_numpy_policy

TARGETS = {"CartPole-v1": 500.0, "Pendulum-v1": -150.0, "seals/CartPole-v0": 500.0}
SB3_REFERENCE = {"CartPole-v1": 27.0, "Pendulum-v1": 48.0}  # s per 1e5 steps
SB3_STEPS = 100_000


def run_jax(env_name: str, seed: int, window: int) -> dict:
    cfg = ppo.default_config(env_name)
    init, train = ppo.make_ppo(env_name, cfg)

    def run(key):
        state, metrics = train(init(key), None)
        return state, metrics["episode_return"], metrics["episodes"]

    jax.clear_caches()
    key = jax.random.key(seed)
    t0 = time.perf_counter()
    compiled = jax.jit(run).lower(key).compile()
    t_compile = time.perf_counter() - t0
    t0 = time.perf_counter()
    state, ret, n = jax.block_until_ready(compiled(key))
    t_train = time.perf_counter() - t0
    ret, n = np.asarray(ret, np.float64), np.asarray(n, np.float64)
    # Mean return of the episodes finished in the last `window` updates.
    csum = np.cumsum(np.concatenate([[0.0], ret * n]))
    ccnt = np.cumsum(np.concatenate([[0.0], n]))
    u = np.arange(1, len(ret) + 1)
    lo = np.maximum(u - window, 0)
    cnt = ccnt[u] - ccnt[lo]
    running = np.where(cnt > 0, (csum[u] - csum[lo]) / np.maximum(cnt, 1), -np.inf)
    hit = np.nonzero(running >= TARGETS[env_name] - 1e-6)[0]
    t_target = (
        t_compile + t_train * (hit[0] + 1) / len(ret) if hit.size else float("nan")
    )
    t0 = time.perf_counter()
    policy = as_numpy_policy(env_name, cfg, state)
    returns = gymnasium_adapter.evaluate_policy(env_name, policy, 100, seed=10_000)
    t_eval = time.perf_counter() - t0
    return {
        "steps": cfg.total_steps,
        "compile": t_compile,
        "train": t_train,
        "total": t_compile + t_train,
        "sps": cfg.total_steps / t_train,
        "t_target": t_target,
        "final_running": float(running[-1]),
        "eval": float(returns.mean()),
        "eval_std": float(returns.std()),
        "eval_s": t_eval,
    }


def run_sb3(env_name: str, seed: int) -> dict:
    """SB3 PPO with rl-zoo's hyperparameters (``hyperparams/ppo.yml``), 1e5 steps."""
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    def lin(x):
        return lambda f: f * x

    if env_name == "CartPole-v1":
        venv = make_vec_env(env_name, n_envs=8, seed=seed)
        kw = {
            "n_steps": 32, "batch_size": 256, "gae_lambda": 0.8, "gamma": 0.98,
            "n_epochs": 20, "ent_coef": 0.0, "learning_rate": lin(1e-3),
            "clip_range": lin(0.2),
        }  # fmt: skip
    else:
        venv = VecNormalize(make_vec_env(env_name, n_envs=4, seed=seed), gamma=0.9)
        kw = {
            "n_steps": 1024, "gae_lambda": 0.95, "gamma": 0.9, "n_epochs": 10,
            "ent_coef": 0.0, "learning_rate": 1e-3, "clip_range": 0.2,
            "use_sde": True, "sde_sample_freq": 4,
        }  # fmt: skip
    model = PPO("MlpPolicy", venv, seed=seed, device="cpu", verbose=0, **kw)
    t0 = time.perf_counter()
    model.learn(SB3_STEPS)
    t_train = time.perf_counter() - t0
    env = gym.make(env_name)
    rets = []
    for i in range(20):
        obs, _ = env.reset(seed=10_000 + i)
        done, total = False, 0.0
        while not done:
            if isinstance(venv, VecNormalize):
                obs_in = venv.normalize_obs(obs)
            else:
                obs_in = obs
            act, _ = model.predict(obs_in, deterministic=True)
            obs, r, term, trunc, _ = env.step(act)
            total += float(r)
            done = term or trunc
        rets.append(total)
    return {"train": t_train, "sps": SB3_STEPS / t_train, "eval": float(np.mean(rets))}


def _med(rows: list[dict], k: str) -> float:
    vals = [r[k] for r in rows if np.isfinite(r[k])]
    return statistics.median(vals) if vals else float("nan")


def _fmt(x: float, nd: int = 1) -> str:
    return "n/a" if not np.isfinite(x) else f"{x:.{nd}f}"


def _write(args, argv, rows: dict[str, list[dict]], sb3: dict[str, list[dict]]) -> None:
    """Every repeat's figures (non-finite ones, a target never reached, as null)."""
    if args.json:
        write_json(args.json, {
            "benchmark": "ppo", "window": args.window, "eval_episodes": 100,
            "results": [{"env": n, "target": TARGETS[n],
                         "runs": [{"seed": args.seed + r, **x} for r, x in enumerate(rs)],
                         "sb3": [{"seed": args.seed + r, **x}
                                 for r, x in enumerate(sb3.get(n, []))]}
                        for n, rs in rows.items()],
            "sb3_steps": SB3_STEPS, **provenance("benchmarks/ppo.py", argv)})


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--envs", default="CartPole-v1,Pendulum-v1")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--window", type=int, default=5, help="updates in the running mean")
    p.add_argument("--json", help="also write every repeat's figures here")
    args = p.parse_args(argv)
    names = [n.strip() for n in args.envs.split(",") if n.strip()]
    for n in names:
        if n not in TARGETS:
            print(f"error: unknown environment {n!r}", file=sys.stderr)
            return 2
    rows: dict[str, list[dict]] = {n: [] for n in names}
    for r in range(args.repeats):
        for n in names:
            res = run_jax(n, args.seed + r, args.window)
            rows[n].append(res)
            print(
                f"# repeat {r} {n}: compile {res['compile']:.1f} s, train "
                f"{res['train']:.1f} s, gymnasium {res['eval']:.1f} +- "
                f"{res['eval_std']:.1f}",
                file=sys.stderr,
                flush=True,
            )
    _print_table(args, names, rows)
    return _compare_sb3(args, argv, names, rows)


def _print_table(args, names: list[str], rows: dict[str, list[dict]]) -> None:
    """The medians of every environment's repeats, as a markdown table."""
    dev = jax.devices()[0]
    print(
        f"jaxirl.ppo, jax {jax.__version__}, {dev.platform} ({dev.device_kind}), "
        f"{os.cpu_count()} CPUs, {platform.python_implementation()} "
        f"{platform.python_version()}; medians over {args.repeats} interleaved "
        f"repeats (seeds {args.seed}..{args.seed + args.repeats - 1})\n"
    )
    print(
        "| env | target | steps | compile s | train s | compile+train s | steps/s "
        "| in-training time to target s | gymnasium return (100 ep, greedy) "
        "| target met |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for n in names:
        rs = rows[n]
        evals = ", ".join(f"{x['eval']:.1f}" for x in rs)
        met = sum(x["eval"] >= TARGETS[n] - 1e-6 for x in rs)
        hits = sum(np.isfinite(x["t_target"]) for x in rs)
        cells = [
            n,
            f"{TARGETS[n]:g}",
            f"{rs[0]['steps']:,}",
            _fmt(_med(rs, "compile")),
            _fmt(_med(rs, "train")),
            _fmt(_med(rs, "total")),
            f"{_med(rs, 'sps'):,.0f}",
            f"{_fmt(_med(rs, 't_target'))} ({hits}/{len(rs)})",
            f"{_fmt(_med(rs, 'eval'))} [{evals}]",
            f"{met}/{len(rs)}",
        ]
        print("| " + " | ".join(cells) + " |")
    print()


def _compare_sb3(args, argv, names: list[str], rows: dict[str, list[dict]]) -> int:
    """stable-baselines3 side by side where installed (else its reference
    figures); writes ``--json``."""
    if importlib.util.find_spec("stable_baselines3") is None:
        refs = ", ".join(f"{n} ~{s:.0f} s" for n, s in SB3_REFERENCE.items())
        print(
            "stable-baselines3 is not installed: no side-by-side run. Reference "
            f"figures, SB3 PPO with rl-zoo hyperparameters for 1e5 steps: {refs}."
        )
        for n in names:
            if n in SB3_REFERENCE:
                jt = _med(rows[n], "total")
                sps = _med(rows[n], "sps")
                print(
                    f"- {n}: SB3 ~{1e5 / SB3_REFERENCE[n]:,.0f} steps/s vs "
                    f"{sps:,.0f} here ({sps / (1e5 / SB3_REFERENCE[n]):.0f}x); a whole "
                    f"expert run here ({jt:.1f} s, compile included) vs SB3's 1e5 "
                    f"steps: {SB3_REFERENCE[n] / jt:.1f}x faster"
                )
        _write(args, argv, rows, {})
        return 0
    print(
        "| env | SB3 train s (1e5 steps) | SB3 steps/s | SB3 return (20 ep) "
        "| jaxirl compile+train s | ratio SB3 / jaxirl wall | steps/s ratio |"
    )
    print("|---|---|---|---|---|---|---|")
    sb3: dict[str, list[dict]] = {}
    for n in names:
        if n not in SB3_REFERENCE:
            continue
        sb = sb3[n] = [run_sb3(n, args.seed + r) for r in range(args.repeats)]
        st, ss = _med(sb, "train"), _med(sb, "sps")
        jt, js = _med(rows[n], "total"), _med(rows[n], "sps")
        print(
            f"| {n} | {st:.1f} | {ss:,.0f} | {_med(sb, 'eval'):.1f} | {jt:.1f} "
            f"| {st / jt:.1f}x | {js / ss:.0f}x |"
        )
    _write(args, argv, rows, sb3)
    return 0


if __name__ == "__main__":
    sys.exit(main())
