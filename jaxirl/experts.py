"""Train PPO experts on the true reward and record demonstrations (host side).

    python -m jaxirl.experts --env Pendulum-v1 --out runs/pendulum_demos.npz
    python -m jaxirl.experts --env CartPole-v1 --episodes 10 --max-steps 200 --seed 1 \\
        --out runs/cartpole_demos.npz

The expert is ``jaxirl.ppo`` with ``ppo.default_config(env)`` (``--steps`` overrides the
number of training environment steps), trained in the JAX port, then evaluated in the
gymnasium original (100 episodes, greedy policy, gymnasium seeds ``100000 + 1000 *
seed + i``), and the demonstrations are recorded in the gymnasium original with the
greedy policy (seeds ``seed + i``) and written by ``jaxirl.demos.save_demos``.
Defaults follow the report: CartPole-v1 10 episodes of 200 steps, Pendulum-v1 200 of
200, seals/CartPole-v0 10 of 500.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time

import jax
import numpy as np

import envs
from envs import gymnasium_adapter
from jaxirl import demos as demos_lib
from jaxirl import ppo

# (episodes, steps per episode) of the demonstrations.
DEMO_DEFAULTS = {
    "CartPole-v1": (10, 200),
    "Pendulum-v1": (200, 200),
    "seals/CartPole-v0": (10, 500),
}
EVAL_EPISODES = 100


def _eval_seed(seed: int) -> int:
    return 100_000 + 1000 * int(seed)


def expert_config(env_name: str, steps: int | None = None) -> ppo.PPOConfig:
    """The expert's ``PPOConfig``: the defaults, with ``steps`` env steps if given."""
    cfg = ppo.default_config(env_name)
    if steps is not None:
        if steps < cfg.batch_size:
            raise ValueError(
                f"--steps must be at least one PPO batch ({cfg.batch_size} steps for "
                f"{env_name}), got {steps}"
            )
        cfg = dataclasses.replace(cfg, num_updates=math.ceil(steps / cfg.batch_size))
    return cfg


def train_expert(
    env_name: str,
    seed: int = 0,
    *,
    steps: int | None = None,
    eval_episodes: int = EVAL_EPISODES,
) -> tuple[ppo.PPOState, np.ndarray]:
    """Trains PPO on the true reward and evaluates it in the gymnasium original.

    Args:
      env_name: one of ``envs.ENV_NAMES``.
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
    policy = ppo.as_numpy_policy(env_name, cfg, state)
    returns = gymnasium_adapter.evaluate_policy(
        env_name, policy, eval_episodes, seed=_eval_seed(seed)
    )
    return state, returns


def make_demos(
    env_name: str,
    *,
    episodes: int | None = None,
    max_steps: int | None = None,
    seed: int = 0,
    out: str | None = None,
    steps: int | None = None,
    expert: tuple[ppo.PPOState, np.ndarray] | None = None,
) -> demos_lib.Demonstrations:
    """Trains (or reuses) an expert and records demonstrations in gymnasium.

    Args:
      env_name: one of ``envs.ENV_NAMES``.
      episodes: demonstration episodes (default ``DEMO_DEFAULTS[env_name][0]``).
      max_steps: steps per episode, at most the time limit (default
        ``DEMO_DEFAULTS[env_name][1]``); shorter episodes end in a truncation.
      seed: training seed and base gymnasium seed of the demonstrations.
      out: when given, write the ``.npz`` there (atomically).
      steps: expert training steps (None: the default budget).
      expert: a ``(ppo_state, eval_returns)`` from ``train_expert(env_name, ...,
        steps=steps)`` to reuse instead of training.

    Returns:
      The ``Demonstrations``; ``metadata`` records the environment, seed, expert
      evaluation statistics, demonstration returns and the PPO config.
    """
    if env_name not in envs.ENV_NAMES:
        raise ValueError(
            f"unknown environment {env_name!r}; known: {', '.join(envs.ENV_NAMES)}"
        )
    d_episodes, d_steps = DEMO_DEFAULTS[env_name]
    episodes = d_episodes if episodes is None else int(episodes)
    max_steps = d_steps if max_steps is None else int(max_steps)
    limit = envs.TIME_LIMITS[env_name]
    if episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {episodes}")
    if not 1 <= max_steps <= limit:
        raise ValueError(
            f"--max-steps must be in [1, {limit}] for {env_name}, got {max_steps}"
        )
    cfg = expert_config(env_name, steps)
    t0 = time.perf_counter()
    if expert is None:
        expert = train_expert(env_name, seed, steps=steps)
        train_seconds = round(time.perf_counter() - t0, 2)
    else:
        train_seconds = None  # trained elsewhere
    state, eval_returns = expert
    policy = ppo.as_numpy_policy(env_name, cfg, state)
    eps = gymnasium_adapter.run_episodes(
        env_name, policy, episodes, seed=seed, max_steps=max_steps
    )
    meta = {
        "environment": env_name,
        "seed": int(seed),
        "expert_mean_return": float(np.mean(eval_returns)),
        "expert_std_return": float(np.std(eval_returns)),
        "expert_eval_episodes": len(eval_returns),
        "expert_eval_seed": _eval_seed(seed),
        "demo_mean_return": float(eps.returns.mean()),
        "demo_std_return": float(eps.returns.std()),
        "num_episodes": int(episodes),
        "max_steps": int(max_steps),
        "policy": "ppo, greedy",
        "train_steps": int(cfg.total_steps),
        "train_seconds": train_seconds,
        "ppo_config": dataclasses.asdict(cfg),
        "jax_version": jax.__version__,
    }
    demos = demos_lib.from_episodes(eps, meta)
    if out is not None:
        demos_lib.save_demos(out, demos)
    return demos


class _ArgError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line on stderr, no usage dump or traceback
        raise _ArgError(message)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="python -m jaxirl.experts",
        description="Train a PPO expert on the true reward and record demonstrations.",
    )
    p.add_argument("--env", required=True, help=f"one of {', '.join(envs.ENV_NAMES)}")
    p.add_argument("--out", required=True, help="output .npz path")
    p.add_argument("--episodes", type=int, default=None, help="demo episodes")
    p.add_argument("--max-steps", type=int, default=None, help="steps per demo episode")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=None, help="PPO training env steps")
    return p


def main(argv: list[str] | None = None) -> int:
    """CLI entry point; returns the exit status (2 on bad arguments)."""
    try:
        args = _parser().parse_args(argv)
    except _ArgError as err:
        print(f"error: {err} (see --help)", file=sys.stderr)
        return 2
    if args.env not in envs.ENV_NAMES:
        print(
            f"error: unknown environment {args.env!r}; choose one of "
            f"{', '.join(envs.ENV_NAMES)}",
            file=sys.stderr,
        )
        return 2
    if args.out.endswith("/") or os.path.isdir(args.out):
        print(
            f"error: --out {args.out!r} is a directory; give a file path",
            file=sys.stderr,
        )
        return 2
    out_dir = os.path.dirname(os.path.abspath(args.out))
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as err:
        print(f"error: cannot create the directory of --out: {err}", file=sys.stderr)
        return 2
    if not os.access(out_dir, os.W_OK):
        print(f"error: --out directory {out_dir!r} is not writable", file=sys.stderr)
        return 2
    try:
        expert_config(args.env, args.steps)
        d_ep, d_steps = DEMO_DEFAULTS[args.env]
        episodes = d_ep if args.episodes is None else args.episodes
        max_steps = d_steps if args.max_steps is None else args.max_steps
        if episodes < 1:
            raise ValueError(f"--episodes must be >= 1, got {episodes}")
        limit = envs.TIME_LIMITS[args.env]
        if not 1 <= max_steps <= limit:
            raise ValueError(
                f"--max-steps must be in [1, {limit}] for {args.env}, got {max_steps}"
            )
        t0 = time.perf_counter()
        expert = train_expert(args.env, args.seed, steps=args.steps)
        t_train = time.perf_counter() - t0
        demos = make_demos(
            args.env,
            episodes=episodes,
            max_steps=max_steps,
            seed=args.seed,
            out=args.out,
            steps=args.steps,
            expert=expert,
        )
    except (ValueError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    m = demos.metadata
    print(
        f"{args.env}: expert trained {m['train_steps']} steps and evaluated in "
        f"{t_train:.1f} s (compile included); gymnasium evaluation over "
        f"{m['expert_eval_episodes']} episodes: {m['expert_mean_return']:.1f} +- "
        f"{m['expert_std_return']:.1f}\n"
        f"demonstrations: {demos.num_episodes} episodes x <= {max_steps} steps "
        f"({demos.num_transitions} transitions), mean return "
        f"{m['demo_mean_return']:.1f} +- {m['demo_std_return']:.1f} -> {args.out}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
