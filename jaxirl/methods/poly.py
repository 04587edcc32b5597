"""``poly``: feature matching with polynomial features, the baseline RBF extends.

The same IRL step with the ``POLY`` family (features ``[s, s^2]`` of standardised
states), scored by a fresh PPO policy on its final reward. Run beside rbf as its
baseline (``run_baseline``, unless ``--no-baseline``) and as a method of its own.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from jaxirl import distributed, outputs, pipeline, plots, scoring
from jaxirl.evaluation import summarise_returns
from jaxirl.families import POLY
from jaxirl.methods import options
from jaxirl.methods.base import LearnedReward, Method, Setup, SweepPart, check_counts
from jaxirl.methods.shared import initial_states, method_row, sweep_config
from jaxirl.pipeline import stack
from jaxirl.seeds import run_keys
from jaxirl.widths import init_poly


GAP = ("gap", "min")  # feature matching stops when the feature gap does


def setup(cfg, data, seeds=None) -> Setup:
    """The polynomial family's initial state (weights 0), or states stacked over
    ``seeds``, and its compiled IRL step."""
    family, poly = pipeline.reward_model(cfg, POLY, init_poly(data.fit_obs), data)
    m, hp = pipeline.make_machine(cfg, family), pipeline.run_hparams(cfg, False)
    return Setup(m, initial_states(lambda key: m.init(key, poly, hp), cfg, seeds),
                 data.expert)


def check(cfg, data=None, sweep=None) -> None:
    """The counts, and ``--action-cost`` against the demonstrations' actions."""
    check_counts(cfg)
    if data is not None:
        pipeline.check_action_cost(cfg, data)


def learned_reward(cfg, s: Setup, final) -> LearnedReward:
    """The final polynomial rewards, trained on by fresh policies with the controls."""
    return LearnedReward(s.machine, distributed.fetch(final.reward_params),
                         scoring.control_rewards)


def figures(cfg, history, s: Setup, learned, data, baseline) -> None:
    """gap.png; the reward on the spec's slice where it has a grid."""
    plots.plot_gap({"polynomial features": [h["gap"] for h in history]},
                   os.path.join(cfg.out, "gap.png"), cfg.spec.name)
    outputs.write_reward_figures(cfg.out, cfg.spec, cfg.epochs, history, learned,
                                 data.expert_obs)


class BaselineResult(NamedTuple):
    """The polynomial baseline over seeds."""

    metrics: dict  # [epochs, seeds, ...]
    rewards: Any  # final PolyParams, stacked over seeds
    returns: np.ndarray  # [seeds, episodes] fresh policies' returns
    agreement: list[dict]  # per seed


def run_baseline(cfg, data, seeds: Sequence[int],
                 callbacks: Sequence[pipeline.EpochCallback] = ()) -> BaselineResult:
    """The same loop with polynomial features, then a fresh policy on each reward
    (``callbacks`` after every epoch of both)."""
    family, poly = pipeline.reward_model(cfg, POLY, init_poly(data.fit_obs), data)
    machine = pipeline.make_machine(cfg, family)
    hp = pipeline.run_hparams(cfg, False)
    states = stack([machine.init(run_keys(s).irl, poly, hp) for s in seeds])
    final, metrics = pipeline.run_epochs(
        machine.irl.step, states, data.expert, cfg.epochs, callbacks=callbacks,
        stopper=pipeline.irl_stopper(cfg, len(seeds), GAP))
    rewards = distributed.fetch(final.reward_params)
    fresh = pipeline.train_fresh(machine, cfg, rewards, seeds, data.expert,
                                 callbacks=callbacks)
    returns = scoring.evaluate_policies(machine, fresh.ppo_state, cfg.eval_episodes,
                                        "fresh")
    return BaselineResult(metrics, rewards, returns,
                          scoring.agreements(cfg, rewards, data))


def baseline(cfg, data, callbacks: Sequence[pipeline.EpochCallback] = ()) -> dict:
    """One run's baseline (``cfg.seed``): its gaps, fresh policy's return, agreement."""
    res = run_baseline(cfg, data, [cfg.seed], callbacks)
    gaps = res.metrics["gap"][:, 0].tolist()
    return {
        "final_gap": gaps[-1],
        "gaps": gaps,
        "learned_reward_policy": summarise_returns(res.returns[0]),
        **res.agreement[0],
    }


def sweep(scfg, data, progress: bool, t0: float, selected: bool = True) -> SweepPart:
    """The polynomial row over the sweep's seeds; ``selected``: poly is one of the
    sweep's methods (its per-seed returns and metrics kept), not only rbf's
    baseline."""
    base = run_baseline(sweep_config(scfg, POLY_METHOD), data, range(scfg.seeds))
    row = method_row(POLY_METHOD, None, None, base.metrics["gap"][-1],
                     base.returns.mean(1), base.agreement)
    curve = base.metrics["gap"].mean(1).tolist()
    row["gap_curve"] = curve
    if not selected:
        return SweepPart([row], {"polynomial": curve})
    row["seed_returns"] = base.returns.mean(1).tolist()
    return SweepPart([row], {"polynomial": curve},
                     metrics={**base.metrics, "returns": base.returns})


POLY_METHOD = Method(
    name="poly", label="polynomial feature matching", short="polynomial",
    scored_policy="learned_reward_policy", setup=setup, learned_reward=learned_reward,
    figures=figures, check=check, features="poly", feature_matching=True, sweep=sweep,
    row_name="polynomial", stop_metric=GAP, holds_ends=True,
    options=options.FEATURE_MATCHING,
)
