"""``python -m jaxirl.train``: from demonstrations to an evaluated reward.

The host side of an IRL run: parse arguments, load (or make and cache) the
demonstrations, choose K with the UCB1 bandit, initialise the RBF reward on the host
(scikit-learn), then drive the jitted ``irl_step`` epoch by epoch with a progress bar
and an atomic checkpoint after each; afterwards train fresh policies on the final
reward and on the controls (constant and random rewards; the polynomial baseline runs
the same loop), evaluate them in the gymnasium originals and write the run directory:

    config.json       the resolved configuration
    bandit.json       the bandit's history (when K was chosen by it)
    metrics.jsonl     one JSON line per IRL epoch
    checkpoint.msgpack, checkpoint.json   the IRL state after the last finished epoch
    reward.msgpack, reward.json           the learned reward (``jaxirl.load_reward``)
    table_row.json    the report's Table I row and every return beside it
    *.png             gap per epoch, widths, reward progression, expert vs learned
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import os
import sys
import time
from typing import Any

import numpy as np

import envs

ENV_DEFAULTS: dict[str, dict[str, Any]] = {
    # The report's settings (METHOD.md section 5); ppo_updates: PPO updates per epoch.
    "CartPole-v1": dict(
        expert_episodes=10, expert_steps=200, k_candidates=(2, 3), bandit_trials=5,
        epochs=5, ppo_updates=60,
    ),
    "seals/CartPole-v0": dict(
        expert_episodes=10, expert_steps=500, k_candidates=(2, 3), bandit_trials=5,
        epochs=5, ppo_updates=60,
    ),
    "Pendulum-v1": dict(
        expert_episodes=200, expert_steps=200, k_candidates=(2, 3, 4, 5),
        bandit_trials=20, epochs=15, ppo_updates=10,
    ),
}


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """Everything a run needs; None fields take the environment's defaults."""

    env: str = "CartPole-v1"
    demos: str | None = None
    expert_episodes: int | None = None
    expert_steps: int | None = None
    k: int | None = None
    k_candidates: tuple[int, ...] | None = None
    bandit_trials: int | None = None
    width_method: str = "learned"
    coverage: float = 0.5
    epochs: int | None = None
    ppo_updates: int | None = None
    lr: float = 1.0
    lr_decay: float = 1.0
    l2: float = 0.0
    width_lr: float = 0.05
    width_reg: float = 0.1
    learn_centres: bool = False
    seed: int = 0
    eval_episodes: int = 100
    controls: bool = True
    baseline: bool = True
    out: str | None = None
    cache_dir: str | None = None

    def resolved(self) -> RunConfig:
        """A copy with every default filled in (the caller's config is not touched)."""
        if self.env not in envs.ENV_NAMES:
            raise ValueError(
                f"unknown environment {self.env!r}; known environments: "
                f"{', '.join(envs.ENV_NAMES)}"
            )
        d = ENV_DEFAULTS[self.env]
        fill = {k: v for k, v in d.items() if getattr(self, k) is None}
        cfg = dataclasses.replace(self, **fill)
        if cfg.out is None:
            slug = cfg.env.replace("/", "-")
            cfg = dataclasses.replace(
                cfg, out=os.path.join("runs", f"{slug}-{cfg.width_method}-s{cfg.seed}")
            )
        if cfg.cache_dir is None:
            cache = os.environ.get("JAXIRL_CACHE") or os.path.join(
                os.path.expanduser("~"), ".cache", "jaxirl"
            )
            cfg = dataclasses.replace(cfg, cache_dir=cache)
        return cfg

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        if d["k_candidates"] is not None:
            d["k_candidates"] = list(d["k_candidates"])
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunConfig:
        d = dict(d)
        if d.get("k_candidates") is not None:
            d["k_candidates"] = tuple(d["k_candidates"])
        return cls(**d)


class UserError(Exception):
    """A bad input from the user: reported as one line, exit status 2."""


# ------------------------------------------------------------------------- the run
def _demos_path(cfg: RunConfig) -> str:
    slug = cfg.env.replace("/", "-")
    return os.path.join(
        cfg.cache_dir,
        "experts",
        f"{slug}-seed{cfg.seed}-{cfg.expert_episodes}x{cfg.expert_steps}.npz",
    )


def load_or_make_demos(cfg: RunConfig, log=print):
    """The user's demonstrations, or the cached expert's (made on first use)."""
    from jaxirl import demos, experts

    if cfg.demos is not None:
        return demos.load_demos(cfg.demos, env_name=cfg.env)
    path = _demos_path(cfg)
    if not os.path.exists(path):
        log(f"training an expert for {cfg.env} (cached at {path}) ...")
        os.makedirs(os.path.dirname(path), exist_ok=True)
        experts.make_demos(
            cfg.env,
            episodes=cfg.expert_episodes,
            max_steps=cfg.expert_steps,
            seed=cfg.seed,
            out=path,
        )
    return demos.load_demos(path, env_name=cfg.env)


def _validate(cfg: RunConfig, expert_obs: np.ndarray) -> None:
    from jaxirl import checks, widths

    if cfg.width_method not in widths.WIDTH_METHODS:
        raise UserError(
            f"unknown width method {cfg.width_method!r}; valid methods: "
            f"{', '.join(widths.WIDTH_METHODS)}"
        )
    n = checks.n_distinct_rows(expert_obs)
    if cfg.k is not None:
        checks.check_k(cfg.k, n)
    else:
        for k in checks.check_candidates(cfg.k_candidates):
            checks.check_k(k, n)
    if not 0.0 <= cfg.coverage < float("inf"):
        raise UserError(f"--coverage must be a finite number >= 0, got {cfg.coverage}")
    for name in ("epochs", "ppo_updates", "eval_episodes", "bandit_trials"):
        if int(getattr(cfg, name)) < 1:
            raise UserError(f"--{name.replace('_', '-')} must be >= 1")


def _transitions(demo) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(obs, actions, next_obs)`` of every demonstrated step."""
    from jaxirl import demos

    idx = demos.transition_obs_index(demo)
    return demo.observations[idx], demo.actions, demo.observations[idx + 1]


def _stack_metrics(history: list[dict]) -> dict[str, np.ndarray]:
    return {k: np.asarray([h[k] for h in history]) for k in history[0]}


def make_machine(cfg: RunConfig):
    """``(machine, jitted step, static config)`` of the IRL loop for ``cfg``.

    Memoised on the settings that shape the compiled program (environment, PPO updates
    per epoch, rollout length), so runs and sweeps in one process that share them share
    one jitted step and its compilations.
    """
    return _machine(cfg.env, int(cfg.ppo_updates), int(cfg.expert_steps))


@functools.lru_cache(maxsize=8)
def _machine(env_name: str, ppo_updates: int, rollout_steps: int):
    import jax

    from jaxirl import config, irl, ppo

    ppo_cfg = ppo.default_config(env_name, warm_start=True, num_updates=ppo_updates)
    static = config.StaticConfig(
        env_name=env_name, ppo=ppo_cfg, rollout_envs=32, rollout_steps=rollout_steps
    )
    machine = irl.make_irl(static)
    return machine, jax.jit(machine.step), static


def run_hparams(cfg: RunConfig, learn_widths: bool):
    """The reward update's ``Hparams`` for ``cfg``."""
    from jaxirl import config

    return config.make_hparams(
        lr=cfg.lr,
        lr_decay=cfg.lr_decay,
        l2=cfg.l2,
        width_lr=cfg.width_lr,
        width_reg=cfg.width_reg,
        learn_widths=learn_widths,
        learn_centres=cfg.learn_centres and learn_widths,
    )


def train_on_fixed_reward(step, machine, reward_params, key, hparams, expert_obs, epochs):
    """A fresh policy trained for ``epochs`` on a fixed reward.

    It runs the IRL step itself with ``frozen`` hyperparameters, so it shares the IRL
    run's compilation (a sweep does the same over stacked states: ``jaxirl.sweep``).
    """
    import jax
    import jax.numpy as jnp

    from jaxirl.irl import frozen

    state = machine.init(key, reward_params, frozen(hparams))
    expert = jnp.asarray(expert_obs)
    for _ in range(epochs):
        state, _ = step(state, expert)
    return jax.block_until_ready(state)


class Run:
    """One IRL run in its directory; ``execute`` does (or resumes) all of it."""

    def __init__(self, cfg: RunConfig, *, progress: bool = True, log=print):
        self.cfg = cfg
        self.progress = progress
        self.log = log
        self.dir = cfg.out
        self.timings: dict[str, float] = {}

    # -------------------------------------------------------------- set-up (no I/O)
    def prepare(self):
        """Loads and validates everything; creates nothing on a bad input."""
        from jaxirl import demos as demos_mod

        cfg = self.cfg
        t0 = time.perf_counter()
        self.demo = load_or_make_demos(cfg, self.log)
        self.expert_obs = demos_mod.expert_states(self.demo).astype(np.float32)
        _validate(cfg, self.expert_obs)
        self.timings["demos_s"] = time.perf_counter() - t0

    def hparams(self, learn_widths: bool):
        return run_hparams(self.cfg, learn_widths)

    # ------------------------------------------------------------------- the phases
    def choose_k(self):
        from jaxirl import bandit

        cfg = self.cfg
        path = os.path.join(self.dir, "bandit.json")
        if cfg.k is not None:
            self.k, self.k_source, self.silhouette = int(cfg.k), "given", None
            return
        t0 = time.perf_counter()
        res = bandit.select_k(
            self.expert_obs, cfg.k_candidates, cfg.bandit_trials, cfg.seed
        )
        self.timings["bandit_s"] = time.perf_counter() - t0
        self.k, self.k_source = int(res.best_k), "bandit"
        self.silhouette = float(res.best_mean)
        from jaxirl.checkpoint import atomic_write_json

        atomic_write_json(path, res.to_dict())

    def run_irl(self):
        import jax
        import jax.numpy as jnp
        from tqdm.auto import tqdm

        from jaxirl import checkpoint, widths

        cfg = self.cfg
        init = widths.init_rbf_info(
            self.expert_obs, self.k, cfg.width_method, cfg.seed, coverage=cfg.coverage
        )
        self.rbf_init = init
        self.machine, self.step, self.static = make_machine(cfg)
        learn = cfg.width_method == "learned"
        key = jax.random.key(cfg.seed)
        state = self.machine.init(key, init.params, self.hparams(learn))
        ckpt = os.path.join(self.dir, "checkpoint.msgpack")
        history = []
        if os.path.exists(ckpt):
            state = checkpoint.load(ckpt, state)
            history = self._read_metrics()[: int(state.epoch)]
            self.log(f"resuming {self.dir} at epoch {int(state.epoch)}/{cfg.epochs}")
        expert = jnp.asarray(self.expert_obs)
        t0 = time.perf_counter()
        bar = tqdm(
            total=cfg.epochs,
            initial=int(state.epoch),
            desc="IRL",
            unit="epoch",
            disable=not self.progress,
            dynamic_ncols=True,
        )
        while int(state.epoch) < cfg.epochs:
            state, m = self.step(state, expert)
            m = jax.device_get(m)
            row = {
                "epoch": int(state.epoch),
                **{k: np.asarray(v).tolist() for k, v in m.items()},
            }
            history.append(row)
            self._write_metrics(history)
            checkpoint.save(ckpt, state)
            bar.set_postfix(gap=f"{row['gap']:.4f}", ret=f"{row['rollout_return']:.1f}")
            bar.update(1)
        bar.close()
        self.timings["irl_s"] = time.perf_counter() - t0
        self.state, self.history = state, history
        checkpoint.save_reward(
            self.dir, state.reward_params, {"env": cfg.env, "width_method": cfg.width_method}
        )

    def _read_metrics(self) -> list[dict]:
        path = os.path.join(self.dir, "metrics.jsonl")
        if not os.path.exists(path):
            return []
        with open(path) as f:
            return [json.loads(line) for line in f if line.strip()]

    def _write_metrics(self, history: list[dict]) -> None:
        from jaxirl.checkpoint import atomic_write_bytes

        text = "".join(json.dumps(h) + "\n" for h in history)
        atomic_write_bytes(os.path.join(self.dir, "metrics.jsonl"), text.encode())

    def train_on_fixed_reward(self, step, machine, reward_params, key):
        """A fresh policy trained on a fixed reward (the same compiled step, frozen)."""
        return train_on_fixed_reward(
            step, machine, reward_params, key, self.hparams(False), self.expert_obs,
            self.cfg.epochs,
        )

    def evaluate_policy(self, static, ppo_state, seed_offset: int):
        from envs.gymnasium_adapter import evaluate_policy
        from jaxirl import ppo

        policy = ppo.as_numpy_policy(self.cfg.env, static.ppo, ppo_state)
        return evaluate_policy(
            self.cfg.env, policy, self.cfg.eval_episodes, seed=10_000 + seed_offset
        )

    def evaluate(self):
        import jax
        import jax.numpy as jnp

        from jaxirl import evaluation, widths
        from jaxirl.evaluation import summarise_returns as summ

        cfg = self.cfg
        t0 = time.perf_counter()
        learned = self.state.reward_params
        keys = jax.random.split(jax.random.key(cfg.seed + 1), 4)
        ret = {
            "expert": {
                "mean": self.demo.metadata.get("expert_mean_return"),
                "std": self.demo.metadata.get("expert_std_return"),
            },
            "irl_policy": summ(self.evaluate_policy(self.static, self.state.ppo_state, 1)),
        }
        fresh = self.train_on_fixed_reward(self.step, self.machine, learned, keys[0])
        ret["learned_reward_policy"] = summ(
            self.evaluate_policy(self.static, fresh.ppo_state, 2)
        )
        if cfg.controls:
            zero = jnp.zeros_like(learned.weights)
            const = learned._replace(weights=zero, bias=jnp.ones_like(learned.bias))
            scale = float(jnp.linalg.norm(learned.weights)) or 1.0
            w = jax.random.normal(keys[1], learned.weights.shape) * learned.mask
            rand = learned._replace(weights=w * scale / (jnp.linalg.norm(w) + 1e-12))
            for name, params, k in (("constant_control", const, keys[2]),
                                    ("random_control", rand, keys[2])):
                st = self.train_on_fixed_reward(self.step, self.machine, params, k)
                ret[name] = summ(self.evaluate_policy(self.static, st.ppo_state, 3))
        self.timings["eval_s"] = time.perf_counter() - t0
        agreement = evaluation.reward_agreement(
            cfg.env, learned, self.expert_obs, _transitions(self.demo), seed=cfg.seed
        )
        baseline = None
        if cfg.baseline:
            t1 = time.perf_counter()
            poly = widths.init_poly(self.expert_obs)
            machine, step, static = make_machine(cfg)
            state = machine.init(jax.random.key(cfg.seed), poly, self.hparams(False))
            expert = jnp.asarray(self.expert_obs)
            gaps = []
            for _ in range(cfg.epochs):
                state, m = step(state, expert)
                gaps.append(float(m["gap"]))
            fresh_b = self.train_on_fixed_reward(step, machine, state.reward_params, keys[0])
            baseline = {
                "final_gap": gaps[-1],
                "gaps": gaps,
                "learned_reward_policy": summ(
                    self.evaluate_policy(static, fresh_b.ppo_state, 2)
                ),
                **evaluation.reward_agreement(
                    cfg.env, state.reward_params, self.expert_obs,
                    _transitions(self.demo), seed=cfg.seed,
                ),
            }
            ret["poly_baseline"] = baseline["learned_reward_policy"]
            self.timings["baseline_s"] = time.perf_counter() - t1
        self.returns, self.agreement, self.baseline = ret, agreement, baseline

    def write_outputs(self):
        import jax
        import jax.numpy as jnp

        import envs.reference as ref
        from jaxirl import plots
        from jaxirl.checkpoint import atomic_write_json
        from jaxirl.reward import reward

        cfg = self.cfg
        t0 = time.perf_counter()
        hist = _stack_metrics(self.history)
        gaps = {f"RBF ({cfg.width_method}, K={self.k})": hist["gap"]}
        if self.baseline:
            gaps["polynomial baseline"] = self.baseline["gaps"]
        plots.plot_gap(gaps, os.path.join(self.dir, "gap.png"), f"{cfg.env}")
        k = self.k
        plots.plot_widths(
            np.asarray(self.rbf_init.widths)[:k],
            hist["widths"][-1][:k],
            os.path.join(self.dir, "widths.png"),
            cfg.width_method,
        )
        obs_slice = ref.obs_slice(cfg.env)[0]
        flat = jnp.asarray(obs_slice.reshape(-1, obs_slice.shape[-1]))
        f = jax.jit(lambda p: reward(p, flat))
        base = self.state.reward_params
        picks = sorted({1, max(1, cfg.epochs // 2), cfg.epochs})
        on_slice = []
        for e in picks:
            h = self.history[e - 1]
            p = base._replace(
                weights=jnp.asarray(h["weights"], jnp.float32),
                log_widths=jnp.log(jnp.maximum(jnp.asarray(h["widths"]), 1e-6))
                - jnp.diagonal(base.log_chol, axis1=-2, axis2=-1).mean(-1),
                centres=jnp.asarray(h["centres"], jnp.float32),
            )
            on_slice.append(np.asarray(f(p)).reshape(obs_slice.shape[:2]))
        plots.plot_reward_progression(
            cfg.env, on_slice, picks, os.path.join(self.dir, "reward_progression.png")
        )
        true_slice = np.asarray(ref.state_reward(cfg.env, flat)).reshape(obs_slice.shape[:2])
        plots.plot_expert_vs_learned(
            cfg.env, true_slice, on_slice[-1], self.expert_obs,
            os.path.join(self.dir, "expert_vs_learned.png"),
        )
        self.timings["plots_s"] = time.perf_counter() - t0
        row = {
            "env": cfg.env,
            "features": "rbf",
            "width_method": cfg.width_method,
            "k": self.k,
            "k_source": self.k_source,
            "silhouette": self.silhouette,
            "final_gap": float(hist["gap"][-1]),
            "returns": self.returns,
            **self.agreement,
            "poly_baseline": self.baseline,
            "timings_s": {k: round(v, 2) for k, v in self.timings.items()},
        }
        atomic_write_json(os.path.join(self.dir, "table_row.json"), row)
        self.row = row
        return row

    def execute(self, resume: bool = False) -> dict:
        from jaxirl.checkpoint import atomic_write_json

        t0 = time.perf_counter()
        self.prepare()
        cfg_path = os.path.join(self.dir, "config.json")
        if not resume:
            if os.path.exists(self.dir) and os.listdir(self.dir):
                raise UserError(
                    f"run directory {self.dir} exists and is not empty; resume it with "
                    f"--resume {self.dir} or choose another --out"
                )
            os.makedirs(self.dir, exist_ok=True)
            atomic_write_json(cfg_path, self.cfg.to_dict())
        self.choose_k()
        self.run_irl()
        self.evaluate()
        self.timings["total_s"] = time.perf_counter() - t0
        return self.write_outputs()


# ------------------------------------------------------------------------- the CLI
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m jaxirl.train",
        description=(
            "Adaptive-RBF inverse RL: learn a reward from demonstrations, train a "
            "policy on it and evaluate both against the true reward. With no "
            "arguments: CartPole-v1 end to end (an expert is trained and cached on "
            "first use)."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    a = p.add_argument
    a("--env", default="CartPole-v1", help=f"environment: {', '.join(envs.ENV_NAMES)}")
    a("--demos", help="demonstrations file (.npz, see jaxirl.demos); default: a cached "
      "expert's, made on first use")
    a("--expert-episodes", type=int, help="episodes of the generated demonstrations "
      "(env default: CartPole 10, Pendulum 200)")
    a("--expert-steps", type=int, help="steps per generated demonstration episode "
      "(CartPole 200, Pendulum 200, seals 500); also the IRL rollout length")
    a("--k", type=int, help="number of RBF centres; default: chosen by the UCB1 bandit")
    a("--k-candidates", help="bandit arms, comma-separated (CartPole 2,3; Pendulum "
      "2,3,4,5)")
    a("--bandit-trials", type=int, help="bandit pulls (CartPole 5, Pendulum 20)")
    a("--width-method", default="learned",
      help="kernel widths: fixed, density, cluster, covariance, learned")
    a("--coverage", type=float, default=0.5,
      help="kernel widths are at least this fraction of the distance to the nearest "
      "other centre (0: the raw width methods; see jaxirl.widths)")
    a("--epochs", type=int, help="IRL epochs (CartPole 5, Pendulum 15)")
    a("--ppo-updates", type=int, help="PPO updates per IRL epoch (warm-started)")
    a("--lr", type=float, default=1.0,
      help="step size of the reward weights (the report's 0.01 leaves the reward too "
      "weak for PPO on seals/CartPole-v0 here: see README)")
    a("--lr-decay", type=float, default=1.0, help="per-epoch decay of --lr")
    a("--l2", type=float, default=0.0, help="L2 penalty on the reward weights")
    a("--width-lr", type=float, default=0.05, help="Adam step of the learned log widths")
    a("--width-reg", type=float, default=0.1,
      help="pull of learned log widths toward their initial values")
    a("--learn-centres", action="store_true", help="learned method: move centres too")
    a("--seed", type=int, default=0, help="seed of everything (same seed, same numbers)")
    a("--eval-episodes", type=int, default=100, help="gymnasium episodes per evaluation")
    a("--no-controls", dest="controls", action="store_false",
      help="skip the constant- and random-reward controls")
    a("--no-baseline", dest="baseline", action="store_false",
      help="skip the polynomial-feature baseline")
    a("--out", help="run directory (default runs/<env>-<width-method>-s<seed>)")
    a("--cache-dir", help="expert/demonstration cache (default $JAXIRL_CACHE or "
      "~/.cache/jaxirl)")
    a("--resume", metavar="RUN_DIR", help="continue an interrupted run from its "
      "directory (its config.json is used; other options are ignored)")
    a("--quiet", action="store_true", help="no progress bar")
    return p


def config_from_args(args: argparse.Namespace) -> RunConfig:
    cands = None
    if args.k_candidates:
        try:
            cands = tuple(int(c) for c in args.k_candidates.split(","))
        except ValueError:
            raise UserError(
                f"--k-candidates must be comma-separated integers, got "
                f"{args.k_candidates!r}"
            ) from None
    fields = {f.name for f in dataclasses.fields(RunConfig)}
    kw = {k: v for k, v in vars(args).items() if k in fields}
    kw["k_candidates"] = cands
    return RunConfig(**kw).resolved()


def format_summary(row: dict) -> str:
    r = row["returns"]

    def fmt(x):
        if x is None or x.get("mean") is None:
            return "—"
        return f"{x['mean']:.1f} ± {x['std']:.1f}"

    def num(x, f="{:.4f}"):
        return "—" if x is None else f.format(x)

    lines = [
        f"{row['env']}  RBF ({row['width_method']})  K={row['k']} ({row['k_source']})"
        f"  silhouette={num(row['silhouette'])}  final gap={num(row['final_gap'])}",
        "",
        f"{'policy (true return, gymnasium)':<36}{'mean ± std':>18}",
    ]
    names = {
        "expert": "expert",
        "irl_policy": "IRL policy (warm-started)",
        "learned_reward_policy": "fresh PPO on learned reward",
        "constant_control": "control: constant reward",
        "random_control": "control: random RBF reward",
        "poly_baseline": "polynomial baseline (fresh PPO)",
    }
    for k, label in names.items():
        if k in r:
            lines.append(f"{label:<36}{fmt(r[k]):>18}")
    lines += [
        "",
        f"reward vs true: corr(expert states)={num(row['corr_expert'], '{:.3f}')}  "
        f"corr(grid)={num(row['corr_grid'], '{:.3f}')}  EPIC={num(row['epic'], '{:.3f}')}",
    ]
    if row["env"] == "CartPole-v1":
        lines.append(
            "(CartPole-v1's true reward is constant: correlation and EPIC are undefined;"
            " run --env seals/CartPole-v0 for a reward that must earn its keep)"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        from jaxirl.checkpoint import CheckpointError  # noqa: F401

        if args.resume:
            path = os.path.join(args.resume, "config.json")
            try:
                with open(path) as f:
                    cfg = RunConfig.from_dict(json.load(f))
            except FileNotFoundError:
                raise UserError(f"--resume {args.resume}: no config.json there") from None
            cfg = dataclasses.replace(cfg, out=args.resume)
        else:
            cfg = config_from_args(args)
        run = Run(cfg, progress=not args.quiet)
        row = run.execute(resume=bool(args.resume))
    except KeyboardInterrupt:
        print(
            f"\ninterrupted; continue with: python -m jaxirl.train --resume "
            f"{locals().get('cfg').out if 'cfg' in locals() else '<run dir>'}",
            file=sys.stderr,
        )
        return 130
    except (UserError, ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(format_summary(row))
    print(f"\nrun directory: {cfg.out}  ({row['timings_s']['total_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
