"""The pipeline's data: the demonstrations of a run (the user's, or the cached
expert's, made on first use) and what the reward is built from them (its units, its
family, its action cost)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from jaxirl import demos, demos_minari, experts, geometry
from jaxirl.errors import UserError
from jaxirl.families.action_cost import ACTION_COST, with_action_cost
from jaxirl.families.base import RewardFamily
from jaxirl.irl import Expert
from jaxirl.provenance import EXPERT_CODE, code_hash


class RunData(NamedTuple):
    """The demonstrations of a run and what the pipeline reads from them."""

    demos: demos.Demonstrations
    expert_obs: np.ndarray  # [N, d] float32 pre-step expert states
    transitions: tuple[np.ndarray, np.ndarray, np.ndarray]  # (obs, actions, next_obs)
    expert: Expert  # what the IRL step reads: the states and their live fraction
    fit_obs: np.ndarray  # [M, d] the states the features are fitted on (supported ones)


def demos_path(cfg) -> str:
    """Where the cached expert's demonstrations of ``cfg`` live.

    The name carries a hash of what made them (the expert's ``PPOConfig`` for the PPO
    demonstrator, and the hash of the code that trains and records an expert,
    ``provenance.code_hash(EXPERT_CODE)``), so a tuned expert config or any change to
    that code never reuses old demonstrations.
    """
    who = "" if cfg.demonstrator == "ppo" else f"-{cfg.demonstrator}"
    made_by = {"code": code_hash(EXPERT_CODE), "demonstrator": cfg.demonstrator}
    if cfg.demonstrator == "ppo":
        made_by["ppo"] = dataclasses.asdict(experts.expert_config(cfg.env))
    digest = hashlib.sha1(
        json.dumps(made_by, sort_keys=True, default=str).encode()
    ).hexdigest()[:8]
    name = (f"{cfg.spec.slug}{who}-seed{cfg.seed}-{cfg.expert_episodes}x"
            f"{cfg.expert_steps}-{digest}.npz")
    return os.path.join(cfg.cache_dir, "experts", name)


def load_data(cfg, log: Callable[[str], Any] = print) -> RunData:
    """The user's demonstrations (``--demos``: an ``.npz`` file or a local Minari
    dataset, ``demos_minari.load``), or the cached expert's (made on first use)."""
    if cfg.demos is not None:
        demo = demos_minari.load(cfg.demos, env_name=cfg.env)
    else:
        path = demos_path(cfg)
        if not os.path.exists(path):
            log(f"recording {cfg.demonstrator} demonstrations for {cfg.spec.name} (cached at "
                f"{path}) ...")
            os.makedirs(os.path.dirname(path), exist_ok=True)
            experts.make_demos(
                cfg.env, episodes=cfg.expert_episodes, max_steps=cfg.expert_steps,
                seed=cfg.seed, out=path, demonstrator=cfg.demonstrator,
            )
        demo = demos.load_demos(path, env_name=cfg.env)
    return run_data(demo, cfg.expert_steps)


def run_data(demo: demos.Demonstrations, horizon: int) -> RunData:
    """``RunData`` of loaded demonstrations, compared with ``horizon``-step rollouts."""
    idx = demos.transition_obs_index(demo)
    transitions = (demo.observations[idx], demo.actions, demo.observations[idx + 1])
    obs = demos.expert_states(demo).astype(np.float32)
    live = np.float32(demos.live_fraction(demo, horizon))
    fit = obs[demos.supported_states(demo)]
    ends, held = demos.held_ends(demo, horizon)
    expert = Expert(obs, live, _as_jax(demo.actions),
                    *((ends, held) if len(held) else (None, None)))
    return RunData(demo, obs, transitions, expert, fit)


def _as_jax(actions: np.ndarray) -> np.ndarray:
    """Actions in JAX's default dtypes (int32 or float32)."""
    return actions.astype(np.int32 if np.issubdtype(actions.dtype, np.integer)
                          else np.float32)


def reward_standardiser(cfg, expert_obs: np.ndarray, episode: int | None = None):
    """The RBF reward's standardiser under ``cfg.geometry`` (``jaxirl.geometry``) of
    the expert's states in the order of their episodes, of about ``episode`` steps
    (default: ``cfg.expert_steps``; ``episode_steps``); None: the expert's own."""
    return geometry.GEOMETRIES[cfg.geometry].units(cfg, expert_obs, episode)


def episode_steps(cfg, data: RunData) -> int:
    """The demonstrations' mean episode length: their live fraction of the IRL
    horizon times it."""
    return max(1, round(float(data.expert.live) * int(cfg.expert_steps)))


def bandit_standardiser(cfg, units):
    """The units the bandit clusters in: the reward's ``units`` where the geometry
    says so, else None (the expert's own)."""
    return units if geometry.GEOMETRIES[cfg.geometry].bandit_in_units else None


def reward_family(cfg, family: RewardFamily) -> RewardFamily:
    """The family of ``cfg``'s reward: ``family`` (a reward of states), or with
    ``cfg.action_cost`` it plus a learned cost of the action (``ACTION_COST``)."""
    return ACTION_COST if cfg.action_cost else family


def reward_model(cfg, family: RewardFamily, params, data: RunData
                 ) -> tuple[RewardFamily, Any]:
    """``(reward_family(cfg, family), params)``: with ``cfg.action_cost`` the state
    reward ``params`` plus a quadratic cost of the action (``families.action_cost``;
    weight 0 at first), bounded as the environment's actions are. Continuous actions
    only (``check_action_cost``)."""
    if not cfg.action_cost:
        return family, params
    m = data.expert.actions.shape[-1]
    lo, hi = cfg.spec.action_bounds
    return (reward_family(cfg, family),
            with_action_cost(params, np.full(m, lo), np.full(m, hi)))


def check_action_cost(cfg, data: RunData) -> None:
    """``UserError`` for ``--action-cost`` on demonstrations of discrete actions."""
    if cfg.action_cost and data.expert.actions.ndim != 2:
        raise UserError(f"--action-cost needs continuous actions; {cfg.spec.name}'s "
                        "demonstrations have discrete ones")
