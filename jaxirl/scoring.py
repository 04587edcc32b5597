"""The scores of a run: policies' true returns, normalised, rewards' agreement, and
the controls' rewards.

Host side: every policy is played greedily in the environment's original (gymnasium
where there is one), its episodes seeded by its role (``jaxirl.seeds.eval_seed``), so
a sweep's configuration and a single run with the same seed score the same episodes.
With several processes each plays the policies it owns and all get every row.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from envs.episodes import evaluate_policy
from envs.gymnasium_adapter import as_numpy_policy
from jaxirl import distributed, ppo
from jaxirl.evaluation import reward_agreement
from jaxirl.families import ActionCostParams
from jaxirl.pipeline import Machine, RunData, index
from jaxirl.seeds import eval_seed


@functools.lru_cache(maxsize=16)
def _greedy_policy(env, ppo_cfg) -> Callable:
    """The jitted greedy policy of ``env`` and ``ppo_cfg``: one function for every
    evaluation of a process, so it is traced once a shape."""
    return jax.jit(ppo.make_policy(env, ppo_cfg, True))


def evaluate_policies(machine: Machine, ppo_states, episodes: int,
                      role: str) -> np.ndarray:
    """Returns ``[N, episodes]`` of stacked greedy policies in the gymnasium original.

    One compiled policy for all; episodes seeded by ``eval_seed(role)``, so a
    configuration's return compares with a single run's. With several processes each
    plays the policies it owns (``jaxirl.distributed.owned_rows``), and every process
    gets all returns.
    """
    static = machine.static
    fn = _greedy_policy(static.env_name, static.ppo)
    # Sliced on the host (no per-leaf compiles), then put on the device once per policy,
    # not with every call of the episode loop.
    n = int(jax.tree.leaves(ppo_states.params)[0].shape[0])
    rows = distributed.owned_rows(ppo_states.params)
    params, obs_norm = distributed.rows_on_host(
        (ppo_states.params, ppo_states.obs_norm), rows
    )
    returns = [
        evaluate_policy(
            static.env_name,
            as_numpy_policy(fn, ppo.PolicyParams(index(params, i), index(obs_norm, i))),
            episodes, seed=eval_seed(role),
        )
        for i in range(len(rows))
    ]
    return distributed.gather_rows(
        rows, np.stack(returns) if returns else np.zeros((0, episodes)), n
    )


def random_policy_returns(cfg, episodes: int) -> np.ndarray:
    """``[episodes]`` returns of uniform random actions (the normalisation's zero)."""
    rng = np.random.default_rng(cfg.seed)
    spec = cfg.spec
    return evaluate_policy(spec, lambda obs: spec.random_actions(rng, len(obs)),
                           episodes, seed=eval_seed("random"))


def normalised(score: float | None, random: float, expert: float | None) -> float | None:
    """``(score - random) / (expert - random)``, as the imitation library reports it."""
    if score is None or expert is None or expert == random:
        return None
    return (score - random) / (expert - random)


def agreements(cfg, rewards, data: RunData) -> list[dict]:
    """``reward_agreement`` (correlations, EPIC) of each stacked reward (with several
    processes, each computes those of the rows it owns; all get every row's)."""
    n = int(jax.tree.leaves(rewards)[0].shape[0])
    rows = distributed.owned_rows(rewards)
    return distributed.gather_list(rows, [
        reward_agreement(cfg.env, index(rewards, int(i)), data.expert_obs,
                         data.transitions, seed=cfg.seed)
        for i in rows
    ], n)


def control_rewards(learned, key):
    """``(constant, random)`` control rewards shaped like a linear family's ``learned``
    reward (fields ``weights``, ``bias``, optionally ``mask``): weights 0 and bias 1;
    random normal weights scaled to the learned weights' norm, with the learned bias
    (0 unless absorbing states trained it: then the control has the learned value of
    ending an episode, and only the shape of the reward is random). Eager: under one
    ``jax.jit`` XLA fuses the norms with their neighbours and the random weights
    differ in their last bits. An action-cost reward's controls are its base's, with
    no action cost."""
    if isinstance(learned, ActionCostParams):
        zero = jnp.zeros_like(learned.weights)
        const, rand = control_rewards(learned.base, key)
        return (learned._replace(base=const, weights=zero),
                learned._replace(base=rand, weights=zero))
    const = learned._replace(
        weights=jnp.zeros_like(learned.weights), bias=jnp.ones_like(learned.bias)
    )
    scale = float(jnp.linalg.norm(learned.weights)) or 1.0
    w = jax.random.normal(key, learned.weights.shape) * getattr(learned, "mask", 1.0)
    rand = learned._replace(weights=w * scale / (jnp.linalg.norm(w) + 1e-12))
    return const, rand
