"""The Benchmarks page's sections, each rendered from one results file
(``benchmarks/render.py``): what a run, a sweep, an environment step and PPO cost."""

from __future__ import annotations

import statistics

from benchmarks.render_common import Source, median, num, rate, ratio, table, worst

# ------------------------------------------------------------ cost benchmarks
def cold_run_page(src: Source, page_dir: str) -> str:
    r = src.rec
    med = {k: {m: median(x[m] for x in r[k]["runs"]) for m in ("wall_s", "programs")}
           for k in ("old", "new")}
    rows = [[f"old ({r['old'].get('ref', '?')}, `{r['old']['commit'][:7]}`)",
             num(med["old"]["wall_s"], 1), num(med["old"]["programs"], 0),
             ", ".join(num(x["wall_s"], 1) for x in r["old"]["runs"])],
            [f"new (`{r['new']['commit'][:7]}`)", num(med["new"]["wall_s"], 1),
             num(med["new"]["programs"], 0),
             ", ".join(num(x["wall_s"], 1) for x in r["new"]["runs"])],
            ["new / old", ratio(med["new"]["wall_s"], med["old"]["wall_s"]),
             ratio(med["new"]["programs"], med["old"]["programs"]), ""]]
    same = r.get("same_numbers", [])
    cmd = " ".join(["python -m jaxirl.train", *r.get("args", [])])
    return (
        "## A cold run, old code against new\n\n"
        f"`{cmd}` with an empty compilation cache, in fresh processes; medians of {len(r['new']['runs'])} "
        "interleaved repeats. The same numbers (metrics.jsonl, reward.msgpack, "
        f"returns) in {sum(same)} of {len(same)} repeats.\n\n"
        + table(["code", "wall s", "programs compiled", "wall s, each repeat"], rows)
        + "\n" + src.note(page_dir)
    )


def compile_cache_page(src: Source, page_dir: str) -> str:
    walls = src.rec["wall_s"]
    med = {k: median(v) for k, v in walls.items()}
    rows = [[k, num(med[k], 1), ratio(med[k], med.get("off")),
             ratio(med[k], med.get("cold")), ", ".join(num(x, 1) for x in walls[k])]
            for k in ("off", "cold", "warm") if k in walls]
    cmd = " ".join(["python -m jaxirl.train", *src.rec.get("args", [])])
    return (
        "## The persistent compilation cache\n\n"
        f"`{cmd}` with the cache off, cold (an empty folder) and warm; medians of "
        f"{src.rec.get('repeats', '?')} repeats.\n\n"
        + table(["compilation cache", "wall s", "/ cache off", "/ cold",
                 "wall s, each repeat"], rows)
        + "\n" + src.note(page_dir)
    )


def sweep_page(src: Source, page_dir: str) -> str:
    r = src.rec
    med = {}
    for g in r["results"]:
        reps = g["repeats"]
        med[g["n"], g["path"]] = {
            **{f: median(x[f] for x in reps) for f in ("wall", "compile", "run")},
            "compiles": reps[0].get("compiles"), "mib": reps[0].get("mib")}
    rows = []
    for (n, path), m in med.items():
        loop = med.get((n, "loop"), {}).get("wall")
        rows.append([str(n), r.get("labels", {}).get(path, path),
                     num(m["compiles"], 0), num(m["compile"], 2), num(m["run"], 2),
                     num(m["wall"], 2), ratio(loop, m["wall"]),
                     num(m["wall"] / n, 3), num(m["mib"], 0)])
    return (
        f"## A sweep against a loop ({r.get('env', '?')})\n\n"
        f"{r.get('epochs', '?')} IRL epochs x {r.get('ppo_updates', '?')} PPO updates "
        f"per configuration; medians of {r.get('repeats', '?')} interleaved repeats; "
        "\"loop / this\": the loop's wall over this path's.\n\n"
        + table(["N", "path", "compiles", "compile s", "run s", "wall s",
                 "loop / this", "per config s", "XLA peak MiB"], rows)
        + "\n" + src.note(page_dir)
    )


def envs_page(src: Source, page_dir: str) -> str:
    rows = []
    for g in src.rec["results"]:
        sps = {k: g["steps"] * g["batch"] / median(v) for k, v in g["seconds"].items()}
        ours, single = sps["jaxirl"], median(g.get("gym_steps_per_s") or [])
        vec = median(g.get("gym_vec_steps_per_s") or [])
        rows.append([g["env"], str(g["batch"]), rate(ours),
                     f"{num(g['compile_s']['jaxirl'], 2)} s", rate(sps.get("bare")),
                     ratio(ours, sps.get("bare")), rate(sps.get("gymnax")),
                     ratio(ours, sps.get("gymnax")), rate(single),
                     ratio(ours, single, 0), rate(vec), ratio(ours, vec)])
    gx = src.rec.get("gymnax")
    return (
        "## Environment steps per second\n\n"
        "Random actions under `lax.scan`, auto-reset on, every output consumed; "
        f"medians of {src.rec.get('repeats', '?')} interleaved repeats"
        + (f"; gymnax {gx}" if gx else "") + ".\n\n"
        + table(["env", "batch", "jaxirl steps/s", "jaxirl compile", "bare jnp",
                 "÷bare", "gymnax", "÷gymnax", "gymnasium (1 env)", "÷gym",
                 "gymnasium vector", "÷gym-vec"], rows)
        + "\n" + src.note(page_dir)
    )


def ppo_page(src: Source, page_dir: str) -> str:
    rows, sb3 = [], []
    for g in src.rec["results"]:
        rs, target = g["runs"], g["target"]
        met = sum(x["eval"] >= target - 1e-6 for x in rs)
        hits = sum(x.get("t_target") is not None for x in rs)
        rows.append([
            g["env"], f"{target:g}", f"{rs[0]['steps']:,}",
            num(median(x["compile"] for x in rs), 1),
            num(median(x["train"] for x in rs), 1),
            num(median(x["total"] for x in rs), 1),
            f"{median(x['sps'] for x in rs):,.0f}",
            f"{num(median(x.get('t_target') for x in rs), 1)} ({hits}/{len(rs)})",
            (f"{num(median(x['eval'] for x in rs), 1)} "
             f"[{', '.join(num(x['eval'], 1) for x in rs)}]"),
            f"{met}/{len(rs)}"])
        if g.get("sb3"):
            st = median(x["train"] for x in g["sb3"])
            jt = median(x["total"] for x in rs)
            sb3.append([g["env"], num(st, 1),
                        f"{median(x['sps'] for x in g['sb3']):,.0f}",
                        num(median(x["eval"] for x in g["sb3"]), 1), num(jt, 1),
                        ratio(st, jt, 1)])
    text = (
        "## PPO\n\n"
        "A whole expert run of `ppo.default_config(env)` per repeat (a repeat is a "
        "seed): medians over the repeats; the greedy policy's return over "
        f"{src.rec.get('eval_episodes', '?')} gymnasium episodes, each repeat in "
        "brackets.\n\n"
        + table(["env", "target", "steps", "compile s", "train s", "compile+train s",
                 "steps/s", "in-training time to target s", "gymnasium return",
                 "target met"], rows)
    )
    if sb3:
        text += ("\nstable-baselines3 PPO, rl-zoo's hyperparameters, "
                 f"{src.rec.get('sb3_steps', '?'):,} steps:\n\n"
                 + table(["env", "SB3 train s", "SB3 steps/s", "SB3 return",
                          "jaxirl compile+train s", "SB3 / jaxirl wall"], sb3))
    return text + "\n" + src.note(page_dir)


def brax_backends_page(src: Source, page_dir: str) -> str:
    r = src.rec
    calls = r["num_envs"] * r["num_steps"]
    rows = []
    for g in r["results"]:
        bs = {b["backend"]: b for b in g["backends"]}
        ref = bs.get(g.get("default_backend")) or next(iter(bs.values()))
        ref_rate = calls / median(ref["step_s"])
        for name, b in bs.items():
            rt, ret = calls / median(b["step_s"]), b["seed_returns"]
            rows.append([f"brax/{g['env']}", name, f"{rt:,.0f}", ratio(rt, ref_rate),
                         num(b["compile_s"], 1), num(b["train_s"], 1),
                         ratio(b["train_s"], ref["train_s"]),
                         num(statistics.fmean(ret), 1), worst(ret, 1)])
    return (
        "## brax backends\n\n"
        f"Steps/s of {r['num_envs']} environments x {r['num_steps']} random steps "
        f"(median of {r.get('repeats', '?')} repeats); {r.get('seeds', '?')} PPO "
        "experts at once per backend, their greedy returns over "
        f"{r.get('eval_episodes', '?')} episodes (mean of seeds, worst seed). Ratios "
        "against the environment's default backend.\n\n"
        + table(["env", "backend", "steps/s", "ratio", "compile s", "train s",
                 "ratio", "mean of seeds", "worst seed"], rows)
        + "\n" + src.note(page_dir)
    )


def imitation_page(src: Source, page_dir: str) -> str:
    rows = []
    for r in src.rec["results"]:
        norm = (r["return_greedy"] - r["random"]) / (r["expert"] - r["random"])
        rows.append([r["method"], f"{r['steps']:,}", num(r["train_s"], 0),
                     f"{num(r['return_stochastic'], 1)} ± {num(r['std_stochastic'], 1)}",
                     f"{num(r['return_greedy'], 1)} ± {num(r['std_greedy'], 1)}",
                     num(norm, 3), num(r["expert"], 1), num(r["random"], 1),
                     f"imitation {r.get('imitation', '?')}, torch {r.get('torch', '?')}"])
    return (
        f"## The imitation library's reference ({src.rec.get('env', '?')})\n\n"
        "Its GAIL and AIRL tutorial settings on jaxirl's demonstrations (seed "
        f"{src.rec.get('seed', '?')}); returns over {src.rec.get('episodes', '?')} "
        "episodes, mean ± std over episodes.\n\n"
        + table(["method", "env steps", "train s", "return, evaluate_policy",
                 "return, greedy", "normalised (greedy)", "expert", "random",
                 "versions"], rows)
        + "\n" + src.note(page_dir)
    )
