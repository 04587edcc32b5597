"""What a run or a sweep leaves on disk, and the text the commands print (host side).

A run directory (``python -m jaxirl.train``)::

    config.json       the resolved configuration
    provenance.json   the code and machine that made it (``jaxirl.provenance``)
    bandit.json       the bandit's history (when K was chosen by it)
    metrics.jsonl     one JSON line per IRL epoch, the reward parameters included
    checkpoint.msgpack                    the IRL state after the last finished epoch
    reward.msgpack, reward.json           the learned reward (``jaxirl.load_reward``)
    table_row.json    the report's Table I row and every return beside it
    *.png             gap per epoch, widths, reward progression, expert vs learned

A sweep directory (``python -m jaxirl.sweep``): ``table.md``, ``table.csv``,
``table_i.json``, ``metrics.npz``, ``config.json``, ``gaps.png``; with ``--methods``
beyond rbf, a row per method and its per-seed metrics and returns in ``metrics.npz`` as
``<method>/<name>``. Every file is written to a temporary file and renamed.
"""

from __future__ import annotations

import csv
import io
import json
import os
from typing import Any

import jax
import numpy as np
from flax import traverse_util

import envs
from jaxirl import plots
from jaxirl.checkpoint import (atomic_write_bytes, atomic_write_json, from_state,
                               state_dict)
from jaxirl.reward import on_states, reward

METRICS = "metrics.jsonl"


# --------------------------------------------------------------- metrics per epoch
def metrics_row(epoch: int, metrics: dict) -> dict:
    """One epoch's metrics (host arrays of one configuration) as a JSON-ready row."""
    out: dict[str, Any] = {"epoch": int(epoch)}
    for k, v in metrics.items():
        if k == "reward_params":
            v = state_dict(v)
        out[k] = jax.tree.map(lambda x: np.asarray(x).tolist(), v)
    return out


def row_reward_params(row: dict, template):
    """The reward parameters of a metrics row, restored into ``template``'s pytree."""
    restored = from_state(template, row["reward_params"])
    # reshaped: JSON drops the trailing axes of an empty array (``log_chol [K, 0, 0]``)
    return jax.tree.map(lambda t, x: np.asarray(x, t.dtype).reshape(np.shape(t)),
                        template, restored)


def read_metrics(run_dir: str) -> list[dict]:
    """The rows of ``run_dir``'s ``metrics.jsonl``, one dict an epoch ([] if none)."""
    path = os.path.join(run_dir, METRICS)
    if not os.path.exists(path):
        return []
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


def read_json(run_dir: str, name: str) -> dict | None:
    """``run_dir``'s JSON file ``name`` (None where it has none)."""
    path = os.path.join(run_dir, name)
    if not os.path.exists(path):
        return None
    with open(path) as f:
        return json.load(f)


def write_metrics(run_dir: str, history: list[dict]) -> None:
    """``history`` as ``run_dir``'s ``metrics.jsonl``, one JSON line a row (atomic)."""
    text = "".join(json.dumps(h) + "\n" for h in history)
    atomic_write_bytes(os.path.join(run_dir, METRICS), text.encode())


# ------------------------------------------------------------------ run figures
def write_run_figures(
    run_dir: str, cfg, k: int, history: list[dict], init_widths, baseline_gaps, expert_obs,
    template,
) -> None:
    """The run's figures: gap per epoch, widths, and, where the spec has a grid (and a
    state reward), the reward progression and expert vs learned on its slice."""
    spec = envs.get_spec(cfg.env)
    gaps = {f"RBF ({cfg.width_method}, K={k})": [h["gap"] for h in history]}
    if baseline_gaps is not None:
        gaps["polynomial baseline"] = baseline_gaps
    plots.plot_gap(gaps, os.path.join(run_dir, "gap.png"), spec.name)
    plots.plot_widths(
        np.asarray(init_widths)[:k], np.asarray(history[-1]["widths"])[:k],
        os.path.join(run_dir, "widths.png"), cfg.width_method,
    )
    write_reward_figures(run_dir, spec, cfg.epochs, history, template, expert_obs)


def write_reward_figures(
    run_dir: str, spec, epochs: int, history: list[dict], template, expert_obs,
    to_reward=lambda p: p,
) -> None:
    """Where the spec has a grid: the learned reward on its slice at three epochs
    (``reward_progression.png``) and, with a state reward, against the true one
    (``expert_vs_learned.png``). ``to_reward`` maps an epoch's stored parameters (shaped
    like ``template``) to the reward's (AIRL: its state reward ``g``); a reward of
    states and actions is drawn by its state part."""
    if spec.grid_ranges is None:  # nothing to draw the reward on
        return
    obs_slice = spec.obs_slice()[0]
    grid = obs_slice.shape[:2]
    flat = obs_slice.reshape(-1, obs_slice.shape[-1])
    on_flat = jax.jit(lambda p: reward(on_states(p), flat))
    epochs = min(int(epochs), len(history))  # a run that stopped on a plateau
    picks = sorted({1, max(1, epochs // 2), epochs})
    on_slice = [
        np.asarray(on_flat(to_reward(row_reward_params(history[e - 1], template))))
        .reshape(grid)
        for e in picks
    ]
    plots.plot_reward_progression(
        spec, on_slice, picks, os.path.join(run_dir, "reward_progression.png")
    )
    if spec.state_reward is None:
        return
    true_slice = np.asarray(jax.jit(spec.state_reward)(flat)).reshape(grid)
    plots.plot_expert_vs_learned(
        spec, true_slice, on_slice[-1], expert_obs,
        os.path.join(run_dir, "expert_vs_learned.png"),
    )


# ---------------------------------------------------------------- run summary
_POLICY_LABELS = {
    "expert": "expert",
    "irl_policy": "policy trained during the run",
    "learned_reward_policy": "fresh PPO on learned reward",
    "bc_policy": "behavioural cloning policy",
    "bias_control": "control: learned bias only",
    "flipped_bias_control": "control: learned bias negated",
    "random_control": "control: random state weights",
    "constant_control": "control: constant reward +1",  # rows made before the above
    "poly_baseline": "polynomial baseline (fresh PPO)",
    "still_policy": "still policy (no action)",
    "random_policy": "uniform random actions",
}


def _num(x, f="{:.4f}"):
    return "—" if x is None else f.format(x)


def _head(row: dict) -> str:
    """The summary's first line: the environment, the method, what it chose."""
    head = f"{row['env']}  {row['label']}"
    if row.get("width_method") is not None:
        head += (f" ({row['width_method']})  K={row['k']} ({row['k_source']})"
                 f"  silhouette={_num(row['silhouette'])}")
    if row.get("final_gap") is not None:
        head += f"  final gap={_num(row['final_gap'])}"
    return f"{head}  (scored: {row['scored_policy']})"


# What the scored policy must beat: the controls (the learned reward less what it
# learned) and the reference policy that does nothing.
REFERENCES = {
    "bias_control": "the learned bias alone",
    "flipped_bias_control": "the learned bias negated",
    "random_control": "random state weights",
    "constant_control": "a constant reward +1",
    "still_policy": "the still policy",
}
MARGIN = 0.1  # normalised: closer than this to the best reference is "as well"


def verdict(row: dict) -> str | None:
    """One line on what the comparison shows (normalised returns): whether the scored
    policy beats every control and the still policy, does as well as the best of
    them, or worse, and which one it is closest to; where the best of them is far
    above random actions, also the share of what remains to the expert that the
    policy closes. The polynomial baseline beside it where the run has one. None
    without controls."""
    norm = row.get("normalised", {})
    own = norm.get(row.get("scored_policy"))
    refs = {label: norm[k] for k, label in REFERENCES.items()
            if norm.get(k) is not None}
    if own is None or not any(k in norm for k in REFERENCES if k != "still_policy"):
        return None
    best, top = max(refs.items(), key=lambda kv: kv[1])
    near, at = min(refs.items(), key=lambda kv: abs(kv[1] - own))
    who = f"{row['label']}'s policy"
    if own >= top + MARGIN:
        text = (f"verdict: {who} reaches {own:.3f} of the way from random actions to "
                "the expert, ahead of every control and reference ("
                + ", ".join(f"{label} {v:.3f}" for label, v in refs.items()) + ")")
        if top >= MARGIN and top < 1:
            text += (f"; it closes {(own - top) / (1 - top):.2f} of what {best} "
                     "leaves to the expert")
    elif top >= own + MARGIN:
        text = (f"verdict: {who} ({own:.3f}) does worse than {best} ({top:.3f}); "
                f"closest: {near} ({at:.3f})")
    else:
        text = (f"verdict: {best} does as well ({top:.3f} against {own:.3f}): this "
                "task does not tell the learned reward from it")
    if norm.get("poly_baseline") is not None:
        text += f"; the polynomial baseline {norm['poly_baseline']:.3f}"
    return text


_EPIC_SCALE = {"shaped_true": "true reward shaped and scaled",
               "random_control": "random control",
               "poly_baseline": "polynomial baseline"}


def _epic(d, ci) -> str:
    """An EPIC distance with its interval, ``0.424 [0.401, 0.447]``."""
    text = _num(d, "{:.3f}")
    return text if d is None or not ci else f"{text} [{ci[0]:.3f}, {ci[1]:.3f}]"


def format_summary(row: dict) -> str:
    """The table a run of any method prints (its ``table_row.json``): every policy's
    true return, normalised, and for a learned reward its agreement with the true."""
    def fmt(x):
        if x is None or x.get("mean") is None:
            return "—"
        return f"{x['mean']:.1f} ± {x['std']:.1f}"

    lines = [_head(row), "",
             f"{'policy (true return)':<36}{'mean ± std':>18}{'normalised':>12}"]
    norm = row.get("normalised", {})
    # the known policies in their order, then any other a method scores by its key
    keys = [k for k in _POLICY_LABELS if k in row["returns"]]
    keys += [k for k in row["returns"] if k not in _POLICY_LABELS]
    for k in keys:
        label = _POLICY_LABELS.get(k, k.replace("_", " "))
        n = "" if norm.get(k) is None else f"{norm[k]:.3f}"
        lines.append(f"{label:<36}{fmt(row['returns'][k]):>18}{n:>12}")
    if row.get("action_cost") and any(k in row["returns"] for k in REFERENCES):
        lines.append("(every control keeps the learned action cost)")
    if (v := verdict(row)) is not None:
        lines += ["", v]
    if row.get("features") is None:  # no reward to compare with the true one
        return "\n".join(lines)
    lines += [
        "",
        f"reward vs true: corr(expert states)={_num(row['corr_expert'], '{:.3f}')}  "
        f"corr(grid)={_num(row['corr_grid'], '{:.3f}')}  "
        f"EPIC={_epic(row.get('epic'), row.get('epic_ci'))}",
    ]
    scale = row.get("epic_scale") or {}
    marks = [(label, scale[k]) for k, label in _EPIC_SCALE.items()
             if (scale.get(k) or {}).get("epic") is not None]
    if row.get("epic") is not None and marks:
        lines.append("EPIC's scale (0: the same reward up to shaping and scale; 0.707: "
                     "uncorrelated; 1: opposite): " + ", ".join(
                         f"{label} {_epic(m['epic'], m.get('epic_ci'))}"
                         for label, m in marks))
    if row["corr_grid"] is None and row["epic"] is None:
        spec = envs.get_spec(row["env"])
        if spec.state_reward is None and spec.transition_reward is None:
            lines.append(
                f"({row['env']}'s spec has no true reward as a function of states or "
                "transitions to compare with: only the returns above score the reward)"
            )
        else:
            lines.append(
                f"({row['env']}'s true reward is constant on these states: correlation "
                "and EPIC are undefined; a fixed-horizon variant makes the reward earn "
                "its keep)"
            )
    return "\n".join(lines)


# ----------------------------------------------------------------- sweep tables
def _ms(x):
    x = [v for v in x if v is not None]
    if not x:
        return None, None
    return float(np.mean(x)), float(np.std(x))


def table_row(method, k, silhouette, gaps, rets, agree) -> dict:
    """One row of a sweep's table: mean and std over seeds."""
    g, gs = _ms(list(np.asarray(gaps, float)))
    r, rs = _ms(list(np.asarray(rets, float)))
    out = {"method": method, "k": k, "silhouette": silhouette, "gap_mean": g,
           "gap_std": gs, "return_mean": r, "return_std": rs}
    for key in ("corr_expert", "corr_grid", "epic"):
        out[key] = _ms([a[key] for a in agree])[0]
    return out


def _fmt(x, f="{:.3f}"):
    return "—" if x is None else f.format(x)


def format_markdown(rows, rc, seeds, epochs=None) -> str:
    """The sweep's ``table.md``; ``epochs``: the IRL epochs of each method other than
    rbf (noted where not ``rc.epochs``). With rows of methods other than feature
    matching (``jaxirl.methods.method_row``'s fields), the first column is the
    method, not the features, and the note says what scores them."""
    own = list(dict.fromkeys(r["label"] for r in rows if r["own_policy"]))
    differ = [f"{m}: {e}" for m, e in (epochs or {}).items() if e != rc.epochs]
    note = f" ({', '.join(differ)})" if differ else ""
    scored = f" ({', '.join(own)}: the method's own policy)" if own else ""
    first = "features" if all(r["feature_matching"] for r in rows) else "method"
    head = (
        f"{rc.spec.name}: {seeds} seeds per configuration, {rc.epochs} IRL epochs{note}; "
        f"return = fresh PPO on the final reward{scored}, true return over "
        f"{rc.eval_episodes} {'gymnasium' if rc.spec.gym_id else 'JAX-environment'} "
        "episodes (mean ± std over seeds)\n\n"
        f"| {first} | width method | K | silhouette | "
        "final gap | return | corr (expert) | corr (grid) | EPIC |\n"
        "|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for r in rows:
        width = r["width_method"] or "—"
        lines.append(
            f"| {r['label']} | {width} | {_fmt(r['k'], '{}')} | "
            f"{_fmt(r['silhouette'], '{:.4f}')} | {_fmt(r['gap_mean'], '{:.4f}')} ± "
            f"{_fmt(r['gap_std'], '{:.4f}')} | {_fmt(r['return_mean'], '{:.1f}')} ± "
            f"{_fmt(r['return_std'], '{:.1f}')} | {_fmt(r['corr_expert'])} | "
            f"{_fmt(r['corr_grid'])} | {_fmt(r['epic'])} |"
        )
    return head + "\n".join(lines) + "\n"


def _csv(rows) -> str:
    buf = io.StringIO()
    keys = ["method", "k", "silhouette", "gap_mean", "gap_std", "return_mean",
            "return_std", "corr_expert", "corr_grid", "epic"]
    w = csv.DictWriter(buf, keys, extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow(r)
    return buf.getvalue()


def flat_metrics(metrics: dict) -> dict[str, np.ndarray]:
    """A metrics pytree as flat ``name -> array`` (``reward_params/weights``, ...)."""
    tree = dict(metrics)
    if "reward_params" in tree:
        tree["reward_params"] = state_dict(tree["reward_params"])
    flat = traverse_util.flatten_dict(tree, sep="/")
    return {k: np.asarray(v) for k, v in flat.items()}


def write_sweep(out: str, rows, table_i, metrics, curves, md: str, config: dict,
                method_metrics: dict | None = None) -> None:
    """The sweep directory's tables, figure, metrics and config; ``method_metrics``
    (``--methods`` other than rbf) go into metrics.npz as ``<method>/<name>``."""
    if curves:
        plots.plot_gap(curves, os.path.join(out, "gaps.png"),
                       f"{table_i['env']}: gap per width method")
    atomic_write_bytes(os.path.join(out, "table.md"), md.encode())
    atomic_write_bytes(os.path.join(out, "table.csv"), _csv(rows).encode())
    atomic_write_json(os.path.join(out, "table_i.json"), table_i)
    arrays = flat_metrics(metrics)
    for m, ms in (method_metrics or {}).items():
        arrays.update({f"{m}/{k}": v for k, v in flat_metrics(ms).items()})
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(os.path.join(out, "metrics.npz"), buf.getvalue())
    atomic_write_json(os.path.join(out, "config.json"), config)
