"""Where a seed becomes keys: the one place a run's parts get their keys and the
gymnasium seeds of their evaluations, so a sweep's configuration and a single run with
the same seed give the same numbers."""

from __future__ import annotations

from typing import NamedTuple

import jax

from jaxirl.types import PRNGKey


class RunKeys(NamedTuple):
    """The keys of a run's parts, all from its seed."""

    irl: PRNGKey  # the IRL state (policy initialisation, rollouts)
    fresh: PRNGKey  # fresh policies on a final reward (and the baseline's)
    random_weights: PRNGKey  # the random-reward control's weights
    control: PRNGKey  # the controls' fresh policies


def run_keys(seed: int) -> RunKeys:
    """``RunKeys`` of ``seed``."""
    fresh, random_weights, control, _ = jax.random.split(jax.random.key(seed + 1), 4)
    return RunKeys(jax.random.key(seed), fresh, random_weights, control)


_EVAL_SEEDS = {
    "irl_policy": 10_001, "fresh": 10_002, "control": 10_003, "random": 10_004,
    "still": 10_005,
}


def eval_seed(role: str) -> int:
    """Base seed of the evaluation episodes of a policy in ``role`` (``irl_policy``,
    ``fresh``, ``control``, ``random``, ``still``): the same episodes for a run and a
    sweep."""
    return _EVAL_SEEDS[role]
