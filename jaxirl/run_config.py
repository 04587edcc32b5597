"""The configuration of a run: what the user sets, resolved against the environment.

``RunConfig`` is what ``python -m jaxirl.train`` parses into and what a run directory's
``config.json`` holds; ``None`` fields take the task's settings
(``jaxirl.task_settings``, derived from the environment's facts) and the method's
(``jaxirl.methods``) in ``resolved()``, which returns a copy (the caller's config is
never written to). Where a seed becomes keys
is ``jaxirl.seeds``.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any

import envs
from jaxirl import task_settings
from jaxirl.methods.base import get_method

# A fixed-horizon task where the learned reward visibly beats the controls (a constant
# reward earns CartPole-v1's 500 too: its episodes end when the pole falls).
DEFAULT_ENV = "seals/CartPole-v0"


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """Everything a run needs; None fields take the environment's defaults.

    ``env`` is a registered name, or (from Python) an ``envs.EnvSpec`` or a
    ``brax.envs.Env`` object; ``config.json`` records its name.
    """

    env: Any = DEFAULT_ENV
    demos: str | None = None
    demonstrator: str = "ppo"
    expert_episodes: int | None = None
    expert_steps: int | None = None
    k: int | None = None
    k_candidates: tuple[int, ...] | None = None
    bandit_trials: int | None = None
    width_method: str = "learned"
    coverage: float = 0.5
    scale_floor: float = 1.0  # the expert geometry's floor (jaxirl.geometry)
    geometry: str = "expert"  # the reward's units (jaxirl.geometry): expert | relevance
    contrast: bool = True  # expert geometry: set aside what no action moves (geometry)
    action_cost: bool = False  # rbf and poly: a learned quadratic cost of the action too
    outside: bool | None = None  # rbf: a learned weight on lying outside every kernel
    # (default: where there are no absorbing states; jaxirl.families.rbf)
    ard: bool = False  # rbf: a learned metric over the coordinates (families.rbf)
    epochs: int | None = None  # the most IRL epochs (fewer on a plateau)
    fresh_epochs: int | None = None  # the most of a fresh policy's and a control's
    min_epochs: int | None = None  # the fewest of either
    patience: int | None = None  # epochs without improvement before a stop; 0: never
    ppo_updates: int | None = None
    ppo: tuple[tuple[str, Any], ...] = ()  # PPOConfig fields over the task's
    rollout_envs: int = 32
    lr: float = 1.0
    lr_decay: float = 1.0
    l2: float = 0.0
    width_lr: float = 0.05
    width_reg: float = 0.1
    learn_centres: bool = False
    absorbing: bool | None = None  # default: where episodes terminate and are not held
    hold_ends: bool | None = None  # a terminated episode holds its last state (config.
    # StaticConfig.hold_ends); default: where episodes terminate, for the methods
    # that hold them (Method.holds_ends) unless absorbing is asked for
    seed: int = 0
    eval_episodes: int = 100
    controls: bool = True
    baseline: bool = True
    out: str | None = None
    cache_dir: str | None = None
    method: str = "rbf"  # a registered method (jaxirl.methods.method_names())

    @property
    def spec(self) -> envs.EnvSpec:
        return envs.get_spec(self.env)

    def resolved(self) -> RunConfig:
        """A copy with every default filled in (from the environment's spec and the
        method's), ``env`` the ``EnvSpec`` itself."""
        d, method = task_settings.derive(self.spec), get_method(self.method)
        fill = {
            "expert_episodes": d.demo_episodes,
            "expert_steps": d.demo_steps,
            "k_candidates": d.k_candidates,
            "bandit_trials": d.bandit_trials,
            "epochs": (d.epochs if method.stop_metric is not None
                       else d.fixed_epochs) * method.epoch_scale,
            "fresh_epochs": d.fresh_epochs,
            "min_epochs": d.min_epochs,
            "patience": d.patience,
            "ppo_updates": d.ppo_updates,
            "hold_ends": (self.spec.terminates and method.holds_ends
                          and self.absorbing is not True),
        }
        cfg = dataclasses.replace(
            self, **{k: v for k, v in fill.items() if getattr(self, k) is None},
        )
        if cfg.absorbing is None:
            cfg = dataclasses.replace(
                cfg, absorbing=self.spec.terminates and not cfg.hold_ends)
        if cfg.outside is None:
            cfg = dataclasses.replace(cfg, outside=not cfg.absorbing)
        # the rate decays over the most updates a policy of the run can train
        horizon = max(int(cfg.epochs), cfg.fresh_budget) * int(cfg.ppo_updates)
        cfg = dataclasses.replace(cfg, ppo=ppo_fields(
            {**d.ppo, "anneal_horizon": horizon, **dict(self.ppo)}))
        if cfg.out is None:
            name = f"{cfg.spec.slug}-{method.out_tag(cfg)}-s{cfg.seed}"
            cfg = dataclasses.replace(cfg, out=os.path.join("runs", name))
        if cfg.cache_dir is None:
            cfg = dataclasses.replace(cfg, cache_dir=envs.cache_root())
        return dataclasses.replace(cfg, env=cfg.spec)  # resolved once: the spec travels

    @property
    def fresh_budget(self) -> int:
        """Epochs of ``ppo_updates`` each that a fresh policy (and a control) trains on
        a fixed reward: ``fresh_epochs``, else the run's ``epochs``."""
        return int(self.fresh_epochs if self.fresh_epochs is not None else self.epochs)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(dataclasses.replace(self, env=self.spec.name))
        if d["k_candidates"] is not None:
            d["k_candidates"] = list(d["k_candidates"])
        d["ppo"] = {k: list(v) if isinstance(v, tuple) else v for k, v in self.ppo}
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunConfig:
        d = dict(d)
        if d.get("k_candidates") is not None:
            d["k_candidates"] = tuple(d["k_candidates"])
        d["ppo"] = ppo_fields(d.get("ppo") or {})
        return cls(**d)


def ppo_fields(fields: dict[str, Any]) -> tuple[tuple[str, Any], ...]:
    """``PPOConfig`` fields as ``RunConfig.ppo`` holds them: sorted pairs, sequences
    as tuples (hashable: they key the compiled programs)."""
    return tuple(sorted((k, tuple(v) if isinstance(v, list) else v)
                        for k, v in fields.items()))


def unused_dir(path: str) -> str:
    """``path`` if it is free (absent or empty), else the first free ``path-1``,
    ``path-2``, ...: where a run whose ``--out`` was left to its default goes, so a
    repeated command never meets its earlier run."""
    def free(p):
        return not os.path.exists(p) or (os.path.isdir(p) and not os.listdir(p))

    n, out = 0, path
    while not free(out):
        n += 1
        out = f"{path}-{n}"
    return out
