"""The flags both commands share, and the ``RunConfig`` they parse into.

``python -m jaxirl.train`` and ``python -m jaxirl.sweep`` take the same run settings
with the same defaults (``add_run_arguments``) and build their ``RunConfig`` the same
way (``run_config``); each adds only what is its own (train: one method, one K, one
width method, ``--resume``; sweep: several of each, seeds, chunks, processes).
"""

from __future__ import annotations

import argparse
import dataclasses

import envs
from jaxirl.errors import UserError
from jaxirl.methods import get_methods, method_names
from jaxirl.methods.options import Option
from jaxirl.ppo.config import PPOConfig
from jaxirl.run_config import DEFAULT_ENV, RunConfig, ppo_fields, unused_dir


def add_run_arguments(p: argparse.ArgumentParser, exclude: tuple[str, ...] = ()
                      ) -> None:
    """The run settings of ``RunConfig`` that both commands take: the task, the
    budgets and the rest, then each method's own options (``add_method_arguments``;
    but the fields in ``exclude``, which the command declares its own way), in that
    order in ``--help``."""
    _task_arguments(p.add_argument)
    _budget_arguments(p.add_argument)
    add_method_arguments(p, exclude)


def _readers(field: str) -> tuple[str, ...]:
    """The registered methods that read the option ``field``."""
    return tuple(m.name for m in get_methods(method_names())
                 if any(o.field == field for o in m.options))


def _listed(names: tuple[str, ...]) -> str:
    """``("rbf", "poly", "nearest")`` -> ``"rbf, poly and nearest"``."""
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def method_options() -> dict[str, Option]:
    """Every registered method's options by field, in the order the methods list
    them."""
    out: dict[str, Option] = {}
    for m in get_methods(method_names()):
        for o in m.options:
            if out.setdefault(o.field, o) != o:
                raise ValueError(f"two methods declare the option {o.field!r} "
                                 "differently")
    return out


def add_method_arguments(p: argparse.ArgumentParser, exclude: tuple[str, ...] = ()
                         ) -> None:
    """The methods' own options (``Method.options``), one ``--help`` group for each
    set of methods that read the same ones ("options of rbf and poly")."""
    groups: dict[tuple[str, ...], argparse._ArgumentGroup] = {}
    for field, o in method_options().items():
        if field in exclude:
            continue
        readers = _readers(field)
        if readers not in groups:
            groups[readers] = p.add_argument_group(f"options of {_listed(readers)}")
        groups[readers].add_argument(*o.flags, **o.kw())


def check_method_options(args: argparse.Namespace, methods: tuple[str, ...]) -> None:
    """``UserError`` (one line) for an option set away from its default that none of
    ``methods`` reads: a flag silently ignored is a setting the user did not get."""
    for field, o in method_options().items():
        if not hasattr(args, field) or getattr(args, field) == _default(o):
            continue
        readers = _readers(field)
        if not set(readers) & set(methods):
            run = (f"--method {methods[0]} does not read it" if len(methods) == 1
                   else f"none of --methods {','.join(methods)} reads it")
            raise UserError(f"{o.flags[0]} is an option of {_listed(readers)}; {run}")


def _task_arguments(a) -> None:
    """The environment, its demonstrations and the reward's units."""
    a("--env", default=DEFAULT_ENV, help=f"environment: {', '.join(envs.env_names())}; "
      "brax's as brax/<name>[@backend] (on seals' terms: seals-brax/hopper, walker2d, "
      "halfcheetah); reach/d<d>[-r<r>], a goal in d dimensions "
      "(r of them relevant, see envs/reach.py)")
    a("--demos", help="demonstrations: an .npz file (see jaxirl.demos) or a local "
      "Minari dataset, its directory or its id under $MINARI_DATASETS_PATH (default "
      "~/.minari/datasets; never downloaded; needs jaxirl[minari]); default: a "
      "cached expert's, made on first use")
    a("--demonstrator", default="ppo", choices=("ppo", "scripted"),
      help="who makes the cached demonstrations (without --demos): a PPO expert or "
      "the environment's scripted controller")
    a("--expert-episodes", type=int, help="episodes of the generated demonstrations "
      "(default: the task's, jaxirl.task_settings)")
    a("--expert-steps", type=int, help="steps per generated demonstration episode "
      "(default: the task's); also the IRL rollout length")


def _budget_arguments(a) -> None:
    """The budgets, the reward's optimiser, the controls and the caches."""
    a("--epochs", type=int, help="the most IRL epochs: a method with a criterion "
      "(the feature gap of rbf and poly) stops sooner when it plateaus, the others "
      "run them all (default: the task's, jaxirl.task_settings, times the method's "
      "epoch scale: twice for gail and airl)")
    a("--fresh-epochs", type=int, help="the most epochs of --ppo-updates each that a "
      "fresh policy, the one that scores a learned reward, and each control trains; "
      "each stops sooner when its return on its reward plateaus (default: the "
      "task's)")
    a("--min-epochs", type=int, help="the fewest epochs of the IRL run and of a fresh "
      "policy (default: the task's)")
    a("--patience", type=int, help="epochs without improvement before a run or a "
      "fresh policy stops; 0: every epoch to the maximum (default: the task's)")
    a("--ppo-updates", type=int, help="PPO updates per epoch (warm-started; "
      "default: the task's)")
    a("--ppo", action="append", default=[], metavar="FIELD=VALUE",
      help="a PPOConfig field of the run's PPO over the task's (jaxirl.ppo.PPOConfig; "
      "repeatable), e.g. --ppo gamma=0.99 --ppo num_envs=32")
    a("--rollout-envs", type=int, default=32, help="environments of each epoch's "
      "rollout (the policy's feature expectations)")
    a("--absorbing", action=argparse.BooleanOptionalAction, default=None,
      help="treat an episode's termination as entering an absorbing state for the "
      "rest of the rollout's horizon and learn the reward's constant from it (DAC; "
      "see jaxirl.losses). Default: on where the environment's episodes can "
      "terminate (its spec's `terminates`) and --hold-ends is off")
    a("--hold-ends", action=argparse.BooleanOptionalAction, default=None,
      help="rbf, poly, nearest: a terminated episode holds its last state for the rest "
      "of the horizon, as seals' AbsorbAfterDoneWrapper does: both sides' feature "
      "means count it once a step left, and the policy is paid the reward there every "
      "step after (see jaxirl.losses). Default: on where the environment's episodes "
      "can terminate, unless --absorbing")
    a("--seed", type=int, default=0, help="seed of everything (same seed, same numbers)")
    a("--eval-episodes", type=int, default=100, help="episodes per evaluation")
    a("--no-controls", dest="controls", action="store_false",
      help="skip the constant- and random-reward controls (run by default)")
    a("--no-baseline", dest="baseline", action="store_false",
      help="skip the polynomial-feature baseline (run by default)")
    a("--cache-dir", help="expert/demonstration cache (default $JAXIRL_CACHE or "
      "~/.cache/jaxirl)")
    a("--quiet", action="store_true", help="no progress bar")
    a("--no-compile-cache", dest="compile_cache", action="store_false",
      help="do not reuse or keep compiled programs (the persistent compilation "
      "cache under $JAXIRL_CACHE/xla is on by default)")


def _default(o: Option):
    """What ``argparse`` leaves in ``o.field`` when its flag is not given."""
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument(*o.flags, **o.kw())
    return p.get_default(o.field)


def ints(text: str | None, flag: str) -> tuple[int, ...] | None:
    """Comma-separated integers of ``flag``; None for None or empty."""
    if not text:
        return None
    try:
        return tuple(int(c) for c in text.split(","))
    except ValueError:
        raise UserError(f"{flag} must be comma-separated integers, got {text!r}") from None


def ppo_settings(items: list[str]) -> tuple[tuple[str, object], ...]:
    """``--ppo FIELD=VALUE`` items as ``RunConfig.ppo`` (each value parsed as its
    ``PPOConfig`` field's type); ``UserError`` for an unknown field or a bad value."""
    fields = {f.name: f for f in dataclasses.fields(PPOConfig)}
    out = {}
    for item in items:
        name, sep, text = item.partition("=")
        if name == "num_updates":
            raise UserError("--ppo num_updates: the updates of an epoch are "
                            "--ppo-updates")
        if not sep or name not in fields:
            raise UserError(f"--ppo takes FIELD=VALUE with a PPOConfig field "
                            f"({', '.join(fields)}), got {item!r}")
        try:
            value = _parse_field(fields[name].type, text)
        except ValueError:
            raise UserError(f"--ppo {name}: cannot read {text!r} as "
                            f"{fields[name].type}") from None
        out[name] = value
    return ppo_fields(out)


def _parse_field(kind: str, text: str):
    """``text`` as a value of a ``PPOConfig`` field annotated ``kind``."""
    if kind.endswith("| None"):
        return None if text.lower() == "none" else _parse_field(kind[:-6].strip(), text)
    if kind == "bool":
        if text.lower() not in ("true", "false", "1", "0"):
            raise ValueError(text)
        return text.lower() in ("true", "1")
    if kind.startswith("tuple["):
        item = int if "int" in kind else float
        return tuple(item(v) for v in text.split(","))
    return {"int": int, "float": float, "str": str}[kind](text)


def run_config(args: argparse.Namespace, **fields) -> RunConfig:
    """The resolved ``RunConfig`` of parsed arguments (``fields`` on top)."""
    names = {f.name for f in dataclasses.fields(RunConfig)}
    kw = {k: v for k, v in vars(args).items() if k in names}
    kw["k_candidates"] = ints(args.k_candidates, "--k-candidates")
    kw["ppo"] = ppo_settings(args.ppo)
    kw.update(fields)
    try:
        cfg = RunConfig(**kw).resolved()
    except ValueError as e:  # an unknown environment
        raise UserError(str(e)) from None
    if kw.get("out") is None:  # the default directory: a repeat gets a new one
        cfg = dataclasses.replace(cfg, out=unused_dir(cfg.out))
    return cfg
