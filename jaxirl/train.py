"""``python -m jaxirl.train``: from demonstrations to an evaluated reward.

A thin front end: arguments -> ``RunConfig`` -> ``jaxirl.runs.run`` (the pipeline in
order: demonstrations, K by the UCB1 bandit, the RBF reward's initialisation, the IRL
epochs with a checkpoint after each, fresh policies on the final reward and on the
controls, the polynomial baseline, evaluation in the gymnasium originals) -> the
summary. The run directory's files are listed in ``jaxirl.outputs``. ``--method``
other than ``rbf`` runs the polynomial family, GAIL, AIRL or BC through the same loop
and evaluation (``jaxirl.methods``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys

import envs
from jaxirl import methods, runs
from jaxirl.methods import METHODS
from jaxirl.errors import USER_ERRORS, DefaultsHelpFormatter, UserError
from jaxirl.run_config import DEFAULT_ENV, RunConfig


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m jaxirl.train",
        description=(
            "Adaptive-RBF inverse RL: learn a reward from demonstrations, train a "
            "policy on it and evaluate both against the true reward. With no "
            "arguments: CartPole-v1 end to end (an expert is trained and cached on "
            "first use)."
        ),
        formatter_class=DefaultsHelpFormatter,
    )
    a = p.add_argument
    a("--env", default=DEFAULT_ENV, help=f"environment: {', '.join(envs.env_names())}")
    a("--method", default="rbf", choices=METHODS,
      help="rbf: adaptive-RBF feature matching (the method); poly: the polynomial "
      "baseline as the main method; gail, airl: adversarial imitation (AIRL's reward "
      "g(s) trains a fresh policy; GAIL is scored by its own policy); bc: behavioural "
      "cloning (see jaxirl.methods). The K, width and reward-step options are rbf's "
      "(--lr, --l2 also poly's); default epochs for gail/airl: twice the env's")
    a("--demos", help="demonstrations file (.npz, see jaxirl.demos); default: a cached "
      "expert's, made on first use")
    a("--demonstrator", default="ppo", choices=("ppo", "scripted"),
      help="who makes the cached demonstrations (without --demos): a PPO expert or "
      "the environment's scripted controller")
    a("--expert-episodes", type=int, help="episodes of the generated demonstrations "
      "(default: the environment's)")
    a("--expert-steps", type=int, help="steps per generated demonstration episode "
      "(default: the environment's); also the IRL rollout length")
    a("--k", type=int, help="number of RBF centres; default: chosen by the UCB1 bandit")
    a("--k-candidates", help="bandit arms, comma-separated (default: the "
      "environment's)")
    a("--bandit-trials", type=int, help="bandit pulls (default: the environment's)")
    a("--width-method", default="learned",
      help="kernel widths: fixed, density, cluster, covariance, learned")
    a("--coverage", type=float, default=0.5,
      help="kernel widths are at least this fraction of the distance to the nearest "
      "other centre (0: the raw width methods; see jaxirl.widths)")
    a("--scale-floor", type=float,
      help="the reward's standardised units are at least this fraction of the spread "
      "of the environment's start states, per coordinate (a very steady "
      "demonstrator otherwise gives a needle of a reward; 0: the expert's own std; "
      "default: the environment's, 1 on the CartPoles, 0 elsewhere)")
    a("--epochs", type=int, help="IRL epochs (default: the environment's)")
    a("--ppo-updates", type=int, help="PPO updates per IRL epoch (warm-started; "
      "default: the environment's)")
    a("--rollout-envs", type=int, default=32, help="environments of each epoch's "
      "rollout (the policy's feature expectations)")
    a("--lr", type=float, default=1.0,
      help="step size of the reward weights (the report's 0.01 leaves the reward too "
      "weak for PPO: see README)")
    a("--lr-decay", type=float, default=1.0, help="per-epoch decay of --lr")
    a("--l2", type=float, default=0.0, help="L2 penalty on the reward weights")
    a("--width-lr", type=float, default=0.05, help="Adam step of the learned log widths")
    a("--width-reg", type=float, default=0.1,
      help="pull of learned log widths toward their initial values")
    a("--learn-centres", action="store_true", help="learned method: move centres too")
    a("--absorbing", action=argparse.BooleanOptionalAction, default=None,
      help="treat an episode's termination as entering an absorbing state for the "
      "rest of the rollout's horizon and learn the reward's constant from it (DAC; "
      "see jaxirl.losses). Default: on where the environment's episodes can "
      "terminate (its spec's `terminates`)")
    a("--seed", type=int, default=0, help="seed of everything (same seed, same numbers)")
    a("--eval-episodes", type=int, default=100, help="gymnasium episodes per evaluation")
    a("--no-controls", dest="controls", action="store_false",
      help="skip the constant- and random-reward controls (run by default)")
    a("--no-baseline", dest="baseline", action="store_false",
      help="skip the polynomial-feature baseline (run by default)")
    a("--out", help="run directory (default runs/<env>-<width-method>-s<seed>, or "
      "runs/<env>-<method>-s<seed> for a method other than rbf)")
    a("--cache-dir", help="expert/demonstration cache (default $JAXIRL_CACHE or "
      "~/.cache/jaxirl)")
    a("--resume", metavar="RUN_DIR", help="continue an interrupted run from its "
      "directory (its config.json is used; other options are ignored)")
    a("--quiet", action="store_true", help="no progress bar")
    a("--no-compile-cache", dest="compile_cache", action="store_false",
      help="do not reuse or keep compiled programs (the persistent compilation "
      "cache under $JAXIRL_CACHE/xla is on by default)")
    return p


def config_from_args(args: argparse.Namespace) -> RunConfig:
    """The resolved ``RunConfig`` of parsed arguments."""
    cands = None
    if args.k_candidates:
        try:
            cands = tuple(int(c) for c in args.k_candidates.split(","))
        except ValueError:
            raise UserError(
                f"--k-candidates must be comma-separated integers, got "
                f"{args.k_candidates!r}"
            ) from None
    fields = {f.name for f in dataclasses.fields(RunConfig)}
    kw = {k: v for k, v in vars(args).items() if k in fields}
    kw["k_candidates"] = cands
    try:
        return RunConfig(**kw).resolved()
    except ValueError as e:  # an unknown environment
        raise UserError(str(e)) from None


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
    return dataclasses.replace(cfg, out=run_dir)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if not args.compile_cache:
        envs.disable_compile_cache()
    cfg = None
    try:
        cfg = _resumed_config(args.resume) if args.resume else config_from_args(args)
        row = runs.run(cfg, resume=bool(args.resume), progress=not args.quiet)
    except KeyboardInterrupt:
        where = cfg.out if cfg is not None else "<run dir>"
        print(f"\ninterrupted; continue with: python -m jaxirl.train --resume {where}",
              file=sys.stderr)
        return 130
    except USER_ERRORS as e:  # anything else is a bug: its traceback
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(methods.format_summary(row))
    print(f"\nrun directory: {cfg.out}  ({row['timings_s']['total_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
