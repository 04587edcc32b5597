"""``python -m jaxirl.sweep``: K x width methods x seeds in one compiled IRL step.

    python -m jaxirl.sweep --env Pendulum-v1 --k 2,3,4,5 --width-methods all --seeds 3

A thin front end: arguments -> ``SweepConfig`` -> ``jaxirl.runs.sweep``. Every
configuration (width method x K x seed) becomes one ``IRLState``: centres padded to the
largest K with a mask, each width method's initial widths and gradient mask in its
parameters and ``Hparams``. The states are stacked and trained by ``jax.vmap`` of the
same ``irl_step`` a single run uses (``jaxirl.pipeline.run_epochs``), sharded over the
devices when there are several, in equal chunks of ``--chunk-size`` to bound memory.
The polynomial baseline runs alongside (vmapped over seeds). Then a fresh policy is
trained on each final reward (the same compiled step, frozen) and evaluated in the
original environment.

Over several processes or hosts (``jaxirl.distributed``): ``--coordinator HOST:PORT
--num-processes N --process-id I`` in each, ``--distributed auto`` under SLURM's srun
(or Open MPI), or ``--local-processes N`` to launch N on this machine. Process 0
prints and writes the results, the same numbers as one process.
"""

from __future__ import annotations

import argparse
import os
import sys

import envs
from jaxirl import distributed, widths
from jaxirl.errors import DefaultsHelpFormatter, UserError
from jaxirl.run_config import RunConfig
from jaxirl.runs import SweepConfig, sweep


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m jaxirl.sweep",
        description="Sweep K x width methods x seeds in one vmapped, compiled IRL step.",
        formatter_class=DefaultsHelpFormatter,
    )
    a = p.add_argument
    a("--env", default="Pendulum-v1", help="a registered environment")
    a("--k", default=None,
      help="K values, comma-separated (default: the environment's candidates)")
    a("--width-methods", default="all", help="comma-separated, or 'all'")
    a("--seeds", type=int, default=3, help="seeds per configuration")
    a("--epochs", type=int, help="IRL epochs (default: the environment's)")
    a("--ppo-updates", type=int,
      help="PPO updates per IRL epoch (default: the environment's)")
    a("--lr", type=float, default=1.0, help="step size of the reward weights")
    a("--coverage", type=float, default=0.5,
      help="width floor as a fraction of the nearest-centre distance (0: raw methods)")
    a("--eval-episodes", type=int, default=100,
      help="episodes per evaluation of a fresh policy")
    a("--chunk-size", type=int,
      help="configurations per vmapped call, to bound memory (default: all at once)")
    a("--no-baseline", dest="baseline", action="store_false",
      help="skip the polynomial-feature baseline (run by default)")
    a("--absorbing", action=argparse.BooleanOptionalAction, default=None,
      help="absorbing states after termination (see python -m jaxirl.train --help; "
      "default: where the environment's episodes can terminate)")
    a("--demos", help="demonstrations file (default: the cached expert's)")
    a("--seed", type=int, default=0, help="seed of the demonstrations and the bandit")
    a("--out", help="sweep directory (default: sweeps/<env>)")
    a("--cache-dir", help="expert/demonstration cache (default $JAXIRL_CACHE or "
      "~/.cache/jaxirl)")
    a("--quiet", action="store_true", help="no progress bar")
    a("--no-compile-cache", dest="compile_cache", action="store_false",
      help="do not reuse or keep compiled programs (the persistent compilation "
      "cache under $JAXIRL_CACHE/xla is on by default)")
    distributed.add_arguments(p)
    return p


def config_from_args(args: argparse.Namespace) -> SweepConfig:
    """The ``SweepConfig`` of parsed arguments (its run config resolved)."""
    try:
        rc = RunConfig(
            env=args.env, demos=args.demos, epochs=args.epochs,
            ppo_updates=args.ppo_updates, eval_episodes=args.eval_episodes,
            baseline=args.baseline, seed=args.seed, lr=args.lr, coverage=args.coverage,
            cache_dir=args.cache_dir, absorbing=args.absorbing, out="unused",
        ).resolved()
    except ValueError as e:  # an unknown environment
        raise UserError(str(e)) from None
    try:
        ks = tuple(int(k) for k in args.k.split(",")) if args.k else rc.k_candidates
    except ValueError:
        raise UserError(
            f"--k must be comma-separated integers, got {args.k!r}"
        ) from None
    methods = (widths.WIDTH_METHODS if args.width_methods == "all"
               else tuple(m.strip() for m in args.width_methods.split(",")))
    out = args.out or os.path.join("sweeps", rc.spec.slug)
    return SweepConfig(run=rc, ks=ks, width_methods=methods, seeds=args.seeds,
                       chunk_size=args.chunk_size, out=out)


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if not args.compile_cache:
        envs.disable_compile_cache()
    try:
        launch = distributed.launch_from_args(args)
        if launch.mode == "local":  # the children run the sweep; this one waits
            config_from_args(args)  # a bad argument: one error here, not N there
            return distributed.launch_local(
                launch.local_processes, "jaxirl.sweep",
                sys.argv[1:] if argv is None else argv,
            )
        distributed.initialize(launch)  # before any JAX computation
        cfg = config_from_args(args)
        res = sweep(cfg, progress=not args.quiet)
    except (UserError, OSError) as e:  # anything else is a bug: its traceback
        print(f"error: {e}", file=sys.stderr)
        return 2
    if not distributed.is_main():
        return 0
    print(res["markdown"])
    t = res["table_i"]
    print(f"Table I: best K {t['best_k']} (bandit), silhouette {t['silhouette']:.4f}, "
          f"final gap {t['final_gap']:.4f} ({t['method']}); {t['configurations']} "
          f"configurations on {t['devices']} device(s) in {t['wall_s']:.0f} s")
    print(f"sweep directory: {cfg.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
