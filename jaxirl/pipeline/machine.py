"""The pipeline's compiled step: a method's ``Machine`` (its epoch step, static
config and jitted ``init``), built once per family, PPO settings and shapes."""

from __future__ import annotations

import dataclasses
import functools
import threading
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import numpy as np

from jaxirl import config, ppo
from jaxirl.families.base import RewardFamily
from jaxirl.irl import IRL, make_irl
from jaxirl.pipeline.data import RunData


class Machine(NamedTuple):
    """A method's epoch step (``irl``: an ``IRL``, or another method's value with
    ``init`` and ``step``), its static config, and its ``init`` compiled.

    ``init(key, ...)`` is the step's ``init``, jitted (``jitted_init``, or
    ``irl_init`` for an ``IRL``): one compiled program where the eager function would
    compile one per operation of the network's and the optimiser's initialisation,
    with the same numbers, bit for bit (BC keeps its eager ``init``: jitted, its
    observation statistics of the demonstrations differ in their last bits).
    """

    irl: Any
    static: config.StaticConfig
    init: Callable


def jitted_init(step) -> Callable:
    """``step.init`` jitted."""
    return _jitted(step.init)


def irl_init(irl: IRL) -> Callable:
    """``irl.init`` with its policy initialised by a program of its own, shared by every
    family on the same environment and PPO settings (the policy does not depend on
    the reward): the RBF run and its polynomial baseline compile it once."""
    policy_init = _policy_init(irl.cfg.env_name, irl.cfg.ppo)
    init = _jitted(irl.init)

    def init_with_policy(key, reward_params, hp):
        return init(key, reward_params, hp, policy_init(_first_key(key)))

    return init_with_policy


_POLICY_LOCK = threading.Lock()


@functools.lru_cache(maxsize=16)
def _policy_init(env, ppo_cfg) -> Callable:
    init = jax.jit(ppo.make_learner(env, ppo_cfg).init)

    def locked(key):  # one compilation when two threads start runs at once
        with _POLICY_LOCK:
            return init(key)

    return locked


@jax.jit
def _first_key(key):
    return jax.random.split(key)[0]


def static_config(env, ppo_fields: tuple, ppo_updates: int, rollout_envs: int,
                  rollout_steps: int, hold_ends: bool = False, **ppo_overrides
                  ) -> config.StaticConfig:
    """The harness's ``StaticConfig``: warm-started PPO of ``ppo_fields`` (the
    resolved ``RunConfig.ppo``) and ``ppo_updates`` updates an epoch
    (``ppo_overrides`` on top), rollouts of ``rollout_envs x rollout_steps``, ends
    held (``hold_ends``) or not."""
    pcfg = ppo.PPOConfig(**{**dict(ppo_fields), "num_updates": ppo_updates,
                            **ppo_overrides})
    return config.StaticConfig(env_name=env, ppo=pcfg, rollout_envs=rollout_envs,
                               rollout_steps=rollout_steps, hold_ends=hold_ends)


def shapes(cfg) -> tuple:
    """What shapes a compiled program: environment, PPO settings and updates,
    rollout size, whether episodes' ends are held (``RunConfig.hold_ends``)."""
    return (cfg.env, tuple(cfg.ppo), int(cfg.ppo_updates), int(cfg.rollout_envs),
            int(cfg.expert_steps), bool(cfg.hold_ends))


def with_demonstrations(cfg, data: RunData):
    """``cfg`` whose PPO standardises the policy's input by the demonstrations'
    mean and spread (``PPOConfig.obs_shift``, ``obs_scale``; ``jaxirl.task_settings``),
    unless its ``ppo`` sets a standardisation or running statistics already. The
    spread has a floor of a thousandth of the largest coordinate's, so a coordinate
    the demonstrator holds still does not blow up."""
    fields = dict(cfg.ppo)
    if fields.get("normalize_obs") or fields.get("obs_scale") is not None:
        return cfg
    x = np.asarray(data.expert_obs, np.float64)
    std = x.std(0)
    scale = np.maximum(std, 1e-3 * max(float(std.max()), 1e-6))
    fields.update(obs_shift=tuple(float(v) for v in x.mean(0)),
                  obs_scale=tuple(float(v) for v in scale))
    return dataclasses.replace(cfg, ppo=tuple(sorted(fields.items())))


def make_machine(cfg, family: RewardFamily, ppo_overrides: tuple = ()
                 ) -> Machine:
    """The IRL ``Machine`` of ``cfg`` and ``family`` (PPO with ``ppo_overrides``, a
    sorted tuple of ``(name, value)``).

    Memoised on what shapes the compiled program (environment, family, PPO updates per
    epoch, rollout size, overrides), so runs and sweeps in one process that share them
    share one step function and so its compilations.
    """
    return _machine(family, ppo_overrides, *shapes(cfg))


@functools.lru_cache(maxsize=None)
def _jitted(fn: Callable) -> Callable:
    """``jax.jit(fn)``, one wrapper a function (so one compiled program a shape)."""
    return jax.jit(fn)


@functools.lru_cache(maxsize=8)
def _machine(family, ppo_overrides, *shapes) -> Machine:
    static = static_config(*shapes, **dict(ppo_overrides))
    irl = make_irl(static, family)
    return Machine(irl, static, irl_init(irl))


def run_hparams(cfg, learn_widths: bool) -> config.Hparams:
    """The reward update's ``Hparams`` for ``cfg``."""
    return config.make_hparams(
        lr=cfg.lr,
        lr_decay=cfg.lr_decay,
        l2=cfg.l2,
        width_lr=cfg.width_lr,
        width_reg=cfg.width_reg,
        learn_widths=learn_widths,
        learn_centres=cfg.learn_centres and learn_widths,
        absorbing=bool(cfg.absorbing),
        outside=bool(cfg.outside),
    )
