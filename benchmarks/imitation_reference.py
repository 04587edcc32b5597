"""Reference numbers from the imitation library: its GAIL and AIRL tutorial settings on
seals/CartPole-v0, timed, in a virtual environment of its own.

    python benchmarks/imitation_reference.py [--venv ~/.cache/jaxirl/imitation-venv]
        [--demos PATH] [--methods gail,airl] [--gail-steps 200000]
        [--airl-steps 100000] [--episodes 100] [--json FILE]

imitation (with PyTorch, stable-baselines3 and seals) is never a dependency of jaxirl:
the first run creates ``--venv`` (``python -m venv``) and pip-installs
``imitation==1.0.1`` and ``seals`` into it, which needs pip to reach the package
registry (PyPI's PyTorch wheels bring their CUDA libraries: about 6 GB on disk, a few
minutes); then this script re-runs itself
inside that environment (``--inner``). Nothing is installed into the interpreter that
runs jaxirl.

The settings are those of imitation's tutorials ``3_train_gail`` and ``4_train_airl``
(seed 42, 8 environments; PPO batch 64, no entropy bonus, 5 epochs, discount 0.95, lr
4e-4 for GAIL and 5e-4, clip 0.1, value coefficient 0.1 for AIRL; GAIL: BasicRewardNet,
demo batch 1024, replay 512, 8 discriminator updates per round, 200,000 steps; AIRL:
BasicShapedRewardNet, demo batch 2048, replay 512, 16 updates per round, 100,000 steps
in the tutorial's FAST mode, 2,000,000 otherwise), both with RunningNorm inputs. One
difference: the tutorials download a PPO expert from a model hub, which this
workplace cannot reach; the demonstrations here are jaxirl's own (``--demos``, default
the cached seals/CartPole-v0 expert's 10 x 500-step episodes of seed 0, made by
``python -m jaxirl.experts --env seals/CartPole-v0`` or any ``jaxirl.train`` run on
it), so both libraries imitate the same episodes. The learner is evaluated as the
tutorials do (``evaluate_policy``, ``--episodes`` episodes, stochastic actions) and,
for comparison with jaxirl's evaluation, greedily in a fresh seals env. ``--json FILE``
also writes each method's figures with the command, commit, versions, device and date
(of the process that runs jaxirl; the rows carry imitation's and torch's versions).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import venv as venv_lib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

PACKAGES = ["imitation==1.0.1", "seals"]
SEED = 42


def _default_demos() -> str:
    """The cached seed-0 expert's demonstrations of ``python -m jaxirl.train --env
    seals/CartPole-v0`` (inside the imitation venv, without jaxirl, --demos is passed)."""
    try:
        from jaxirl import pipeline
        from jaxirl.run_config import RunConfig
    except ImportError:
        return ""
    return pipeline.demos_path(RunConfig(env="seals/CartPole-v0").resolved())


def _venv_python(path: str) -> str:
    return os.path.join(path, "bin", "python")


def ensure_venv(path: str) -> str:
    """``path``'s python, after creating the venv and installing imitation there."""
    py = _venv_python(path)
    marker = os.path.join(path, ".jaxirl-imitation-ready")
    if os.path.exists(marker):
        return py
    print(f"creating {path} and installing {' '.join(PACKAGES)} (first run only) ...",
          flush=True)
    venv_lib.create(path, with_pip=True, clear=True)
    subprocess.run([py, "-m", "pip", "install", "--quiet", "--upgrade", "pip"],
                   check=True)
    subprocess.run([py, "-m", "pip", "install", "--quiet", *PACKAGES], check=True)
    with open(marker, "w") as f:
        f.write(" ".join(PACKAGES) + "\n")
    return py


# ------------------------------------------------------- inside the venv only
def _trajectories(path: str):
    """jaxirl's demonstrations file (numpy only) as imitation ``Trajectory``s."""
    import numpy as np
    from imitation.data.types import Trajectory

    d = np.load(path, allow_pickle=False)
    meta = json.loads(str(d["metadata"]))
    obs, acts = d["observations"], d["actions"]
    starts, lengths = d["episode_starts"], d["episode_lengths"]
    trajs, t0 = [], 0
    for s, n in zip(starts, lengths, strict=True):
        # terminal: the episode ended (imitation's rollouts mark seals' fixed-horizon
        # ends so too); ``terminations`` says whether it was a true termination.
        trajs.append(Trajectory(obs=obs[s : s + n + 1].astype(np.float32),
                                acts=acts[t0 : t0 + n].astype(np.int64), infos=None,
                                terminal=True))
        t0 += n
    return trajs, meta


def _greedy_returns(learner, episodes: int) -> list[float]:
    import gymnasium as gym
    import seals  # noqa: F401  (registers seals/CartPole-v0)

    env = gym.make("seals/CartPole-v0")
    out = []
    for i in range(episodes):
        obs, _ = env.reset(seed=10_000 + i)
        done, total = False, 0.0
        while not done:
            act, _ = learner.predict(obs, deterministic=True)
            obs, r, term, trunc, _ = env.step(act)
            total += float(r)
            done = term or trunc
        out.append(total)
    return out


def _random_returns(episodes: int) -> list[float]:
    import gymnasium as gym
    import seals  # noqa: F401

    env = gym.make("seals/CartPole-v0")
    env.action_space.seed(SEED)
    out = []
    for i in range(episodes):
        env.reset(seed=20_000 + i)
        done, total = False, 0.0
        while not done:
            _, r, term, trunc, _ = env.step(env.action_space.sample())
            total += float(r)
            done = term or trunc
        out.append(total)
    return out


def inner(args) -> int:
    import imitation
    import numpy as np
    import torch
    from imitation.algorithms.adversarial.airl import AIRL
    from imitation.algorithms.adversarial.gail import GAIL
    from imitation.rewards.reward_nets import BasicRewardNet, BasicShapedRewardNet
    from imitation.util.networks import RunningNorm
    from imitation.util.util import make_vec_env
    from stable_baselines3 import PPO
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.ppo import MlpPolicy

    torch.set_num_threads(max(1, os.cpu_count() or 1))
    trajs, meta = _trajectories(args.demos)
    expert = float(meta["expert_mean_return"])
    rand = float(np.mean(_random_returns(args.episodes)))
    results = []
    for method in args.methods.split(","):
        env = make_vec_env("seals:seals/CartPole-v0", rng=np.random.default_rng(SEED),
                           n_envs=8)
        if method == "gail":
            learner = PPO(env=env, policy=MlpPolicy, batch_size=64, ent_coef=0.0,
                          learning_rate=0.0004, gamma=0.95, n_epochs=5, seed=SEED)
            net = BasicRewardNet(env.observation_space, env.action_space,
                                 normalize_input_layer=RunningNorm)
            trainer = GAIL(demonstrations=trajs, demo_batch_size=1024,
                           gen_replay_buffer_capacity=512, n_disc_updates_per_round=8,
                           venv=env, gen_algo=learner, reward_net=net)
            steps = args.gail_steps
        else:
            learner = PPO(env=env, policy=MlpPolicy, batch_size=64, ent_coef=0.0,
                          learning_rate=0.0005, gamma=0.95, clip_range=0.1,
                          vf_coef=0.1, n_epochs=5, seed=SEED)
            net = BasicShapedRewardNet(env.observation_space, env.action_space,
                                       normalize_input_layer=RunningNorm)
            trainer = AIRL(demonstrations=trajs, demo_batch_size=2048,
                           gen_replay_buffer_capacity=512, n_disc_updates_per_round=16,
                           venv=env, gen_algo=learner, reward_net=net)
            steps = args.airl_steps
        env.seed(SEED)
        t0 = time.perf_counter()
        trainer.train(steps)
        wall = time.perf_counter() - t0
        env.seed(SEED)
        stoch, _ = evaluate_policy(learner, env, args.episodes,
                                   return_episode_rewards=True)
        greedy = _greedy_returns(learner, args.episodes)
        row = {"method": method, "steps": steps, "train_s": wall,
               "return_stochastic": float(np.mean(stoch)),
               "std_stochastic": float(np.std(stoch)),
               "return_greedy": float(np.mean(greedy)),
               "std_greedy": float(np.std(greedy)),
               "expert": expert, "random": rand,
               "normalised_greedy": (float(np.mean(greedy)) - rand) / (expert - rand),
               "imitation": imitation.__version__, "torch": torch.__version__,
               "threads": torch.get_num_threads()}
        results.append(row)
        print(json.dumps(row), flush=True)
    print()
    print("| method (imitation) | env steps | train s | return, evaluate_policy | "
          "return, greedy | normalised (greedy) |")
    print("|---|---|---|---|---|---|")
    for r in results:
        print(f"| {r['method']} | {r['steps']} | {r['train_s']:.0f} | "
              f"{r['return_stochastic']:.1f} ± {r['std_stochastic']:.1f} | "
              f"{r['return_greedy']:.1f} ± {r['std_greedy']:.1f} | "
              f"{r['normalised_greedy']:.3f} |")
    print(f"(expert {expert:.1f}, uniform random {rand:.1f}; imitation "
          f"{results[0]['imitation'] if results else '?'}, torch threads "
          f"{results[0]['threads'] if results else '?'})")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    root = os.environ.get("JAXIRL_CACHE") or os.path.expanduser("~/.cache/jaxirl")
    p.add_argument("--venv", default=os.path.join(root, "imitation-venv"))
    p.add_argument("--demos", default=_default_demos(),
                   help="a jaxirl demonstrations file of seals/CartPole-v0")
    p.add_argument("--methods", default="gail,airl")
    p.add_argument("--gail-steps", type=int, default=200_000)
    p.add_argument("--airl-steps", type=int, default=100_000,
                   help="the tutorial's FAST setting; 2000000 otherwise")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--json")
    p.add_argument("--inner", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.inner:
        return inner(args)
    if not os.path.exists(args.demos):
        print(f"error: no demonstrations at {args.demos}; make them with python -m "
              "jaxirl.experts --env seals/CartPole-v0 --out <path> (or pass --demos)",
              file=sys.stderr)
        return 2
    try:
        py = ensure_venv(args.venv)
    except (subprocess.CalledProcessError, OSError) as e:
        print(f"error: could not set up {args.venv} ({e}); pip must reach the package "
              "registry", file=sys.stderr)
        return 2
    cmd = [py, os.path.abspath(__file__), "--inner", *(argv or sys.argv[1:]),
           "--demos", args.demos]  # the venv has no jaxirl to find the default
    if not args.json:
        return subprocess.run(cmd, check=False).returncode
    with tempfile.TemporaryDirectory() as tmp:  # the inner run's rows, then the record
        rows = os.path.join(tmp, "rows.json")
        rc = subprocess.run([*cmd, "--json", rows], check=False).returncode
        if rc != 0:
            return rc
        with open(rows) as f:
            results = json.load(f)
    sys.path.insert(0, ROOT)
    from benchmarks.provenance import provenance, write_json

    write_json(args.json, {
        "benchmark": "imitation_reference", "env": "seals/CartPole-v0",
        "demos": os.path.basename(args.demos), "episodes": args.episodes, "seed": SEED,
        "results": results,
        **provenance("benchmarks/imitation_reference.py", argv)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
