"""The field's standard methods in one harness: ``--method rbf|poly|gail|airl|bc``.

Every method is an epoch step of the same shape (``step(state, expert) -> (state,
metrics)``, a NamedTuple state, jittable and vmappable over seeds) run by the same host
loop (``jaxirl.pipeline.run_epochs``, through ``jaxirl.runs._train_irl``: progress,
metrics.jsonl and a checkpoint after every epoch, resume), on the same environments,
demonstrations, PPO, evaluation and run directory:

=========  ===================================================  =====================
method     epoch step                                           the policy scored
=========  ===================================================  =====================
``rbf``    feature matching, adaptive RBF reward (``runs.run``)  fresh PPO on the reward
``poly``   the same loop, polynomial features (the baseline)     fresh PPO on the reward
``airl``   ``jaxirl.adversarial``: AIRL's ``g(s) + gamma h(s')   fresh PPO on ``g``
           - h(s)`` discriminator, PPO on ``log D - log(1-D)``
``gail``   ``jaxirl.adversarial``: GAIL's ``D(s, a)``, PPO on     GAIL's own policy
           ``-log(1 - D)``
``bc``     ``jaxirl.bc``: maximum likelihood of the expert's      the BC policy
           actions under the PPO policy network
=========  ===================================================  =====================

Reward-learning methods (rbf, poly, airl) are scored, as the harness always has, by a
fresh policy trained on the final learned reward (with correlations and EPIC where the
environment's spec has a true reward), and their saved reward loads with
``jaxirl.load_reward``. GAIL's discriminator is a function of the learner's current
state-action distribution, not a reward meant to transfer: GAIL is scored by the
policy trained against it, BC by its cloned policy. Every policy's true return is
measured over ``eval_episodes`` gymnasium episodes, normalised as ``(score - random) /
(expert - random)``. A sweep (``python -m jaxirl.sweep --methods``) runs a method's
seeds stacked through the same functions (``setup(cfg, data, seeds)``,
``scored_returns``), seed ``s`` giving the numbers of a run with ``cfg.seed = s``.

Choices made here: the adversarial methods' PPO is the harness's with return
normalisation, a discount of at most 0.95 (or the environment spec's
``adversarial_gamma``: 0.995 on brax's) and the learning rate annealed to a tenth
over the run (``adversarial_ppo``; also for the fresh policy on AIRL's ``g``); without
normalisation GAIL on seals/CartPole-v0 stalled on most seeds, with the harness's
discount and constant rate on some. Their default epochs are twice the environment's
(``run_config.METHOD_EPOCH_SCALE``; 10 of 60 updates on seals/CartPole-v0, about 6e5
environment steps). BC runs ``BC_STEPS`` Adam steps spread over the epochs. The
controls (constant and random rewards) run for poly (the linear family's controls) and
for AIRL (``g``'s head zeroed with bias 1, and a freshly initialised ``g``); GAIL and BC
have no reward to control.
"""

from __future__ import annotations

import functools
import math
import os
import time
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax

from jaxirl import (
    adversarial,
    bc,
    checkpoint,
    config,
    distributed,
    outputs,
    pipeline,
    plots,
    ppo,
    runs,
)
from jaxirl.errors import UserError
from jaxirl.evaluation import summarise_returns
from jaxirl.families import MLP_REWARD, POLY
from jaxirl.families import mlp as mlp_family
from jaxirl.irl import make_irl
from jaxirl.pipeline import Machine, index, stack
from jaxirl.run_config import RunConfig, run_keys
from jaxirl.widths import init_poly

METHODS = ("rbf", "poly", "gail", "airl", "bc")
REWARD_METHODS = ("rbf", "poly", "airl")
# The policy whose return is the method's score (a key of the row's ``returns``).
SCORED_POLICY = {"rbf": "learned_reward_policy", "poly": "learned_reward_policy",
                 "airl": "learned_reward_policy", "gail": "irl_policy",
                 "bc": "bc_policy"}
BC_STEPS = 3000

_LABELS = {
    "rbf": "RBF feature matching",
    "poly": "polynomial feature matching",
    "gail": "GAIL",
    "airl": "AIRL",
    "bc": "behavioural cloning",
}


# --------------------------------------------------------------------- machines
def _static(env, ppo_updates, rollout_envs, rollout_steps,
            **ppo_overrides) -> config.StaticConfig:
    """The harness's static config (``pipeline.make_machine``'s), PPO overridden."""
    pcfg = ppo.default_config(env, warm_start=True, num_updates=ppo_updates,
                              **ppo_overrides)
    return config.StaticConfig(env_name=env, ppo=pcfg, rollout_envs=rollout_envs,
                               rollout_steps=rollout_steps)


def _shapes(cfg: RunConfig) -> tuple:
    """What shapes a compiled program: environment, PPO updates, rollout size."""
    return cfg.env, int(cfg.ppo_updates), int(cfg.rollout_envs), int(cfg.expert_steps)


def adversarial_ppo(cfg: RunConfig) -> dict:
    """The adversarial methods' overrides of the harness's PPO: return normalisation
    (a discriminator's reward has no fixed scale), the discount of the environment's
    spec (``IRLDefaults.adversarial_gamma``; by default the environment's, at most 0.95,
    as imitation's GAIL and AIRL tutorials use), and the learning rate annealed
    linearly to a tenth over the whole run (``epochs * ppo_updates`` updates), so the
    policy settles once the discriminator does."""
    gamma = cfg.spec.irl.adversarial_gamma
    if gamma is None:
        gamma = min(ppo.default_config(cfg.env).gamma, 0.95)
    return dict(normalize_reward=True, gamma=gamma,
                anneal_lr=True, anneal_floor=0.1,
                anneal_horizon=int(cfg.epochs) * int(cfg.ppo_updates))


def _frozen_overrides(cfg: RunConfig) -> tuple:
    return tuple(sorted(adversarial_ppo(cfg).items()))


def gail_reward(cfg: RunConfig) -> str:
    """GAIL's policy reward for ``cfg``: the logit ``log D - log(1 - D)`` where episodes
    terminate (``cfg.absorbing``, which also gives the discriminator its absorbing
    state, ``AdversarialConfig.absorbing``), ``-log(1 - D)`` (the original's) where
    they do not.

    ``-log(1 - D)`` is positive everywhere, so on a task that ends when it succeeds
    (Acrobot, the MountainCars) it pays the policy to keep the episode going, the
    survival bias of Kostrikov et al. (2019); the logit is negative where the
    discriminator sees the policy (on Acrobot-v1, 3 seeds: 0.528 +- 0.153 normalised
    with ``-log(1 - D)``, 0.985 +- 0.002 with the logit). Alone, the logit has the
    opposite bias where the expert never terminates (brax/inverted_pendulum with the
    spring backend: 0.224). Paying every step relative to the absorbing state's value
    (see ``jaxirl.adversarial``) lifts that to 0.569, and to 0.899 with brax's own
    discount; the original reward without absorbing states (``--no-absorbing``) still
    does better there (1.03). With the positional backend, the default there now, the
    logit scores 0.255, 1.000 and 1.000. On fixed-horizon tasks the original's reward
    stays (seals/CartPole-v0: 500 on every seed)."""
    return "logit" if cfg.absorbing else "softplus"


def adversarial_machine(cfg: RunConfig, kind: str) -> Machine:
    """The GAIL or AIRL ``Machine`` of ``cfg`` (``adversarial_ppo``, ``gail_reward``);
    memoised like ``pipeline.make_machine``."""
    return _adversarial(kind, gail_reward(cfg), bool(cfg.absorbing),
                        _frozen_overrides(cfg), *_shapes(cfg))


@functools.lru_cache(maxsize=8)
def _adversarial(kind, reward, absorbing, overrides, *shapes) -> Machine:
    static = _static(*shapes, **dict(overrides))
    adv = adversarial.make_adversarial(
        static, adversarial.AdversarialConfig(kind, gail_reward=reward,
                                              absorbing=absorbing)
    )
    return Machine(adv, static)


def mlp_machine(cfg: RunConfig) -> Machine:
    """The frozen-reward IRL step for fresh policies on an MLP reward (AIRL's ``g``),
    with the adversarial methods' PPO (``adversarial_ppo``)."""
    return _mlp(_frozen_overrides(cfg), *_shapes(cfg))


@functools.lru_cache(maxsize=8)
def _mlp(overrides, *shapes) -> Machine:
    static = _static(*shapes, **dict(overrides))
    return Machine(make_irl(static, MLP_REWARD), static)


def bc_machine(cfg: RunConfig) -> Machine:
    """BC's ``Machine``: ``BC_STEPS`` Adam steps over ``cfg.epochs`` epochs."""
    return _bc(math.ceil(BC_STEPS / int(cfg.epochs)), *_shapes(cfg))


@functools.lru_cache(maxsize=8)
def _bc(steps_per_epoch, *shapes) -> Machine:
    static = _static(*shapes)
    return Machine(bc.make_bc(static, bc.BCConfig(steps_per_epoch=steps_per_epoch)),
                   static)


class Setup(NamedTuple):
    """A method's compiled step, initial state and the ``expert`` its step takes."""

    machine: Machine
    state: Any
    expert: Any


def setup(cfg: RunConfig, data: pipeline.RunData,
          seeds: Sequence[int] | None = None) -> Setup:
    """The ``Setup`` of ``cfg.method`` (poly, gail, airl or bc): its state for
    ``cfg.seed`` or, given ``seeds``, its states for those seeds stacked (a sweep's),
    seed ``s``'s the same as a run's with ``cfg.seed = s``."""
    if cfg.method == "poly":
        m, expert = pipeline.make_machine(cfg, POLY), data.expert
        poly, hp = init_poly(data.fit_obs), pipeline.run_hparams(cfg, False)

        def init(key):
            return m.irl.init(key, poly, hp)
    elif cfg.method in adversarial.KINDS:
        m, expert = adversarial_machine(cfg, cfg.method), adversarial.expert_data(data)
        hp = adversarial.make_adversarial_hparams(cfg.method)

        def init(key):
            return m.irl.init(key, m.irl.init_params(jax.random.fold_in(key, 1), expert),
                              hp)
    elif cfg.method == "bc":
        m, expert = bc_machine(cfg), adversarial.expert_data(data)

        def init(key):
            return m.irl.init(key, expert, bc.make_bc_hparams())
    else:
        raise UserError(f"unknown method {cfg.method!r}; valid methods: "
                        f"{', '.join(METHODS)}")
    if seeds is None:
        return Setup(m, init(run_keys(cfg.seed).irl), expert)
    return Setup(m, stack([init(run_keys(s).irl) for s in seeds]), expert)


def check_methods(names: Sequence[str]) -> None:
    """Raises a one-line ``UserError`` naming the valid methods if one of ``names``
    is not one (``rbf`` included)."""
    for name in names:
        if name not in METHODS:
            raise UserError(f"unknown method {name!r}; valid methods: "
                            f"{', '.join(METHODS)}")


# ------------------------------------------------------------------------ a run
def _validate(cfg: RunConfig) -> None:
    check_methods([cfg.method])
    for name in ("epochs", "ppo_updates", "eval_episodes", "rollout_envs"):
        if int(getattr(cfg, name)) < 1:
            raise UserError(f"--{name.replace('_', '-')} must be >= 1")


def _reward_machine(cfg: RunConfig, s: Setup, final) -> tuple[Machine, Any, Callable]:
    """``(machine, rewards, control_rewards)`` of a reward-learning method's final
    stacked states: the step that trains fresh policies on the learned rewards (on
    the host, stacked; AIRL's ``g``) and the maker of their controls."""
    params = distributed.fetch(final.reward_params)
    if cfg.method == "airl":
        return (mlp_machine(cfg), adversarial.recovered_reward(params),
                mlp_family.control_rewards)
    return s.machine, params, pipeline.control_rewards


def scored_returns(cfg: RunConfig, s: Setup, final, data, seeds: Sequence[int],
                   chunk_size: int | None = None,
                   callbacks: Sequence[pipeline.EpochCallback] = ()) -> tuple[Any, Any]:
    """``(returns [N, eval_episodes], rewards)`` of the policy that scores
    ``cfg.method`` (``SCORED_POLICY``), for final states stacked over ``seeds``.

    poly, airl: a fresh policy trained on each learned reward (``callbacks`` after its
    epochs), ``rewards`` the stacked rewards (AIRL's ``g``); gail, bc: the method's
    own policy, ``rewards`` None. Seed ``s``'s row is what ``run`` reports for
    ``cfg.seed = s`` (for poly and airl ``run`` trains the same fresh policy in
    ``runs._evaluate``, beside the controls).
    """
    if cfg.method in ("poly", "airl"):
        machine, rewards, _ = _reward_machine(cfg, s, final)
        fresh = pipeline.train_fresh(machine, cfg, rewards, seeds, data.expert,
                                     chunk_size, callbacks=callbacks)
        return pipeline.evaluate_policies(machine, fresh.ppo_state, cfg.eval_episodes,
                                          "fresh"), rewards
    return pipeline.evaluate_policies(s.machine, final.ppo_state, cfg.eval_episodes,
                                      "irl_policy"), None


def _evaluate(cfg: RunConfig, s: Setup, final, data) -> tuple[dict, Any]:
    """``(returns, learned reward or None)`` of a method's final stacked state."""
    meta = data.demos.metadata
    expert = {"mean": meta.get("expert_mean_return"),
              "std": meta.get("expert_std_return")}
    rand = summarise_returns(pipeline.random_policy_returns(cfg, cfg.eval_episodes))
    if cfg.method in ("poly", "airl"):
        machine, rewards, controls = _reward_machine(cfg, s, final)
        returns = runs._evaluate(cfg, machine, final._replace(reward_params=rewards),
                                 data, control_rewards=controls)
        return returns, index(rewards, 0)
    ev, _ = scored_returns(cfg, s, final, data, [cfg.seed])
    return {"expert": expert, SCORED_POLICY[cfg.method]: summarise_returns(ev[0]),
            "random_policy": rand}, None


def _figures(cfg: RunConfig, history: list[dict], final_params, expert_obs) -> None:
    """gap.png (poly); the learned reward on the spec's slice at three epochs and
    against the true reward (poly, airl), where the spec has a grid."""
    spec = cfg.spec
    if cfg.method == "poly":
        plots.plot_gap({"polynomial features": [h["gap"] for h in history]},
                       os.path.join(cfg.out, "gap.png"), spec.name)
    if cfg.method not in ("poly", "airl") or spec.grid_ranges is None:
        return
    to_reward = adversarial.recovered_reward if cfg.method == "airl" else (lambda p: p)
    outputs.write_reward_figures(cfg.out, spec, cfg.epochs, history, final_params,
                                 expert_obs, to_reward)


def run(cfg: RunConfig, *, resume: bool = False, progress: bool = True,
        log: Callable[[str], Any] = print) -> dict:
    """Runs (or resumes) one run of ``cfg.method`` in ``cfg.out``; returns its row.

    ``rbf`` is ``jaxirl.runs.run``; the others are set up here and share its epoch
    loop, checkpoints, evaluation and files (``config.json``, ``metrics.jsonl``,
    ``checkpoint.msgpack``, ``table_row.json``; ``reward.msgpack``/``reward.json`` for
    poly and AIRL's ``g``; figures where there is a reward to draw).
    """
    if cfg.method == "rbf":
        return runs.run(cfg, resume=resume, progress=progress, log=log)
    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    _validate(cfg)
    data = pipeline.load_data(cfg, log)
    timings["demos_s"] = time.perf_counter() - t0
    runs._prepare_dir(cfg, resume)
    s = setup(cfg, data)
    t1 = time.perf_counter()
    final, history = runs._train_irl(cfg, s.machine, s.state, s.expert, progress, log)
    timings["irl_s"] = time.perf_counter() - t1
    t1 = time.perf_counter()
    returns, learned = _evaluate(cfg, s, final, data)
    timings["eval_s"] = time.perf_counter() - t1
    agreement = {"corr_expert": None, "corr_grid": None, "epic": None}
    if learned is not None:
        checkpoint.save_reward(cfg.out, learned, {"env": cfg.spec.name,
                                                  "method": cfg.method})
        agreement = pipeline.agreements(cfg, stack([learned]), data)[0]
    timings["total_s"] = time.perf_counter() - t0
    _figures(cfg, history, index(jax.device_get(final.reward_params), 0)
             if learned is not None else None, data.expert_obs)
    last = history[-1] if history else {}
    row = {
        "env": cfg.spec.name, "method": cfg.method,
        "features": {"poly": "poly", "airl": "mlp"}.get(cfg.method),
        "width_method": None, "k": None, "k_source": None, "silhouette": None,
        "final_gap": last.get("gap"), "returns": returns,
        "normalised": runs._normalised(returns), **agreement,
        "scored_policy": SCORED_POLICY[cfg.method], "poly_baseline": None,
        "timings_s": {name: round(v, 2) for name, v in timings.items()},
    }
    checkpoint.atomic_write_json(os.path.join(cfg.out, "table_row.json"), row)
    return row


# -------------------------------------------------------------------- summaries
_POLICY_LABELS = {
    "expert": "expert",
    "irl_policy": "policy trained during the run",
    "learned_reward_policy": "fresh PPO on learned reward",
    "bc_policy": "behavioural cloning policy",
    "constant_control": "control: constant reward",
    "random_control": "control: random reward",
    "random_policy": "uniform random actions",
}


def format_summary(row: dict) -> str:
    """The table a run prints (``outputs.format_summary`` for rbf)."""
    method = row.get("method", "rbf")
    if method == "rbf":
        return outputs.format_summary(row)

    def fmt(x):
        if x is None or x.get("mean") is None:
            return "—"
        return f"{x['mean']:.1f} ± {x['std']:.1f}"

    gap = "" if row.get("final_gap") is None else f"  final gap={row['final_gap']:.4f}"
    lines = [f"{row['env']}  {_LABELS[method]}{gap}  (scored: {row['scored_policy']})",
             "", f"{'policy (true return)':<36}{'mean ± std':>18}{'normalised':>12}"]
    norm = row.get("normalised", {})
    for k, label in _POLICY_LABELS.items():
        if k in row["returns"]:
            n = "" if norm.get(k) is None else f"{norm[k]:.3f}"
            lines.append(f"{label:<36}{fmt(row['returns'][k]):>18}{n:>12}")
    if method in REWARD_METHODS:
        num = lambda x: "—" if x is None else f"{x:.3f}"  # noqa: E731
        lines += ["", f"reward vs true: corr(expert states)={num(row['corr_expert'])}  "
                  f"corr(grid)={num(row['corr_grid'])}  EPIC={num(row['epic'])}"]
    return "\n".join(lines)


__all__ = ["METHODS", "REWARD_METHODS", "SCORED_POLICY", "Setup", "check_methods",
           "format_summary", "run", "scored_returns", "setup"]
