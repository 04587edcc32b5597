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
from jaxirl.evaluation import reward_agreement, shaped_true_epic
from jaxirl.families import ActionCostParams
from jaxirl.pipeline import Machine, RunData, index, stack
from jaxirl.ppo.rollout import first_episode_weights, first_episodes_return
from jaxirl.seeds import eval_seed, run_keys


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


@functools.lru_cache(maxsize=8)
def _true_reward_program(static, epochs: int) -> Callable:
    """The jitted ``key -> [epochs]``: PPO of ``static``'s settings trained on the
    environment's true reward, and after each epoch of its updates the true return of
    a rollout (as the IRL step measures ``rollout_return``)."""
    ppo_init, ppo_train = ppo.make_ppo(static.env_name, static.ppo)  # the true reward
    roll = ppo.make_rollout(static.env_name, static.ppo, static.rollout_envs,
                            static.rollout_steps)

    def epoch(state, key):  # one epoch of PPO updates, then its rollout's return
        state, _ = ppo_train(state, None)
        traj = roll(state, key)
        return state, first_episodes_return(traj, first_episode_weights(traj))

    def curve(key):
        k_ppo, key = jax.random.split(key)  # the initial policy a fresh one gets
        keys = jax.random.split(key, epochs)
        return jax.lax.scan(epoch, ppo_init(k_ppo), keys)[1]

    return jax.jit(curve)


def true_reward_curve(machine: Machine, cfg, epochs: int | None = None) -> np.ndarray:
    """``[epochs]``: PPO on the true reward with ``machine``'s settings and a fresh
    policy's initial policy, its true rollout return after every epoch, for
    ``epochs`` epochs (the fresh policy's; default ``cfg.fresh_budget``)."""
    key = run_keys(cfg.seed).fresh
    epochs = cfg.fresh_budget if epochs is None else int(epochs)
    return np.asarray(_true_reward_program(machine.static, epochs)(key))


def learnability(fresh_curve, true_curve, random: float, expert: float | None
                 ) -> dict:
    """How fast a fresh policy learns the task from the learned reward, against PPO
    on the true reward with the same settings, budget and initial policy: each one's
    true rollout return after every epoch (``fresh``, ``true_reward``) and
    ``auc_ratio``, the area under the normalised fresh curve over the area under the
    true-reward one (1: the learned reward teaches as fast as the true one; a reward
    that is right but slow to learn is below 1 however well its final policy does).
    ``auc_ratio`` is None where the normalisation or the true-reward area is 0
    (curves from ``pipeline.train_fresh``'s ``rollout_return`` and
    ``true_reward_curve``)."""
    fresh = np.asarray(fresh_curve, np.float64)
    true = np.asarray(true_curve, np.float64)
    ratio = None
    if expert is not None and expert != random:
        a, b = ((c - random) / (expert - random) for c in (fresh, true))
        ratio = float(a.sum() / b.sum()) if b.sum() > 0 else None
    return {"fresh": fresh.tolist(), "true_reward": true.tolist(), "auc_ratio": ratio}


def still_policy_returns(cfg, episodes: int) -> np.ndarray | None:
    """``[episodes]`` returns of the policy that does nothing (``EnvSpec.
    still_actions``: action 0, or the no-op), or None where the environment has no
    such action. A reference beside random actions: where acting costs, doing nothing
    can earn most of the normalised range (brax's reacher)."""
    spec = cfg.spec
    if spec.still_actions(1) is None:
        return None
    return evaluate_policy(spec, lambda obs: spec.still_actions(len(obs)), episodes,
                           seed=eval_seed("still"))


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


CONTROLS = ("bias_control", "flipped_bias_control", "random_control")


def epic_scale(cfg, data: RunData, random_reward=None) -> dict:
    """The rows that put a learned reward's EPIC distance on a scale, computed on the
    same kind of sample: ``shaped_true`` (the true reward scaled and shaped by a random
    potential: about 0) and, given the random control's reward, ``random_control``
    (about 0.707, uncorrelated); each ``{"epic", "epic_ci"}``."""
    out = {"shaped_true": shaped_true_epic(cfg.env, data.transitions, seed=cfg.seed)}
    if random_reward is not None:
        agree = agreements(cfg, stack([random_reward]), data)[0]
        out["random_control"] = {k: agree[k] for k in ("epic", "epic_ci")}
    return out


def control_rewards(learned, key, flip: bool = False) -> dict:
    """The controls of a linear family's ``learned`` reward (fields ``weights``,
    ``bias``, optionally ``mask``), each the learned reward less what its state
    weights learned:

    - ``bias_control``: state weights 0, the learned bias kept (0 unless absorbing
      states trained it: then it is the learned value of ending an episode);
    - ``flipped_bias_control`` (with ``flip``, where episodes terminate, and only if
      the bias is not 0): the same with the bias negated, so that neither sign of a
      constant reward (surviving paid, or ending paid) is missing from the controls;
    - ``random_control``: random normal state weights scaled to the learned weights'
      norm, the learned bias kept (only the reward's shape is random).

    An RBF reward's ``outside`` weight, where it learned one, counts among the state
    weights: 0 in the constant controls, random in the random one (drawn with the
    weights, the norm over both).

    An action-cost reward (``ActionCostParams``) keeps its learned action cost in
    every control: the controls are its base's. Eager: under one ``jax.jit`` XLA
    fuses the norms with their neighbours and the random weights differ in their last
    bits.

    Returns:
      ``{name: params}`` in ``CONTROLS``' order.
    """
    if isinstance(learned, ActionCostParams):
        return {name: learned._replace(base=base)
                for name, base in control_rewards(learned.base, key, flip).items()}
    # an RBF reward's learned outside weight is one more state weight
    outside = getattr(learned, "outside", None)
    if outside is None or not bool(jnp.any(outside != 0)):
        outside = None

    def with_weights(w: jax.Array):  # the state weights, the outside's last if any
        if outside is None:
            return learned._replace(weights=w)
        return learned._replace(weights=w[:-1], outside=w[-1].reshape(outside.shape))

    weights = learned.weights * getattr(learned, "mask", 1.0)
    draw = jax.random.normal(key, weights.shape) * getattr(learned, "mask", 1.0)
    if outside is not None:
        weights = jnp.append(weights, outside)
        draw = jnp.append(draw, jax.random.normal(jax.random.fold_in(key, 1)))
    const = with_weights(jnp.zeros_like(weights))
    out = {"bias_control": const}
    if flip and bool(jnp.any(learned.bias != 0)):
        out["flipped_bias_control"] = const._replace(bias=-learned.bias)
    scale = float(jnp.linalg.norm(weights)) or 1.0
    out["random_control"] = with_weights(
        draw * scale / (jnp.linalg.norm(draw) + 1e-12))
    return out
