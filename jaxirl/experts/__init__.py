"""Train PPO experts on the true reward and record demonstrations (host side).

The library; its command line, ``python -m jaxirl.experts``, is ``__main__.py``.

The expert is ``jaxirl.ppo`` with ``ppo.default_config(env)`` (``steps`` overrides the
number of training environment steps), trained in the JAX port, then evaluated in the
gymnasium original (100 episodes, greedy policy, gymnasium seeds ``100000 + 1000 *
seed + i``), and the demonstrations are recorded in the gymnasium original with the
greedy policy (seeds ``seed + i``) and written by ``jaxirl.demos.save_demos``, or as
a Minari dataset by ``jaxirl.experts.minari_writer.save_minari`` (``make_demos``). The number
and length of the episodes default to the task's (``jaxirl.task_settings``).
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import numpy as np

import envs
from envs import episodes as episodes_lib
from jaxirl import demos as demos_lib
from jaxirl import ppo, task_settings
from jaxirl.errors import UserError
from jaxirl.evaluation import as_numpy_policy
from jaxirl.experts import minari_writer

EVAL_EPISODES = 100
DEMONSTRATORS = ("ppo", "scripted")
# How ``make_demos`` writes ``out``: an .npz file, or a Minari dataset id.


def check_npz_out(path: str | os.PathLike) -> str:
    """``path`` if it is a file path in a folder that exists (made) and is writable;
    else ``UserError``."""
    path = os.fspath(path)
    if path.endswith("/") or os.path.isdir(path):
        raise UserError(f"--out {path!r} is a directory; give a file path")
    out_dir = os.path.dirname(os.path.abspath(path))
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as err:
        raise UserError(f"cannot create the directory of --out: {err}") from None
    if not os.access(out_dir, os.W_OK):
        raise UserError(f"--out directory {out_dir!r} is not writable")
    return path


class OutFormat(NamedTuple):
    """Where demonstrations go, as a value.

    Attributes:
      check: ``out -> where``: raises ``UserError`` on an ``out`` it cannot write
        (called before any training); returns where the demonstrations will be.
      save: ``(out, demonstrations) -> None``.
    """

    check: Callable[[str], str]
    save: Callable[[str, demos_lib.Demonstrations], Any]


OUT_FORMATS: dict[str, OutFormat] = {
    "npz": OutFormat(check_npz_out, demos_lib.save_demos),
    "minari": OutFormat(minari_writer.check_new_dataset, minari_writer.save_minari),
}


def _eval_seed(seed: int) -> int:
    return 100_000 + 1000 * int(seed)


def expert_config(env_name: str, steps: int | None = None) -> ppo.PPOConfig:
    """The expert's ``PPOConfig``: the defaults, with ``steps`` env steps if given."""
    cfg = ppo.default_config(env_name)
    if steps is not None:
        if steps < cfg.batch_size:
            raise UserError(
                f"--steps must be at least one PPO batch ({cfg.batch_size} steps for "
                f"{env_name}), got {steps}"
            )
        cfg = dataclasses.replace(cfg, num_updates=math.ceil(steps / cfg.batch_size))
    return cfg


def demo_size(env_name: str, episodes: int | None, max_steps: int | None):
    """``(episodes, max_steps)`` of demonstrations, defaults filled from the spec.

    Raises:
      ValueError: for an unknown environment, fewer than 1 episode, or episodes
        outside ``[1, time limit]``.
    """
    spec = envs.get_spec(env_name)
    derived = task_settings.derive(spec)
    episodes = derived.demo_episodes if episodes is None else int(episodes)
    max_steps = derived.demo_steps if max_steps is None else int(max_steps)
    if episodes < 1:
        raise UserError(f"--episodes must be >= 1, got {episodes}")
    if not 1 <= max_steps <= spec.time_limit:
        raise UserError(
            f"--max-steps must be in [1, {spec.time_limit}] for {env_name}, got "
            f"{max_steps}"
        )
    return episodes, max_steps


def train_expert(
    env_name: str,
    seed: int = 0,
    *,
    steps: int | None = None,
    eval_episodes: int = EVAL_EPISODES,
) -> tuple[ppo.PPOState, np.ndarray]:
    """Trains PPO on the true reward and evaluates it in the gymnasium original.

    Args:
      env_name: a registered environment (``envs.env_names()``).
      seed: PRNG seed of the training run.
      steps: training environment steps (rounded up to whole PPO batches); None:
        the default config's budget.
      eval_episodes: gymnasium evaluation episodes (greedy policy).

    Returns:
      ``(ppo_state, eval_returns [eval_episodes])``; the policy's config is
      ``expert_config(env_name, steps)``.
    """
    cfg = expert_config(env_name, steps)
    init, train = ppo.make_ppo(env_name, cfg)
    run = jax.jit(lambda key: train(init(key), None)[0])
    state = jax.block_until_ready(run(jax.random.key(seed)))
    policy = as_numpy_policy(env_name, cfg, state)
    returns = episodes_lib.evaluate_policy(
        env_name, policy, eval_episodes, seed=_eval_seed(seed)
    )
    return state, returns


def scripted_demonstrator(env_name: str, seed: int = 0,
                          eval_episodes: int = EVAL_EPISODES):
    """``(policy, eval_returns)`` of the environment's hand-written controller.

    Raises:
      ValueError: if the environment's spec has no ``scripted_policy``.
    """
    policy = envs.get_spec(env_name).scripted_policy
    if policy is None:
        raise UserError(
            f"{env_name} has no scripted demonstrator; use --demonstrator ppo"
        )
    returns = episodes_lib.evaluate_policy(
        env_name, policy, eval_episodes, seed=_eval_seed(seed)
    )
    return policy, returns


def _policy_name(policy) -> str:
    doc = (policy.__doc__ or "").strip().splitlines()
    return f"scripted: {policy.__name__}" + (f" ({doc[0]})" if doc else "")


def with_action_noise(env_name: str, policy, fraction: float, seed: int):
    """``policy`` with each action replaced, with probability ``fraction``, by a
    uniform random one (``EnvSpec.random_actions``; a numpy stream seeded by ``seed``)."""
    if fraction == 0.0:
        return policy
    spec, rng = envs.get_spec(env_name), np.random.default_rng([seed, 0xAC7])

    def noisy(obs):
        actions = np.array(policy(obs))
        swap = rng.random(len(obs)) < fraction
        actions[swap] = spec.random_actions(rng, len(obs))[swap]
        return actions

    return noisy


def with_obs_noise(eps, sigma: float, seed: int):
    """Gaussian sensor noise on recorded observations: per coordinate, ``sigma`` times
    that coordinate's standard deviation over all the episodes' observations."""
    if sigma == 0.0:
        return eps
    rng = np.random.default_rng([seed, 0x0B5])
    scale = sigma * np.concatenate(eps.observations).std(0)
    noisy = [(o + rng.normal(size=o.shape) * scale).astype(o.dtype)
             for o in eps.observations]
    return eps._replace(observations=noisy)


def check_noise(action_noise: float, obs_noise: float) -> None:
    """A ``UserError`` unless ``action_noise`` is in [0, 1] and ``obs_noise`` is a
    finite number >= 0."""
    if not 0.0 <= action_noise <= 1.0:
        raise UserError(f"--action-noise must be in [0, 1], got {action_noise}")
    if not (np.isfinite(obs_noise) and obs_noise >= 0.0):
        raise UserError(f"--obs-noise must be a finite number >= 0, got {obs_noise}")


def _demonstrator(env_name: str, demonstrator: str, *, seed: int, steps: int | None,
                  cfg: ppo.PPOConfig, expert: tuple[ppo.PPOState, np.ndarray] | None):
    """``(policy, eval_returns, name, train_seconds)`` of ``make_demos``'s
    demonstrator: the scripted controller, the given ``expert`` or a PPO expert
    trained here (``train_seconds`` None unless trained here)."""
    t0 = time.perf_counter()
    train_seconds = None  # trained elsewhere, or not trained
    if demonstrator == "scripted":
        policy, eval_returns = scripted_demonstrator(env_name, seed)
        return policy, eval_returns, _policy_name(policy), train_seconds
    if expert is None:
        expert = train_expert(env_name, seed, steps=steps)
        train_seconds = round(time.perf_counter() - t0, 2)
    state, eval_returns = expert
    policy = as_numpy_policy(env_name, cfg, state)
    return policy, eval_returns, "ppo, greedy", train_seconds


def _metadata(env_name, seed, eval_returns, eps, episodes, max_steps, name,
              action_noise, obs_noise, train_seconds, ppo_cfg) -> dict:
    """A demonstrations file's metadata (``make_demos``); ``ppo_cfg`` None for a
    demonstrator that is not PPO."""
    return {
        "environment": envs.get_spec(env_name).name,
        "seed": int(seed),
        "expert_mean_return": float(np.mean(eval_returns)),
        "expert_std_return": float(np.std(eval_returns)),
        "expert_eval_episodes": len(eval_returns),
        "expert_eval_seed": _eval_seed(seed),
        "demo_mean_return": float(eps.returns.mean()),
        "demo_std_return": float(eps.returns.std()),
        "num_episodes": int(episodes),
        "max_steps": int(max_steps),
        "policy": name,
        "action_noise": float(action_noise),
        "obs_noise": float(obs_noise),
        "train_steps": None if ppo_cfg is None else int(ppo_cfg.total_steps),
        "train_seconds": train_seconds,
        "ppo_config": None if ppo_cfg is None else dataclasses.asdict(ppo_cfg),
        "jax_version": jax.__version__,
    }


def make_demos(
    env_name: str,
    *,
    episodes: int | None = None,
    max_steps: int | None = None,
    seed: int = 0,
    out: str | None = None,
    steps: int | None = None,
    expert: tuple[ppo.PPOState, np.ndarray] | None = None,
    demonstrator: str = "ppo",
    action_noise: float = 0.0,
    obs_noise: float = 0.0,
    out_format: str = "npz",
) -> demos_lib.Demonstrations:
    """Trains (or reuses) an expert and records demonstrations in gymnasium.

    Args:
      env_name: a registered environment (``envs.env_names()``).
      episodes: demonstration episodes (default: the task's, ``jaxirl.task_settings``).
      max_steps: steps per episode, at most the time limit (default: the spec's
        ``irl.demo_steps``); shorter episodes end in a truncation.
      seed: training seed and base gymnasium seed of the demonstrations.
      out: when given, where to write them: an ``.npz`` path (written atomically),
        or with ``out_format="minari"`` a Minari dataset id, made under
        ``$MINARI_DATASETS_PATH`` (``jaxirl.experts.minari_writer.save_minari``).
      steps: expert training steps (None: the default budget).
      expert: a ``(ppo_state, eval_returns)`` from ``train_expert(env_name, ...,
        steps=steps)`` to reuse instead of training.
      demonstrator: ``"ppo"`` (a PPO expert) or ``"scripted"`` (the spec's
        hand-written controller, evaluated the same way).
      action_noise: the fraction of the demonstrator's actions replaced by uniform
        random ones while recording (``with_action_noise``; the evaluation
        statistics are the clean demonstrator's, the demonstration returns the
        noisy one's).
      obs_noise: Gaussian noise on the recorded observations, in units of each
        coordinate's standard deviation (``with_obs_noise``).
      out_format: a key of ``OUT_FORMATS``, ``"npz"`` or ``"minari"``; the metadata is the
        same in both (a Minari dataset keeps it in its ``jaxirl`` metadata entry).

    Returns:
      The ``Demonstrations``; ``metadata`` records the environment, seed, the
      demonstrator (``policy``), its evaluation statistics, demonstration returns and
      the PPO config (PPO experts).
    """
    if demonstrator not in DEMONSTRATORS:
        raise UserError(
            f"unknown demonstrator {demonstrator!r}; choose one of "
            f"{', '.join(DEMONSTRATORS)}"
        )
    if out_format not in OUT_FORMATS:
        raise UserError(
            f"unknown format {out_format!r}; choose one of {', '.join(OUT_FORMATS)}"
        )
    episodes, max_steps = demo_size(env_name, episodes, max_steps)
    check_noise(action_noise, obs_noise)
    if out is not None:  # before any training
        OUT_FORMATS[out_format].check(out)
    cfg = expert_config(env_name, steps)
    policy, eval_returns, name, train_seconds = _demonstrator(
        env_name, demonstrator, seed=seed, steps=steps, cfg=cfg, expert=expert
    )
    eps = episodes_lib.run_episodes(
        env_name, with_action_noise(env_name, policy, action_noise, seed), episodes,
        seed=seed, max_steps=max_steps,
    )
    eps = with_obs_noise(eps, obs_noise, seed)
    meta = _metadata(env_name, seed, eval_returns, eps, episodes, max_steps, name,
                     action_noise, obs_noise, train_seconds,
                     cfg if demonstrator == "ppo" else None)
    demos = demos_lib.from_episodes(eps, meta)
    if out is not None:
        OUT_FORMATS[out_format].save(out, demos)
    return demos

