"""``python -m jaxirl.sweep``: K x width methods x seeds in one compiled IRL step.

    python -m jaxirl.sweep --env Pendulum-v1 --k 2,3,4,5 --width-methods all --seeds 3
    python -m jaxirl.sweep --env seals/CartPole-v0 --methods rbf,poly,gail,airl,bc

A thin front end: arguments -> ``SweepConfig`` -> ``jaxirl.runs.sweep``. Every
configuration (width method x K x seed) becomes one ``IRLState``: centres padded to the
largest K with a mask, each width method's initial widths and gradient mask in its
parameters and ``Hparams``. The states are stacked and trained by ``jax.vmap`` of the
same ``irl_step`` a single run uses (``jaxirl.pipeline.run_epochs``), sharded over the
devices when there are several, in equal chunks of ``--chunk-size`` to bound memory.
The polynomial baseline runs alongside (vmapped over seeds). Then a fresh policy is
trained on each final reward (the same compiled step, frozen) and evaluated in the
original environment.

``--methods`` (default ``rbf``, the above) adds the other methods of ``python -m
jaxirl.train --method`` (``jaxirl.methods``): ``poly`` the polynomial row (run even
with ``--no-baseline``), and ``gail``, ``airl``, ``bc`` a row each, their ``--seeds``
seeds stacked through the method's step in one ``run_epochs`` and scored as
``jaxirl.train`` scores them (fresh PPO on AIRL's ``g``; GAIL's and BC's own policy),
seed ``s`` as ``python -m jaxirl.train --method M --seed s`` with the same settings
and ``--demos``; default epochs as ``jaxirl.train``'s (twice the environment's for
gail and airl). Their rows leave K and the width method empty; per-seed metrics and
returns are in metrics.npz as ``<method>/<name>``.

Over several processes or hosts (``jaxirl.distributed``): ``--coordinator HOST:PORT
--num-processes N --process-id I`` in each, ``--distributed auto`` under SLURM's srun
(or Open MPI), or ``--local-processes N`` to launch N on this machine. Process 0
prints and writes the results, the same numbers as one process.
"""

from __future__ import annotations

import argparse
import os
import sys

import jax

import envs
from jaxirl import distributed, methods, widths
from jaxirl.errors import USER_ERRORS, DefaultsHelpFormatter, UserError
from jaxirl.run_config import METHOD_EPOCH_SCALE, RunConfig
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
    a("--methods", default="rbf",
      help=f"comma-separated, or 'all': {', '.join(methods.METHODS)}. rbf: K x width "
      "methods x seeds; poly: the polynomial row; gail, airl, bc: one row each over "
      "--seeds seeds, as python -m jaxirl.train --method trains and scores them")
    a("--width-methods", default="all", help="rbf's width methods: comma-separated, "
      "or 'all'")
    a("--seeds", type=int, default=3, help="seeds per configuration")
    a("--epochs", type=int, help="IRL epochs (default: the environment's; twice that "
      "for gail and airl)")
    a("--ppo-updates", type=int,
      help="PPO updates per IRL epoch (default: the environment's)")
    a("--lr", type=float, default=1.0, help="step size of the reward weights")
    a("--scale-floor", type=float,
      help="standardised units at least this fraction of the start states' spread "
      "(see python -m jaxirl.train --help; 0: the expert's own; default: the "
      "environment's)")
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
            scale_floor=args.scale_floor,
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
    wms = (widths.WIDTH_METHODS if args.width_methods == "all"
           else tuple(m.strip() for m in args.width_methods.split(",")))
    names = (methods.METHODS if args.methods == "all" else
             tuple(dict.fromkeys(m.strip() for m in args.methods.split(",") if m.strip())))
    if not names:
        raise UserError("--methods names no method")
    methods.check_methods(names)
    epochs = {m: rc.epochs if args.epochs is not None  # jaxirl.train's defaults
              else rc.epochs * METHOD_EPOCH_SCALE.get(m, 1) for m in names if m != "rbf"}
    out = args.out or os.path.join("sweeps", rc.spec.slug)
    return SweepConfig(run=rc, ks=ks, width_methods=wms, seeds=args.seeds,
                       chunk_size=args.chunk_size, out=out, methods=names,
                       method_epochs=epochs)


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
    except USER_ERRORS as e:  # anything else is a bug: its traceback
        print(f"error: {e}", file=sys.stderr)
        return 2
    except jax.errors.JaxRuntimeError as e:  # another process of the run died
        if (lost := distributed.lost_peer(e)) is None:
            raise
        print(f"error: {lost}", file=sys.stderr)
        return 2
    if not distributed.is_main():
        return 0
    print(res["markdown"])
    t = res["table_i"]
    if t["best_k"] is None:  # no rbf in --methods: no bandit, no Table I
        print(f"{t['configurations']} configurations on {t['devices']} device(s) in "
              f"{t['wall_s']:.0f} s")
    else:
        print(f"Table I: best K {t['best_k']} (bandit), silhouette "
              f"{t['silhouette']:.4f}, final gap {t['final_gap']:.4f} ({t['method']}); "
              f"{t['configurations']} configurations on {t['devices']} device(s) in "
              f"{t['wall_s']:.0f} s")
    print(f"sweep directory: {cfg.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
