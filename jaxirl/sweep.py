"""Vmapped sweeps over K, width methods and seeds: one compiled IRL step for them all.

    python -m jaxirl.sweep --env Pendulum-v1 --k 2,3,4,5 --width-methods all --seeds 3

Every configuration (width method x K x seed) becomes one ``IRLState``: centres padded
to the largest K with a mask, each width method's initial widths and gradient mask in
its parameters and ``Hparams``. The states are stacked into one pytree and trained by
``jax.vmap`` of the same ``irl_step`` a single run uses; with several devices the
configuration axis is sharded over a ``jax.sharding.Mesh`` (``jit`` propagates the
``NamedSharding``), on one device it runs as is. ``chunk_size`` bounds memory by
training the configurations in equal chunks (one compiled shape); a chunk of one runs
the unbatched step, the program a single run compiles. The polynomial
baseline runs alongside (vmapped over seeds). Then a fresh policy is trained on each
final reward (the same compiled step, frozen) and evaluated in gymnasium.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import functools
import io
import os
import sys
import time
from typing import Any

import numpy as np

from jaxirl import train as train_mod


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """A sweep: the run settings shared by all configurations, and what varies."""

    run: train_mod.RunConfig
    ks: tuple[int, ...]
    width_methods: tuple[str, ...]
    seeds: int = 3
    chunk_size: int | None = None
    out: str = "sweeps/sweep"


@functools.lru_cache(maxsize=None)
def _programs():
    """Jitted stack / split / merge of state pytrees: one compiled program each, where
    eager ``jnp`` calls leaf by leaf would compile (and dispatch) one per leaf shape."""
    import jax
    import jax.numpy as jnp

    def stack(trees):
        return jax.tree.map(lambda *x: jnp.stack(x), *trees)

    def split(tree, chunk, n_pad):  # pad with copies of the last row, then cut in chunks
        def pad(x):
            return jnp.concatenate([x, jnp.repeat(x[-1:], n_pad - x.shape[0], 0)])

        tree = jax.tree.map(pad, tree)
        return tuple(jax.tree.map(lambda x: x[i : i + chunk], tree)
                     for i in range(0, n_pad, chunk))

    def merge(chunks, n):
        return jax.tree.map(lambda *x: jnp.concatenate(x)[:n], *chunks)

    return (jax.jit(stack), jax.jit(split, static_argnums=(1, 2)),
            jax.jit(merge, static_argnums=1))


def _stack(trees):
    """A list of pytrees stacked along a new leading axis."""
    return _programs()[0](list(trees))


def _index(tree, i):
    import jax

    return jax.tree.map(lambda x: x[i], tree)


def configurations(cfg: SweepConfig) -> list[tuple[str, int, int]]:
    """``(width_method, K, seed)`` of every configuration, in table order."""
    return [(m, k, s) for m in cfg.width_methods for k in cfg.ks for s in range(cfg.seeds)]


def _sharding(n: int):
    """``(NamedSharding over the config axis, replicated sharding)`` or Nones."""
    import jax
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    devices = jax.devices()
    if len(devices) < 2:
        return None, None
    mesh = Mesh(np.array(devices), ("config",))
    return NamedSharding(mesh, PartitionSpec("config")), NamedSharding(mesh, PartitionSpec())


@functools.lru_cache(maxsize=16)
def chunk_step(step, chunk: int):
    """The jitted step of a chunk of ``chunk`` stacked states, built once per step and size.

    ``jax.jit(jax.vmap(step, (0, None)))``; a chunk of one runs the unbatched step inside
    (the states' leading axis squeezed off and put back in the same program), which is
    what a single ``jaxirl.train`` run compiles: on XLA:CPU the vmapped program takes
    20-40% longer to compile, even over a batch of one.
    """
    import jax

    if chunk > 1:
        return jax.jit(jax.vmap(step, (0, None)))

    def one_config_step(states, expert_obs):
        state, metrics = step(_index(states, 0), expert_obs)
        return jax.tree.map(lambda x: x[None], (state, metrics))

    return jax.jit(one_config_step)


def run_stacked(step, states, expert_obs, epochs: int, chunk_size: int | None = None,
                progress=None):
    """Trains stacked states ``epochs`` times, chunk by chunk, through one compiled step.

    Args:
      step: the pure, unbatched ``irl_step(state, expert_obs) -> (state, metrics)``.
      states: ``IRLState`` stacked over configurations (leading axis N).
      expert_obs: ``[n, d]`` expert states (shared by all configurations).
      epochs: IRL epochs.
      chunk_size: configurations per call (None: all at once). Rounded up to a multiple
        of the device count; the last chunk is padded with copies of the last
        configuration, so every call has the same shape and the step compiles once.
      progress: a tqdm-like bar updated once per epoch, or None.

    Returns:
      ``(final states, metrics)``: metrics a dict of ``[epochs, N, ...]`` arrays.
    """
    import jax
    import jax.numpy as jnp

    _, split, merge = _programs()
    n = int(jax.tree.leaves(states)[0].shape[0])
    n_dev = len(jax.devices())
    chunk = min(chunk_size or n, n)
    chunk = -(-chunk // n_dev) * n_dev  # a multiple of the device count
    n_pad = -(-n // chunk) * chunk
    shard, replicated = _sharding(chunk)
    expert = jnp.asarray(expert_obs)
    if replicated is not None:
        expert = jax.device_put(expert, replicated)
    chunks = [states] if n_pad == n == chunk else list(split(states, chunk, n_pad))
    if shard is not None:
        chunks = [jax.device_put(c, shard) for c in chunks]
    fn = chunk_step(step, chunk)
    history = []
    for _ in range(epochs):
        ms = []
        for j, c in enumerate(chunks):
            chunks[j], m = fn(c, expert)
            ms.append(m)
        history.append(jax.tree.map(lambda *x: np.concatenate(x)[:n], *jax.device_get(ms)))
        if progress is not None:
            progress.update(1)
    final = chunks[0] if len(chunks) == 1 and n_pad == n else merge(tuple(chunks), n)
    metrics = {k: np.stack([h[k] for h in history]) for k in history[0]}
    return final, metrics


def _eval_policies(env_name, static, ppo_states, n, episodes):
    """Gymnasium returns ``[n, episodes]`` of stacked policies (one compiled policy).

    Episode seeds as ``jaxirl.train`` evaluates a fresh policy (10_002 on), so a
    configuration's return compares with a single run's.
    """
    import jax
    import jax.numpy as jnp

    from envs.gymnasium_adapter import evaluate_policy
    from jaxirl import ppo

    fn = jax.jit(ppo.make_policy(env_name, static.ppo, True))
    # Sliced on the host (no per-leaf compiles), then put on the device once per policy,
    # not with every call of the episode loop.
    params, obs_norm = jax.device_get((ppo_states.params, ppo_states.obs_norm))
    out = []
    for i in range(n):
        pp = jax.device_put(ppo.PolicyParams(_index(params, i), _index(obs_norm, i)))
        out.append(
            evaluate_policy(
                env_name, lambda o, pp=pp: np.asarray(fn(pp, jnp.asarray(o))), episodes,
                seed=10_000 + 2,
            )
        )
    return np.stack(out)


def _fresh_states(machine, rc, rewards, seeds):
    """Stacked states of fresh policies on fixed ``rewards`` (stacked, on the host):
    configuration i with the key ``jaxirl.train`` gives seed ``seeds[i]``'s fresh policy."""
    import jax

    from jaxirl.irl import frozen

    hp = frozen(train_mod.run_hparams(rc, False))
    return _stack([
        machine.init(jax.random.split(jax.random.key(s + 1), 4)[0], _index(rewards, i), hp)
        for i, s in enumerate(seeds)
    ])


def run_sweep(cfg: SweepConfig, progress: bool = True, log=print) -> dict[str, Any]:
    """Runs a sweep and writes its directory; returns the rows and Table I summary."""
    import jax
    from tqdm.auto import tqdm

    from jaxirl import bandit, checks, demos, evaluation, widths
    from jaxirl.checkpoint import atomic_write_bytes, atomic_write_json

    t0 = time.perf_counter()
    rc = cfg.run
    demo = train_mod.load_or_make_demos(rc, log)
    expert_obs = demos.expert_states(demo).astype(np.float32)
    for m in cfg.width_methods:
        if m not in widths.WIDTH_METHODS:
            raise train_mod.UserError(
                f"unknown width method {m!r}; valid methods: {', '.join(widths.WIDTH_METHODS)}"
            )
    n_distinct = checks.n_distinct_rows(expert_obs)
    for k in checks.check_candidates(cfg.ks):
        checks.check_k(k, n_distinct)
    if cfg.seeds < 1:
        raise train_mod.UserError("--seeds must be >= 1")
    os.makedirs(cfg.out, exist_ok=True)
    bres = bandit.select_k(expert_obs, cfg.ks, rc.bandit_trials, rc.seed)
    sil = dict(zip([int(a) for a in bres.arms], [float(x) for x in bres.means]))

    machine, _, static = train_mod.make_machine(rc)
    confs = configurations(cfg)
    k_max = max(cfg.ks)
    states = []
    for method, k, seed in confs:
        params = widths.init_rbf(
            expert_obs, k, method, seed, k_max=k_max, coverage=cfg.run.coverage
        )
        hp = train_mod.run_hparams(rc, method == "learned")
        states.append(machine.init(jax.random.key(seed), params, hp))
    stacked = _stack(states)
    n = len(confs)
    bar = tqdm(total=2 * rc.epochs, desc=f"sweep x{n}", disable=not progress)
    final, metrics = run_stacked(machine.step, stacked, expert_obs, rc.epochs, cfg.chunk_size, bar)
    t_irl = time.perf_counter() - t0
    final_rewards = jax.device_get(final.reward_params)
    fresh_init = _fresh_states(machine, rc, final_rewards, [s for _, _, s in confs])
    fresh, _ = run_stacked(machine.step, fresh_init, expert_obs, rc.epochs, cfg.chunk_size, bar)
    bar.close()
    returns = _eval_policies(rc.env, static, fresh.ppo_state, n, rc.eval_episodes)
    trans = train_mod._transitions(demo)
    agree = [
        evaluation.reward_agreement(rc.env, _index(final_rewards, i), expert_obs,
                                    trans, seed=rc.seed)
        for i in range(n)
    ]
    rows = []
    for method in cfg.width_methods:
        for k in cfg.ks:
            idx = [i for i, c in enumerate(confs) if c[0] == method and c[1] == k]
            gaps = metrics["gap"][-1, idx]
            rets = returns[idx].mean(1)
            rows.append(_row(method, k, sil.get(k), gaps, rets, [agree[i] for i in idx]))
    base = None
    if rc.baseline:
        poly = widths.init_poly(expert_obs)
        pstates = _stack([
            machine.init(jax.random.key(s), poly, train_mod.run_hparams(rc, False))
            for s in range(cfg.seeds)
        ])
        pfinal, pmetrics = run_stacked(machine.step, pstates, expert_obs, rc.epochs, None)
        poly_rewards = jax.device_get(pfinal.reward_params)
        pfresh_init = _fresh_states(machine, rc, poly_rewards, range(cfg.seeds))
        pfresh, _ = run_stacked(machine.step, pfresh_init, expert_obs, rc.epochs, None)
        prets = _eval_policies(rc.env, static, pfresh.ppo_state, cfg.seeds,
                               rc.eval_episodes).mean(1)
        pagree = [
            evaluation.reward_agreement(rc.env, _index(poly_rewards, i),
                                        expert_obs, trans, seed=rc.seed)
            for i in range(cfg.seeds)
        ]
        base = _row("polynomial", None, None, pmetrics["gap"][-1], prets, pagree)
        base["gap_curve"] = pmetrics["gap"].mean(1).tolist()
        rows.append(base)
    best_k = int(bres.best_k)
    ref_method = "learned" if "learned" in cfg.width_methods else cfg.width_methods[0]
    ref_row = next(r for r in rows if r["method"] == ref_method and r["k"] == best_k)
    table_i = {
        "env": rc.env,
        "best_k": best_k,
        "silhouette": float(bres.best_mean),
        "final_gap": ref_row["gap_mean"],
        "method": ref_method,
        "expert_return": demo.metadata.get("expert_mean_return"),
        "bandit": bres.to_dict(),
        "configurations": n,
        "devices": len(jax.devices()),
        "wall_s": round(time.perf_counter() - t0, 1),
        "irl_wall_s": round(t_irl, 1),
    }
    curves = {}
    for method in cfg.width_methods:
        idx = [i for i, c in enumerate(confs) if c[0] == method and c[1] == best_k]
        curves[f"{method} (K={best_k})"] = metrics["gap"][:, idx].mean(1)
    if base is not None:
        curves["polynomial"] = base["gap_curve"]
    from jaxirl import plots

    plots.plot_gap(curves, os.path.join(cfg.out, "gaps.png"), f"{rc.env}: gap per width method")
    md = format_markdown(rows, rc, cfg.seeds)
    atomic_write_bytes(os.path.join(cfg.out, "table.md"), md.encode())
    atomic_write_bytes(os.path.join(cfg.out, "table.csv"), _csv(rows).encode())
    atomic_write_json(os.path.join(cfg.out, "table_i.json"), table_i)
    np.savez(os.path.join(cfg.out, "metrics.npz"), **{k: np.asarray(v) for k, v in metrics.items()})
    atomic_write_json(os.path.join(cfg.out, "config.json"), {
        "run": rc.to_dict(), "ks": list(cfg.ks), "width_methods": list(cfg.width_methods),
        "seeds": cfg.seeds, "chunk_size": cfg.chunk_size,
        "configurations": [list(c) for c in confs],
    })
    return {"rows": rows, "table_i": table_i, "metrics": metrics, "markdown": md}


def _ms(x):
    x = [v for v in x if v is not None]
    if not x:
        return None, None
    return float(np.mean(x)), float(np.std(x))


def _row(method, k, silhouette, gaps, rets, agree):
    g, gs = _ms(list(np.asarray(gaps, float)))
    r, rs = _ms(list(np.asarray(rets, float)))
    out = {"method": method, "k": k, "silhouette": silhouette, "gap_mean": g, "gap_std": gs,
           "return_mean": r, "return_std": rs}
    for key in ("corr_expert", "corr_grid", "epic"):
        out[key] = _ms([a[key] for a in agree])[0]
    return out


def _fmt(x, f="{:.3f}"):
    return "—" if x is None else f.format(x)


def format_markdown(rows, rc, seeds) -> str:
    head = (
        f"{rc.env}: {seeds} seeds per configuration, {rc.epochs} IRL epochs; return = "
        f"fresh PPO on the final reward, true return over {rc.eval_episodes} gymnasium "
        "episodes (mean ± std over seeds)\n\n"
        "| features | width method | K | silhouette | final gap | return | corr (expert) "
        "| corr (grid) | EPIC |\n|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for r in rows:
        feat = "polynomial" if r["method"] == "polynomial" else "RBF"
        lines.append(
            f"| {feat} | {'—' if feat != 'RBF' else r['method']} | {_fmt(r['k'], '{}')} | "
            f"{_fmt(r['silhouette'], '{:.4f}')} | {_fmt(r['gap_mean'], '{:.4f}')} ± "
            f"{_fmt(r['gap_std'], '{:.4f}')} | {_fmt(r['return_mean'], '{:.1f}')} ± "
            f"{_fmt(r['return_std'], '{:.1f}')} | {_fmt(r['corr_expert'])} | "
            f"{_fmt(r['corr_grid'])} | {_fmt(r['epic'])} |"
        )
    return head + "\n".join(lines) + "\n"


def _csv(rows) -> str:
    buf = io.StringIO()
    keys = ["method", "k", "silhouette", "gap_mean", "gap_std", "return_mean", "return_std",
            "corr_expert", "corr_grid", "epic"]
    w = csv.DictWriter(buf, keys, extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow(r)
    return buf.getvalue()


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m jaxirl.sweep",
        description="Sweep K x width methods x seeds in one vmapped, compiled IRL step.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    a = p.add_argument
    a("--env", default="Pendulum-v1")
    a("--k", default=None, help="K values, comma-separated (default: the env's candidates)")
    a("--width-methods", default="all", help="comma-separated, or 'all'")
    a("--seeds", type=int, default=3)
    a("--epochs", type=int, help="IRL epochs (env default)")
    a("--ppo-updates", type=int, help="PPO updates per IRL epoch (env default)")
    a("--lr", type=float, default=1.0, help="step size of the reward weights")
    a("--coverage", type=float, default=0.5,
      help="width floor as a fraction of the nearest-centre distance (0: raw methods)")
    a("--eval-episodes", type=int, default=100)
    a("--chunk-size", type=int, help="configurations per vmapped call (bounds memory)")
    a("--no-baseline", dest="baseline", action="store_false")
    a("--demos", help="demonstrations file (default: the cached expert's)")
    a("--seed", type=int, default=0, help="seed of the demonstrations and the bandit")
    a("--out", help="sweep directory (default sweeps/<env>)")
    a("--cache-dir")
    a("--quiet", action="store_true")
    return p


def main(argv=None) -> int:
    from jaxirl import widths

    args = build_parser().parse_args(argv)
    try:
        rc = train_mod.RunConfig(
            env=args.env, demos=args.demos, epochs=args.epochs, ppo_updates=args.ppo_updates,
            eval_episodes=args.eval_episodes, baseline=args.baseline, seed=args.seed,
            lr=args.lr, coverage=args.coverage,
            cache_dir=args.cache_dir, out="unused",
        ).resolved()
        try:
            ks = tuple(int(k) for k in args.k.split(",")) if args.k else rc.k_candidates
        except ValueError:
            raise train_mod.UserError(f"--k must be comma-separated integers, got {args.k!r}") from None
        methods = (widths.WIDTH_METHODS if args.width_methods == "all"
                   else tuple(m.strip() for m in args.width_methods.split(",")))
        out = args.out or os.path.join("sweeps", args.env.replace("/", "-"))
        cfg = SweepConfig(run=rc, ks=ks, width_methods=methods, seeds=args.seeds,
                          chunk_size=args.chunk_size, out=out)
        res = run_sweep(cfg, progress=not args.quiet)
    except (train_mod.UserError, ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(res["markdown"])
    t = res["table_i"]
    print(f"Table I: best K {t['best_k']} (bandit), silhouette {t['silhouette']:.4f}, "
          f"final gap {t['final_gap']:.4f} ({t['method']}); {t['configurations']} "
          f"configurations on {t['devices']} device(s) in {t['wall_s']:.0f} s")
    print(f"sweep directory: {cfg.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
