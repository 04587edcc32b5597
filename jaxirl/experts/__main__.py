"""The command line of ``jaxirl.experts``: record a demonstrations file.

    python -m jaxirl.experts --env ENV --out runs/demos.npz
    python -m jaxirl.experts --env ENV --episodes 10 --max-steps 200 --seed 1 \\
        --out runs/demos.npz
    python -m jaxirl.experts --env ENV --format minari --out cartpole/expert-v0

With ``--format minari``, ``--out`` is a Minari dataset id, made under
``$MINARI_DATASETS_PATH`` (Minari's default root when unset) as Minari itself makes
one, so that ``--demos`` takes the same id (``jaxirl.demos_minari``). The flags are
checked before any training (``--out`` a writable file path or a new dataset id, the
environment, ``--steps``, ``--episodes``, ``--max-steps``, the noise levels); a bad
one is one ``error:`` line on stderr and exit status 2. The work is
``jaxirl.experts.make_demos``.
"""

from __future__ import annotations

import argparse
import sys
import time

import envs
from jaxirl.errors import USER_ERRORS, UserError
from jaxirl.experts import (
    DEMONSTRATORS,
    OUT_FORMATS,
    check_noise,
    demo_size,
    expert_config,
    make_demos,
)


class _ArgError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line on stderr, no usage dump or traceback
        raise _ArgError(message)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="python -m jaxirl.experts",
        description="Record demonstrations: from a PPO expert trained on the true "
        "reward (default) or from the environment's scripted controller.",
    )
    p.add_argument("--env", required=True, help=f"one of {', '.join(envs.env_names())}")
    p.add_argument("--out", required=True,
                   help="output .npz path; with --format minari a Minari dataset id, "
                   "(namespace/)name-v<version>, made under $MINARI_DATASETS_PATH "
                   "(default ~/.minari/datasets)")
    p.add_argument("--format", default="npz", choices=OUT_FORMATS,
                   help="npz: one .npz file (default); minari: a Minari dataset "
                   "(needs jaxirl[minari]), which --demos reads by its id")
    p.add_argument("--demonstrator", default="ppo", choices=DEMONSTRATORS,
                   help="ppo: train a PPO expert (default); scripted: the "
                   "environment's hand-written controller")
    p.add_argument("--episodes", type=int, default=None,
                   help="demo episodes (default: the environment's)")
    p.add_argument("--max-steps", type=int, default=None,
                   help="steps per demo episode (default: the environment's)")
    p.add_argument("--seed", type=int, default=0, help="training and episode seed")
    p.add_argument("--steps", type=int, default=None,
                   help="PPO training env steps (default: the environment's budget)")
    p.add_argument("--action-noise", type=float, default=0.0,
                   help="fraction of the demonstrator's actions replaced by uniform "
                   "random ones")
    p.add_argument("--obs-noise", type=float, default=0.0,
                   help="Gaussian noise on the recorded observations, in units of "
                   "each coordinate's standard deviation")
    return p


def main(argv: list[str] | None = None) -> int:
    """CLI entry point; returns the exit status (2 on bad arguments)."""
    try:
        args = _parser().parse_args(argv)
    except _ArgError as err:
        print(f"error: {err} (see --help)", file=sys.stderr)
        return 2
    try:
        try:
            envs.get_spec(args.env)
        except ValueError as err:  # an unknown environment
            raise UserError(str(err)) from None
        dest = OUT_FORMATS[args.format].check(args.out)
        expert_config(args.env, args.steps)
        episodes, max_steps = demo_size(args.env, args.episodes, args.max_steps)
        check_noise(args.action_noise, args.obs_noise)
        t0 = time.perf_counter()
        demos = make_demos(
            args.env, episodes=episodes, max_steps=max_steps, seed=args.seed,
            out=args.out, steps=args.steps, demonstrator=args.demonstrator,
            action_noise=args.action_noise, obs_noise=args.obs_noise,
            out_format=args.format,
        )
    except USER_ERRORS as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    m = demos.metadata
    how = (f"trained {m['train_steps']} steps" if m["train_steps"] else m["policy"])
    where = "gymnasium" if envs.get_spec(args.env).gym_id else "JAX-environment"
    print(
        f"{args.env}: expert {how}, ready in {time.perf_counter() - t0:.1f} s (compile "
        f"included); {where} evaluation over {m['expert_eval_episodes']} episodes: "
        f"{m['expert_mean_return']:.1f} +- {m['expert_std_return']:.1f}\n"
        f"demonstrations: {demos.num_episodes} episodes x <= {max_steps} steps "
        f"({demos.num_transitions} transitions), mean return "
        f"{m['demo_mean_return']:.1f} +- {m['demo_std_return']:.1f} -> {dest}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
