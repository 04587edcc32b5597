"""What the methods share: their initial states, their score, their sweep rows.

``scored_returns`` evaluates the policy a ``Method`` is scored by; ``sweep_seeds`` is
a method's default part of a sweep (its seeds stacked through its step); the other
helpers build a setup's states and a sweep table's row the same way for every method.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

from tqdm.auto import tqdm

from jaxirl import outputs, pipeline, scoring
from jaxirl.methods.base import Method, Setup, SweepPart
from jaxirl.pipeline import stack
from jaxirl.seeds import run_keys


def scored_returns(method: Method, cfg, s: Setup, final, data,
                   seeds: Sequence[int], chunk_size: int | None = None,
                   callbacks: Sequence[pipeline.EpochCallback] = ()) -> tuple[Any, Any]:
    """``(returns [N, eval_episodes], rewards)`` of the policy that scores ``method``,
    for final states stacked over ``seeds``.

    A reward-learning method: a fresh policy trained on each learned reward
    (``callbacks`` after its epochs), ``rewards`` the stacked rewards; otherwise the
    method's own policy, ``rewards`` None. Seed ``s``'s row is what ``runs.run``
    reports for ``cfg.seed = s``.
    """
    if method.learned_reward is not None:
        lr = method.learned_reward(cfg, s, final)
        fresh = pipeline.train_fresh(lr.machine, cfg, lr.rewards, seeds, data.expert,
                                     chunk_size, callbacks=callbacks)
        return scoring.evaluate_policies(lr.machine, fresh.ppo_state,
                                         cfg.eval_episodes, "fresh"), lr.rewards
    return scoring.evaluate_policies(s.machine, final.ppo_state, cfg.eval_episodes,
                                     "irl_policy"), None


def sweep_config(scfg, method: Method):
    """The ``RunConfig`` of ``method`` in a sweep (its seeds' single runs, but for the
    seed): the sweep's run settings with that method and its epochs. A method that
    cannot hold an episode's end (``Method.holds_ends``) takes the absorbing state
    where the sweep's settings hold them, as its own run's defaults would."""
    epochs = (scfg.method_epochs or {}).get(method.name, scfg.run.epochs)
    run = dataclasses.replace(scfg.run, method=method.name, epochs=epochs)
    if run.hold_ends and not method.holds_ends:
        run = dataclasses.replace(run, hold_ends=False, absorbing=True)
    return run


def sweep_seeds(method: Method, scfg, data, progress: bool, t0: float) -> SweepPart:
    """A method's sweep row over ``scfg.seeds`` seeds: its step over the stacked
    seeds in one ``run_epochs``, then its scored policy (``scored_returns``), as
    ``python -m jaxirl.train --method`` trains and scores each seed."""
    mc, seeds = sweep_config(scfg, method), list(range(scfg.seeds))
    s = method.setup(mc, data, seeds)
    fresh = mc.fresh_budget if method.learned_reward is not None else 0
    bar = tqdm(total=mc.epochs + fresh, desc=f"{method.name} x{len(seeds)}",
               disable=not progress)
    tick = lambda *_: bar.update(1)  # noqa: E731
    final, metrics = pipeline.run_epochs(
        s.machine.irl.step, s.state, s.expert, mc.epochs, scfg.chunk_size, [tick],
        pipeline.irl_stopper(mc, len(seeds), method.stop_metric))
    returns, rewards = scored_returns(method, mc, s, final, data, seeds,
                                      scfg.chunk_size, [tick])
    bar.close()
    agree = (scoring.agreements(mc, rewards, data) if rewards is not None else
             [dict.fromkeys(("corr_expert", "corr_grid", "epic"))] * len(seeds))
    gaps = metrics["gap"][-1] if "gap" in metrics else []
    row = method_row(method, None, None, gaps, returns.mean(1), agree)
    row.update(scored_policy=method.scored_policy,
               seed_returns=returns.mean(1).tolist())
    return SweepPart([row], metrics={**metrics, "returns": returns})


def method_row(method: Method, k, silhouette, gaps, rets, agree,
               width_method: str | None = None) -> dict:
    """A sweep table's row of ``method`` (``outputs.table_row`` with the fields the
    tables read: its short name, whether it is a feature-matching row, what scores
    it)."""
    row = outputs.table_row(width_method or method.row_name or method.name, k,
                            silhouette, gaps, rets, agree)
    row.update(label=method.short, width_method=width_method,
               feature_matching=method.feature_matching,
               own_policy=method.scored_policy != "learned_reward_policy")
    return row


def initial_states(init: Callable[[Any], Any], cfg, seeds: Sequence[int] | None):
    """``init(key)`` of ``cfg.seed``'s IRL key, or stacked over ``seeds``'."""
    if seeds is None:
        return init(run_keys(cfg.seed).irl)
    return stack([init(run_keys(s).irl) for s in seeds])


__all__ = ["initial_states", "method_row", "scored_returns", "sweep_config",
           "sweep_seeds"]
