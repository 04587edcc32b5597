"""The field's standard methods in one harness: ``--method rbf|poly|gail|airl|bc|nearest|pwil``.

Each method is a ``Method`` value (``base.py``) in a registry, as a reward family is a
``RewardFamily``: its epoch step has the shape ``step(state, expert) -> (state,
metrics)`` (a NamedTuple state, jittable and vmappable over seeds) and runs through
the same host loop, environments, demonstrations, PPO, evaluation and run directory
(``jaxirl.runs``):

===========  ===================================================  =====================
method       epoch step                                           the policy scored
===========  ===================================================  =====================
``rbf``      feature matching, adaptive RBF reward (``rbf.py``)    fresh PPO on the reward
``poly``     the same loop, polynomial features (the baseline)     fresh PPO on the reward
``airl``     ``jaxirl.adversarial``: AIRL's ``g(s) + gamma h(s')   fresh PPO on ``g``
             - h(s)`` discriminator, PPO on ``log D - log(1-D)``
``gail``     ``jaxirl.adversarial``: GAIL's ``D(s, a)``, PPO on     GAIL's own policy
             ``-log(1 - D)``
``bc``       ``jaxirl.bc``: maximum likelihood of the expert's      the BC policy
             actions under the PPO policy network
``nearest``  none: minus the distance to the nearest expert       fresh PPO on the reward
             state (a null kernel baseline, ``nearest.py``)
``pwil``     none: PPO on PWIL's reward, a greedy Wasserstein     its own policy (a
             coupling with the expert states (a null kernel       fresh one: nothing
             baseline, ``pwil.py``)                               is learned)
===========  ===================================================  =====================

Reward-learning methods (rbf, poly, airl) are scored by a fresh policy trained on the
final learned reward (with correlations and EPIC where the environment's spec has a
true reward), beside the controls, and their saved reward loads with
``jaxirl.load_reward``. Every policy's true return is measured over ``eval_episodes``
episodes in the original environment, normalised as ``(score - random) / (expert -
random)``. A sweep (``python -m jaxirl.sweep --methods``) runs a method's seeds stacked
through the same functions, seed ``s`` giving the numbers of a run with ``cfg.seed =
s``. A new method is one ``Method`` passed to ``register_method``.
"""

from __future__ import annotations

from jaxirl.methods.adversarial import (
    AIRL_METHOD,
    GAIL_METHOD,
    adversarial_machine,
    adversarial_ppo,
    gail_reward,
)
from jaxirl.methods.base import (
    LearnedReward,
    Method,
    Setup,
    SweepPart,
    get_method,
    get_methods,
    method_names,
    register_method,
)
from jaxirl.methods.bc import BC_METHOD, BC_STEPS
from jaxirl.methods.nearest import NEAREST_METHOD
from jaxirl.methods.poly import POLY_METHOD, run_baseline
from jaxirl.methods.pwil import PWIL_METHOD
from jaxirl.methods.rbf import RBF_METHOD, configurations
from jaxirl.methods.shared import scored_returns, sweep_config

for _m in (RBF_METHOD, POLY_METHOD, GAIL_METHOD, AIRL_METHOD, BC_METHOD, NEAREST_METHOD,
           PWIL_METHOD):
    register_method(_m)

BASELINE = POLY_METHOD  # what runs beside a method whose ``baseline`` is set

__all__ = [
    "AIRL_METHOD", "BASELINE", "BC_METHOD", "BC_STEPS", "GAIL_METHOD", "LearnedReward",
    "Method", "POLY_METHOD", "RBF_METHOD", "Setup", "SweepPart", "adversarial_machine",
    "adversarial_ppo", "configurations", "gail_reward", "get_method", "get_methods",
    "method_names", "register_method", "run_baseline", "scored_returns", "sweep_config",
]
