"""``python -m jaxirl.train``: from demonstrations to an evaluated reward.

A thin front end: arguments (the run settings ``jaxirl.sweep`` shares, ``jaxirl.cli``)
-> ``RunConfig`` -> ``jaxirl.runs.run`` (the pipeline in
order: demonstrations, K by the UCB1 bandit, the RBF reward's initialisation, the IRL
epochs with a checkpoint after each, fresh policies on the final reward and on the
controls, the polynomial baseline, evaluation in the gymnasium originals) -> the
summary. The run directory's files are listed in ``jaxirl.outputs``. ``--method``
other than ``rbf`` runs another registered method (``jaxirl.methods``: the polynomial
family, GAIL, AIRL, BC) through the same loop and evaluation.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys

import envs
from jaxirl import cli, outputs, runs
from jaxirl.errors import USER_ERRORS, DefaultsHelpFormatter, UserError
from jaxirl.methods import get_methods, method_names
from jaxirl.run_config import RunConfig


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m jaxirl.train",
        description=(
            "Adaptive-RBF inverse RL: learn a reward from demonstrations, train a "
            "policy on it and evaluate both against the true reward. With no "
            "arguments: seals/CartPole-v0 end to end (an expert is trained and "
            "cached on first use)."
        ),
        formatter_class=DefaultsHelpFormatter,
    )
    a = p.add_argument
    a("--method", default="rbf", choices=method_names(),
      help="; ".join(f"{m.name}: {m.label}" for m in get_methods(method_names()))
      + " (jaxirl.methods); each method's own options are listed under it below")
    cli.add_run_arguments(p)
    a("--out", help="run directory (default runs/<env>-<width-method>-s<seed>, or "
      "runs/<env>-<method>-s<seed> for a method other than rbf; where that is taken, the "
      "first free one of <it>-1, <it>-2, ...). An --out that is not empty is an error")
    a("--resume", metavar="RUN_DIR", help="continue an interrupted run from its "
      "directory (its config.json is used; other options are ignored)")
    return p


def config_from_args(args: argparse.Namespace) -> RunConfig:
    """The resolved ``RunConfig`` of parsed arguments."""
    cli.check_method_options(args, (args.method,))
    return cli.run_config(args)


def _resumed_config(run_dir: str) -> RunConfig:
    path = os.path.join(run_dir, "config.json")
    try:
        with open(path) as f:
            cfg = RunConfig.from_dict(json.load(f))
    except FileNotFoundError:
        raise UserError(f"--resume {run_dir}: no config.json there") from None
    except (ValueError, TypeError) as e:  # not JSON, or not a RunConfig's fields
        raise UserError(f"--resume {run_dir}: config.json unreadable ({e})") from None
    try:
        cfg.spec
    except ValueError as e:  # an environment this installation does not know
        raise UserError(f"--resume {run_dir}: {e}") from None
    return dataclasses.replace(cfg, out=run_dir).resolved()


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if not args.compile_cache:
        envs.disable_compile_cache()
    cfg = None
    try:
        cfg = _resumed_config(args.resume) if args.resume else config_from_args(args)
        row = runs.run(cfg, resume=bool(args.resume), progress=not args.quiet,
                       next_free=args.out is None and not args.resume)
    except KeyboardInterrupt as e:
        where = getattr(e, "run_dir", cfg.out if cfg is not None else "<run dir>")
        print(f"\ninterrupted; continue with: python -m jaxirl.train --resume {where}",
              file=sys.stderr)
        return 130
    except USER_ERRORS as e:  # anything else is a bug: its traceback
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(outputs.format_summary(row))
    print(f"\nrun directory: {row['run_dir']}  ({row['timings_s']['total_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
