"""``python -m jaxirl.sweep``: K x width methods x seeds in one compiled IRL step.

    python -m jaxirl.sweep --env Pendulum-v1 --k 2,3,4,5 --width-methods all --seeds 3
    python -m jaxirl.sweep --env seals/CartPole-v0 --methods rbf,poly,gail,airl,bc

A thin front end: arguments (the run settings, with their defaults and default
environment, are ``jaxirl.train``'s: ``jaxirl.cli``) -> ``SweepConfig`` ->
``jaxirl.runs.sweep``. Every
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
and ``--demos``; default epochs as ``jaxirl.train``'s (the method's ``epoch_scale``
times the environment's: twice for gail and airl). Their rows leave K and the width
method empty; per-seed metrics and returns are in metrics.npz as ``<method>/<name>``.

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
from jaxirl import cli, distributed, widths
from jaxirl.errors import USER_ERRORS, DefaultsHelpFormatter, UserError
from jaxirl.methods import get_methods, method_names
from jaxirl.runs import SweepConfig, sweep


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m jaxirl.sweep",
        description="Sweep K x width methods x seeds in one vmapped, compiled IRL step.",
        formatter_class=DefaultsHelpFormatter,
    )
    a = p.add_argument
    a("--k", default=None,
      help="K values, comma-separated (default: the environment's candidates)")
    a("--methods", default="rbf",
      help=f"comma-separated, or 'all': {', '.join(method_names())}. rbf: K x width "
      "methods x seeds; every other method: one row over --seeds seeds, as "
      "python -m jaxirl.train --method trains and scores it")
    a("--width-methods", default="all", help="rbf's width methods: comma-separated, "
      "or 'all'")
    a("--seeds", type=int, default=3, help="seeds per configuration")
    a("--chunk-size", type=int,
      help="configurations per vmapped call, to bound memory (default: all at once)")
    cli.add_run_arguments(p, exclude=("k", "width_method"))
    a("--out", help="sweep directory (default: sweeps/<env>)")
    distributed.add_arguments(p)
    return p


def config_from_args(args: argparse.Namespace) -> SweepConfig:
    """The ``SweepConfig`` of parsed arguments (its run config resolved)."""
    rc = cli.run_config(args, k=None, out="unused")
    ks = cli.ints(args.k, "--k") or rc.k_candidates
    wms = (widths.WIDTH_METHODS if args.width_methods == "all"
           else tuple(m.strip() for m in args.width_methods.split(",")))
    listed = (m.strip() for m in args.methods.split(","))
    names = (method_names() if args.methods == "all" else
             tuple(dict.fromkeys(m for m in listed if m)))
    if not names:
        raise UserError("--methods names no method")
    cli.check_method_options(args, tuple(m.name for m in get_methods(names)))
    # jaxirl.train's defaults: each method's own epochs unless --epochs
    epochs = {m.name: rc.epochs * (1 if args.epochs is not None else m.epoch_scale)
              for m in get_methods(names)}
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
