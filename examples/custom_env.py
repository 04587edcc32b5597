"""IRL on an environment of your own: no registry entry, no gymnasium original.

A small ``brax.envs.Env`` is defined here (a damped point mass that should be brought to
the origin), demonstrations come from a scripted controller, the RBF reward is learned
by the same pipeline ``python -m jaxirl.train`` runs, and a fresh PPO policy trained on
the learned reward is evaluated under the true reward in the JAX environment itself.

What the toolkit needs of an environment (``envs.EnvSpec``; only the first three are
required): ``name``, ``make`` (the constructor of a ``brax.envs.Env`` with
``reset(rng) -> State``, ``step(state, action) -> State``, ``observation_size``,
``action_size``, and ``discrete_actions = True`` if its actions are integers),
``time_limit``; optionally ``action_bounds`` (continuous actions are clipped to it,
default ``[-1, 1]``), ``state_reward`` and
``grid_ranges`` (correlations and figures), ``transition_reward`` (EPIC),
``scripted_policy`` (demonstrations without PPO), ``terminates`` (False for a
fixed horizon) and ``expert_ppo`` (PPOConfig fields of a PPO demonstrator). Every
setting of the run is derived from these facts (``jaxirl.task_settings``). A bare
``brax.envs.Env`` object works too (``RunConfig(env=my_env)``).

    python examples/custom_env.py [--out runs/custom] [--epochs 4] [--eval-episodes 50]
"""

from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import envs  # noqa: E402  (first: envs/_process.py quiets brax's import)
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from brax.envs.base import Env, State  # noqa: E402
from envs.episodes import evaluate_policy  # noqa: E402
from jaxirl import runs  # noqa: E402
from jaxirl.errors import USER_ERRORS  # noqa: E402
from jaxirl.run_config import RunConfig, unused_dir  # noqa: E402


class PointMass(Env):
    """``[x, v]``: ``v <- 0.9 v + 0.1 clip(a, -1, 1)``, ``x <- x + 0.1 v``; reward
    ``-x^2`` of the state reached; starts at ``x ~ U(-1, 1)``, ``v = 0``."""

    discrete_actions = False
    max_episode_steps = 100

    def reset(self, rng: jax.Array) -> State:
        x = jax.random.uniform(rng, (), jnp.float32, -1.0, 1.0)
        s = jnp.stack([x, jnp.zeros(())])
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=s, obs=s, reward=zero, done=zero)

    def step(self, state: State, action: jax.Array) -> State:
        a = jnp.clip(jnp.asarray(action, jnp.float32).reshape(()), -1.0, 1.0)
        x, v = state.pipeline_state[0], state.pipeline_state[1]
        v = 0.9 * v + 0.1 * a
        x = x + 0.1 * v
        s = jnp.stack([x, v])
        return state.replace(pipeline_state=s, obs=s, reward=-(x**2))

    @property
    def observation_size(self) -> int:
        return 2

    @property
    def action_size(self) -> int:
        return 1

    @property
    def backend(self) -> str:
        return "jax"


def controller(obs: np.ndarray) -> np.ndarray:
    """A PD controller to the origin (the demonstrator)."""
    return np.clip(-3.0 * obs[:, 0] - 3.0 * obs[:, 1], -1, 1).astype(np.float32)[:, None]


SPEC = envs.EnvSpec(
    name="PointMass",
    make=PointMass,
    time_limit=PointMass.max_episode_steps,
    state_reward=lambda obs: -(obs[..., 0] ** 2),
    transition_reward=lambda obs, action, next_obs: -(next_obs[..., 0] ** 2),
    grid_ranges=((-1.0, 1.0), (-1.0, 1.0)),
    grid_points=32,
    slice_labels=("x", "v"),
    scripted_policy=controller,
    terminates=False,
)


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", help="run directory (default: "
                   "runs/custom-PointMass-s<seed>, or the first unused one after it)")
    p.add_argument("--epochs", type=int, default=None)
    p.add_argument("--ppo-updates", type=int, default=None)
    p.add_argument("--eval-episodes", type=int, default=50)
    p.add_argument("--cache-dir", default=None)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    out = args.out or unused_dir(f"runs/custom-PointMass-s{args.seed}")
    cfg = RunConfig(
        env=SPEC, demonstrator="scripted", epochs=args.epochs,
        ppo_updates=args.ppo_updates, eval_episodes=args.eval_episodes,
        baseline=False, out=out,
        cache_dir=args.cache_dir, seed=args.seed,
    ).resolved()
    row = runs.run(cfg, progress=False)
    r = row["returns"]
    rng = np.random.default_rng(0)
    random = float(np.mean(evaluate_policy(
        SPEC, lambda o: rng.uniform(-1, 1, (len(o), 1)).astype(np.float32), 50)))
    row["random_return"] = random
    expert, fresh = r["expert"]["mean"], r["learned_reward_policy"]["mean"]
    print(f"PointMass: demonstrator {expert:.2f}, random {random:.2f}, fresh PPO on the "
          f"learned reward {fresh:.2f} (normalised "
          f"{(fresh - random) / (expert - random):.2f}), bias control "
          f"{r['bias_control']['mean']:.2f}, still policy "
          f"{r['still_policy']['mean']:.2f}; corr(expert states) "
          f"{row['corr_expert']}, EPIC {row['epic']}")
    return row


if __name__ == "__main__":
    try:
        main()
    except USER_ERRORS as e:  # a bad input: one line; anything else keeps its traceback
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
