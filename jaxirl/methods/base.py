"""``Method``: one of the field's methods as a value, and the registry of them.

As a ``RewardFamily`` is a reward model made a value of pure functions, a ``Method``
is a method made a value: its name and label, the policy it is scored by, how its epoch
step is set up, the reward it leaves (if any), its figures. ``jaxirl.runs.run`` and
``jaxirl.runs.sweep`` run every method through the same epoch loop, evaluation and
files, and read nothing of a method but this value; ``python -m jaxirl.train
--method`` and ``python -m jaxirl.sweep --methods`` offer what ``method_names()``
lists. A new method is one more value, registered with ``register_method`` (the test
suite defines a toy one). This module is the registry alone (it imports nothing of the
pipeline, so ``RunConfig`` can read a method's defaults); what methods share to set
up, score and sweep themselves is ``jaxirl.methods.shared``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

from jaxirl.errors import UserError, add_to_registry


class Setup(NamedTuple):
    """A method's compiled step, its initial state(s) and what its step takes.

    Attributes:
      machine: the ``Machine`` whose step trains the state.
      state: the initial state (one run's), or states stacked over seeds (a sweep's).
      expert: the ``expert`` argument of the step.
      row: fields of the run's ``table_row.json`` the setup decided (rbf: ``k``,
        ``k_source``, ``silhouette``, ``width_method``).
      timings: seconds the setup spent (``bandit_s``).
      extra: host values the method's figures need (rbf: the initial widths).
    """

    machine: Any  # jaxirl.pipeline.Machine
    state: Any
    expert: Any
    row: dict = {}
    timings: dict = {}
    extra: Any = None


class LearnedReward(NamedTuple):
    """The reward a reward-learning method leaves, and how it is scored.

    Attributes:
      machine: the step that trains fresh policies on it (its IRL step, frozen).
      rewards: the rewards stacked over configurations, on the host.
      controls: ``(learned, key, flip) -> {name: reward}``, the controls' rewards
        (``jaxirl.scoring.control_rewards``: each the learned reward less what it
        learned of the state; ``flip`` where episodes terminate).
    """

    machine: Any  # jaxirl.pipeline.Machine
    rewards: Any
    controls: Callable[[Any, Any, bool], dict[str, Any]]


class SweepPart(NamedTuple):
    """What a method adds to a sweep: table rows, gap curves, metrics.

    ``metrics`` go to metrics.npz under ``<method>/<name>`` (None: none). A sweep's
    main part (rbf's K x width methods x seeds) instead gives ``main``, metrics.npz's
    top level, its ``configurations`` (``(width_method, K, seed)``, in config.json)
    and Table I's entries ``table_i``.
    """

    rows: list
    curves: dict = {}
    metrics: dict | None = None
    main: dict | None = None
    table_i: dict | None = None
    configurations: list = []


def _no_figures(cfg, history, setup, learned, data, baseline) -> None:
    return None


def check_counts(cfg, data=None, sweep=None, extra: tuple[str, ...] = ()) -> None:
    """``UserError`` for a count of ``cfg`` (and ``extra``) below 1."""
    for name in ("epochs", "ppo_updates", "eval_episodes", "rollout_envs", *extra):
        if int(getattr(cfg, name)) < 1:
            raise UserError(f"--{name.replace('_', '-')} must be >= 1")
    if cfg.fresh_epochs is not None and int(cfg.fresh_epochs) < 1:
        raise UserError("--fresh-epochs must be >= 1")
    if cfg.hold_ends and cfg.absorbing:
        raise UserError("--hold-ends and --absorbing are two ways to end an episode "
                        "(its last state held, or an absorbing state): choose one")
    if cfg.hold_ends and not get_method(cfg.method).holds_ends:
        held = ", ".join(m.name for m in _METHODS.values() if m.holds_ends)
        raise UserError(f"--hold-ends: the {cfg.method} method does not hold an "
                        f"episode's end (those that do: {held})")


@dataclasses.dataclass(frozen=True, eq=False)
class Method:
    """A method of the harness, as the pure functions and facts a run needs.

    Attributes:
      name: what ``--method`` takes and the run directory records.
      label: its name in the printed summary.
      short: its name in a sweep's table (first column).
      scored_policy: the key of ``returns`` whose policy scores the method:
        ``learned_reward_policy`` (a fresh PPO policy on the learned reward),
        ``irl_policy`` (the policy trained during the run) or its own.
      setup: ``(cfg, data, seeds=None) -> Setup``: one run's state, or the states
        of ``seeds`` stacked (seed ``s`` the same as a run's with ``cfg.seed = s``).
      learned_reward: ``(cfg, setup, final) -> LearnedReward`` of the final stacked
        states; None for a method that leaves no reward to transfer (GAIL's
        discriminator, BC).
      figures: ``(cfg, history, setup, learned, data, baseline) -> None``, the run
        directory's figures.
      check: ``(cfg, data, sweep=None) -> None`` raises ``UserError`` for settings
        the method cannot run (before anything is written).
      features: the reward's family in the row (``rbf``, ``poly``, ``mlp``, None).
      epoch_scale: default IRL epochs as a multiple of the task's
        (``jaxirl.task_settings``).
      stop_metric: ``(metric, "min" | "max")``, the epoch metric whose plateau ends
        its IRL epochs (``jaxirl.stopping``); None: a fixed count of epochs (the
        task's ``fixed_epochs`` times ``epoch_scale``).
      feature_matching: a feature-matching method (a row of the sweep's
        "features" table).
      baseline: a run of it runs the polynomial baseline beside it (``cfg.baseline``).
      holds_ends: its step can hold a terminated episode's last state to the horizon
        (``StaticConfig.hold_ends``: a reward of states, trained through
        ``jaxirl.irl.make_irl``); where episodes terminate it does by default
        (``RunConfig.hold_ends``).
      sweep: ``(sweep_cfg, data, progress, t0) -> SweepPart``; None: its seeds
        stacked through ``setup`` (``sweep_seeds``).
      reward_meta: ``cfg -> dict`` saved beside the learned reward (reward.json).
      row_name: its ``method`` in a sweep's rows (default ``name``).
      tag: ``cfg -> str`` in the default run directory's name (default ``name``).
      options: the ``RunConfig`` fields of its own it reads, with their flags
        (``jaxirl.methods.options``): the commands show each under the methods
        that read it and refuse one that no method of the run reads.
    """

    name: str
    label: str
    short: str
    scored_policy: str
    setup: Callable[..., Setup]
    learned_reward: Callable[..., LearnedReward] | None = None
    figures: Callable[..., None] = _no_figures
    check: Callable[..., None] = check_counts
    features: str | None = None
    epoch_scale: int = 1
    stop_metric: tuple[str, str] | None = None
    feature_matching: bool = False
    baseline: bool = False
    holds_ends: bool = False
    sweep: Callable[..., SweepPart] | None = None
    reward_meta: Callable[[Any], dict] | None = None
    row_name: str | None = None
    tag: Callable[[Any], str] | None = None
    options: tuple = ()  # of jaxirl.methods.options.Option

    def out_tag(self, cfg) -> str:
        """What names a run of it in ``runs/<env>-<tag>-s<seed>``."""
        return self.name if self.tag is None else self.tag(cfg)

    def meta(self, cfg) -> dict:
        """What reward.json records of the run beside the family's own."""
        if self.reward_meta is not None:
            return self.reward_meta(cfg)
        return {"env": cfg.spec.name, "method": self.name}


_METHODS: dict[str, Method] = {}


def register_method(method: Method, replace: bool = False) -> Method:
    """Makes ``method`` known to ``get_method`` (and so to both commands).

    Raises:
      UserError: ``method.name`` is taken and ``replace`` is not set (one line).
    """
    return add_to_registry(_METHODS, method.name, method, replace, "method",
                           "register_method")


def method_names() -> tuple[str, ...]:
    """The registered methods' names, in registration order."""
    return tuple(_METHODS)


def get_method(name: str | Method) -> Method:
    """The method called ``name``; a one-line ``UserError`` naming the valid ones."""
    if isinstance(name, Method):
        return name
    try:
        return _METHODS[name]
    except KeyError:
        raise UserError(f"unknown method {name!r}; valid methods: "
                        f"{', '.join(_METHODS)}") from None


def get_methods(names: Sequence[str]) -> tuple[Method, ...]:
    """``get_method`` of each name, in registration order (a sweep's row order)."""
    chosen = {get_method(n).name for n in names}
    return tuple(m for m in _METHODS.values() if m.name in chosen)


__all__ = ["LearnedReward", "Method", "Setup", "SweepPart", "get_method", "get_methods",
           "method_names", "register_method"]
