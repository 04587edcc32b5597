"""The methods' own options: each a ``RunConfig`` field with its command-line flag.

A method lists the options it reads in ``Method.options``; ``python -m jaxirl.train``
and ``python -m jaxirl.sweep`` show each flag under the methods that read it (their
``--help`` groups, ``jaxirl.cli.add_method_arguments``) and refuse, in one line, a flag
that no method of the run reads (``jaxirl.cli.check_method_options``): ``--ard`` with
``--method gail`` is an error, not a setting silently ignored. What every method
shares (the environment, the demonstrations, the budgets, the controls, the caches)
is ``jaxirl.cli``'s own.
"""

from __future__ import annotations

import argparse
from typing import Any, NamedTuple

from jaxirl.geometry import GEOMETRIES


class Option(NamedTuple):
    """One ``RunConfig`` field a method reads, as ``argparse`` takes its flag.

    Attributes:
      field: the ``RunConfig`` field (and the parsed argument's ``dest``).
      flags: the flag's names (``("--ard",)``).
      kwargs: ``add_argument``'s keywords (``help``, ``type``, ``default``, ...),
        as a sorted tuple of pairs (hashable); ``kw()`` gives them as a dict.
    """

    field: str
    flags: tuple[str, ...]
    kwargs: tuple[tuple[str, Any], ...]

    def kw(self) -> dict[str, Any]:
        return dict(self.kwargs)


def option(field: str, flag: str, **kwargs) -> Option:
    """``Option(field, (flag,), kwargs)`` with ``dest=field``."""
    return Option(field, (flag,), tuple(sorted({"dest": field, **kwargs}.items())))


K = option("k", "--k", type=int,
           help="number of RBF centres; default: chosen by the UCB1 bandit")
WIDTH_METHOD = option("width_method", "--width-method", default="learned",
                      help="kernel widths: fixed, density, cluster, covariance, learned")
K_CANDIDATES = option("k_candidates", "--k-candidates",
                      help="bandit arms, comma-separated (default: the task's)")
BANDIT_TRIALS = option("bandit_trials", "--bandit-trials", type=int,
                       help="bandit pulls (default: the task's)")
COVERAGE = option(
    "coverage", "--coverage", type=float, default=0.5,
    help="kernel widths are at least this fraction of the distance to the nearest "
    "other centre (0: the raw width methods; see jaxirl.widths)")
OUTSIDE = option(
    "outside", "--outside", action=argparse.BooleanOptionalAction, default=None,
    help="learn a weight on lying outside every kernel (the feature 1 - max_k phi_k; "
    "see jaxirl.families.rbf), so that leaving the expert's states earns what the "
    "demonstrations say of it rather than the bias. Default: on where there are no "
    "absorbing states (--absorbing: there the learned constant prices leaving, by "
    "ending the episode; with --hold-ends there are none)")
ARD = option(
    "ard", "--ard", action=argparse.BooleanOptionalAction, default=False,
    help="learn a metric every kernel shares, one scale a standardised coordinate "
    "(automatic relevance determination; see jaxirl.families.rbf), with the widths "
    "(--width-method learned): the kernels become functions of the coordinates along "
    "which the expert and the policy differ")
WIDTH_LR = option("width_lr", "--width-lr", type=float, default=0.05,
                  help="Adam step of the learned log widths")
WIDTH_REG = option("width_reg", "--width-reg", type=float, default=0.1,
                   help="pull of learned log widths toward their initial values")
LEARN_CENTRES = option("learn_centres", "--learn-centres", action="store_true",
                       help="learned width method: move centres too")

# the reward's units: the RBF reward's, and the null kernel baselines' distances
SCALE_FLOOR = option(
    "scale_floor", "--scale-floor", type=float, default=1.0,
    help="the reward's standardised units are at least this fraction of the spread "
    "of the environment's start states, per coordinate (a very steady demonstrator "
    "otherwise gives a needle of a reward); a coordinate the reset does not "
    "randomise, or that the expert leaves as it was drawn, is scaled with the "
    "others; 0: the expert's own std (default: %(default)s; --geometry expert only)")
GEOMETRY = option(
    "geometry", "--geometry", default="expert", choices=tuple(GEOMETRIES),
    help="the units the reward measures distance in: expert, the expert's std (with "
    "--scale-floor); relevance, inferred from the demonstrations and the start "
    "states: never narrower than where a learner starts, coordinates the expert "
    "leaves as they were drawn all but ignored, --scale-floor unused (see "
    "jaxirl.geometry)")
CONTRAST = option(
    "contrast", "--contrast", action=argparse.BooleanOptionalAction, default=True,
    help="--geometry expert: shrink what no action moves and the expert does not "
    "follow (moving distractors; not a target the expert goes to) to a twentieth, so "
    "the reward ignores it (see jaxirl.geometry); on by default")

# feature matching's reward step
ACTION_COST = option(
    "action_cost", "--action-cost", action="store_true",
    help="a reward of the state and the action, the state reward plus a learned "
    "weight on the action's mean square (continuous actions; see "
    "jaxirl.families.action_cost), for tasks that charge for the action")
LR = option("lr", "--lr", type=float, default=1.0,
            help="step size of the reward weights (the report's 0.01 leaves the reward "
            "too weak for PPO: see the docs, method page)")
LR_DECAY = option("lr_decay", "--lr-decay", type=float, default=1.0,
                  help="per-epoch decay of --lr")
L2 = option("l2", "--l2", type=float, default=0.0,
            help="L2 penalty on the reward weights")

UNITS = (GEOMETRY, SCALE_FLOOR, CONTRAST)
FEATURE_MATCHING = (ACTION_COST, LR, LR_DECAY, L2)
RBF = (K, WIDTH_METHOD, K_CANDIDATES, BANDIT_TRIALS, COVERAGE, OUTSIDE, ARD, WIDTH_LR,
       WIDTH_REG, LEARN_CENTRES, *UNITS, *FEATURE_MATCHING)
