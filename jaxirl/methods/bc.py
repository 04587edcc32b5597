"""``bc``: behavioural cloning (``jaxirl.bc``) as a method, scored by its policy.

``BC_STEPS`` Adam steps of maximum likelihood of the expert's actions under the PPO
policy network, spread over the run's epochs; no reward to transfer or control.
"""

from __future__ import annotations

import functools
import math

from jaxirl import adversarial, bc
from jaxirl.methods.base import Method, Setup
from jaxirl.methods.shared import initial_states
from jaxirl.pipeline import Machine, shapes, static_config

BC_STEPS = 3000


def bc_machine(cfg) -> Machine:
    """BC's ``Machine``: ``BC_STEPS`` Adam steps over ``cfg.epochs`` epochs."""
    return _bc(math.ceil(BC_STEPS / int(cfg.epochs)), *shapes(cfg))


@functools.lru_cache(maxsize=8)
def _bc(steps_per_epoch, *shapes) -> Machine:
    static = static_config(*shapes)
    step = bc.make_bc(static, bc.BCConfig(steps_per_epoch=steps_per_epoch))
    # eager: jitted, the expert's observation statistics differ in their last bits
    return Machine(step, static, step.init)


def setup(cfg, data, seeds=None) -> Setup:
    """BC's initial state (the PPO policy network's initialisation), or states stacked
    over ``seeds``, and its compiled epoch step."""
    m, expert = bc_machine(cfg), adversarial.expert_data(data)
    return Setup(m, initial_states(lambda key: m.init(key, expert,
                                                          bc.make_bc_hparams()),
                                   cfg, seeds), expert)


BC_METHOD = Method(name="bc", label="behavioural cloning", short="BC",
                   scored_policy="bc_policy", setup=setup)
