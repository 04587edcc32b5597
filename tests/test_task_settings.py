"""jaxirl.task_settings: the derived settings follow the module docstring's rules
(checked from its constants, and literally on two tasks), ``derive(spec)`` reads the
spec's facts, and ``RunConfig.resolved()`` fills from it and keeps a user's values."""

import dataclasses
import math

import jax.numpy as jnp
import numpy as np
import pytest

import envs  # registers the environments
from jaxirl import task_settings as ts
from jaxirl.errors import UserError
from jaxirl.run_config import RunConfig
from jaxirl.task_settings import (
    ACTIONS_PER_SCALE,
    ARMS,
    DEMO_STATES,
    EPOCH_STEPS,
    MAX_EPOCHS,
    MAX_ROLLOUT,
    MIN_EPISODES,
    MIN_EPOCHS,
    MINIBATCH,
    NUM_ENVS,
    PATIENCE,
    WHOLE_EPISODE,
    TaskFacts,
    derive,
    derive_from_facts,
    task_facts,
)


def facts(horizon=50, action_size=1, discrete=False, obs_size=4, terminates=False):
    return TaskFacts(obs_size=obs_size, action_size=action_size, discrete=discrete,
                     horizon=horizon, terminates=terminates)


def expected_updates(f: TaskFacts) -> int:
    scale = 1 if f.discrete else math.ceil(f.action_size / ACTIONS_PER_SCALE)
    return max(1, round(EPOCH_STEPS * scale / (NUM_ENVS * ts.rollout_steps(f.horizon))))


# ------------------------------------------------------------ literal cases
def test_reach_d16_literally():
    """Every number stated: a change to any constant of the rules fails here."""
    s = derive_from_facts(facts(horizon=50, action_size=16, obs_size=16))
    assert (s.demo_episodes, s.demo_steps) == (100, 50)
    assert s.k_candidates == (2, 3, 4, 5, 6, 8) and s.bandit_trials == 12
    assert (s.epochs, s.fixed_epochs, s.min_epochs, s.fresh_epochs, s.patience) == (
        20, 10, 5, 20, 3)
    assert s.ppo_updates == 125  # 50_000 steps x ceil(16 / 8) over 16 envs x 50 steps
    assert s.ppo == {
        "num_envs": 16, "num_steps": 50, "update_epochs": 4, "num_minibatches": 4,
        "gamma": 0.95, "gae_lambda": 0.95, "clip_eps": 0.2, "ent_coef": 0.0,
        "lr": 1e-3, "anneal_lr": True, "anneal_horizon": 2500, "anneal_floor": 0.1,
        "normalize_obs": False, "normalize_reward": True, "reward_scale": 1.0,
        "init_log_std": -0.5,
    }


def test_cartpole_v1_literally():
    s = derive_from_facts(facts(horizon=500, action_size=2, discrete=True,
                                terminates=True))
    assert (s.demo_episodes, s.demo_steps) == (10, 500)
    p = s.ppo
    assert (p["num_steps"], p["num_minibatches"]) == (128, 8)  # 2048 = 8 x 256
    assert p["gamma"] == pytest.approx(0.99)
    assert (p["ent_coef"], "init_log_std" in p) == (0.01, False)
    assert s.ppo_updates == 24  # round(50_000 / 2048)
    assert p["anneal_horizon"] == 480


# ------------------------------------------------------------ the rules
@pytest.mark.parametrize("horizon,steps,gamma", [
    (50, 50, 0.95), (100, 100, 0.95), (200, 200, 0.975), (256, 256, 1 - 5 / 256),
    (257, 128, 1 - 5 / 257), (500, 128, 0.99), (1000, 128, 0.995),
    (5000, 128, 0.995), (1, 1, 0.95),
])
def test_rollout_and_discount(horizon, steps, gamma):
    assert ts.rollout_steps(horizon) == steps
    assert ts.discount(horizon) == pytest.approx(gamma)
    assert 0.95 <= ts.discount(horizon) <= 0.995
    p = derive_from_facts(facts(horizon=horizon)).ppo
    assert p["num_steps"] == steps and p["gamma"] == pytest.approx(gamma)
    assert ts.rollout_steps(horizon) == (horizon if horizon <= WHOLE_EPISODE else 128)


@pytest.mark.parametrize("horizon", [1, 7, 50, 200, 499, 500, 999, 1000, 1001, 3000])
def test_demonstrations_are_whole_episodes_of_enough_states(horizon):
    s = derive_from_facts(facts(horizon=horizon))
    assert s.demo_steps == min(horizon, MAX_ROLLOUT)
    assert s.demo_episodes == max(MIN_EPISODES, math.ceil(DEMO_STATES / s.demo_steps))
    assert s.demo_episodes * s.demo_steps >= DEMO_STATES
    assert s.demo_episodes >= MIN_EPISODES
    if horizon >= MAX_ROLLOUT:
        assert (s.demo_steps, s.demo_episodes) == (1000, 10)


@pytest.mark.parametrize("horizon", [50, 200, 1000])
def test_updates_grow_with_continuous_action_size(horizon):
    base = derive_from_facts(facts(horizon=horizon, action_size=1)).ppo_updates
    for m in [1, 2, 7, 8, 9, 16, 17, 24, 64]:
        f = facts(horizon=horizon, action_size=m)
        s = derive_from_facts(f)
        assert s.ppo_updates == expected_updates(f)
        scale = math.ceil(m / ACTIONS_PER_SCALE)
        # scale times the epoch's environment steps, up to rounding
        steps = NUM_ENVS * ts.rollout_steps(horizon)
        assert abs(s.ppo_updates * steps - EPOCH_STEPS * scale) <= steps / 2
        assert abs(s.ppo_updates - scale * base) <= scale  # each rounded on its own
        assert s.ppo["anneal_horizon"] == MAX_EPOCHS * s.ppo_updates
    assert (derive_from_facts(facts(horizon=horizon, action_size=9)).ppo_updates
            > derive_from_facts(facts(horizon=horizon, action_size=8)).ppo_updates)


@pytest.mark.parametrize("horizon", [50, 500])
def test_updates_do_not_grow_with_discrete_actions(horizon):
    updates = {derive_from_facts(facts(horizon=horizon, action_size=m, discrete=True)
                                 ).ppo_updates for m in [2, 3, 9, 17, 100]}
    f = facts(horizon=horizon, discrete=True)
    assert updates == {expected_updates(f)}
    # a discrete task's epoch is the unscaled one
    assert updates == {derive_from_facts(facts(horizon=horizon, action_size=1)).ppo_updates}


def test_minibatches_divide_the_batch():
    for horizon in range(1, 300):
        p = derive_from_facts(facts(horizon=horizon)).ppo
        batch = p["num_envs"] * p["num_steps"]
        n = p["num_minibatches"]
        assert p["num_envs"] == NUM_ENVS
        assert batch % n == 0 and n >= 1
        assert n <= max(1, batch // MINIBATCH)
        assert n == ts._minibatches(batch)
        # the largest such divisor
        assert not any(batch % k == 0 for k in range(n + 1, batch // MINIBATCH + 1))
    assert ts._minibatches(800) == 4
    assert ts._minibatches(2048) == 8  # 10 and 9 do not divide it
    assert ts._minibatches(100) == 1 and ts._minibatches(1) == 1
    assert ts._minibatches(16 * 37) == 2


@pytest.mark.parametrize("discrete", [True, False])
def test_entropy_and_initial_spread(discrete):
    p = derive_from_facts(facts(action_size=3, discrete=discrete)).ppo
    if discrete:
        assert p["ent_coef"] == 0.01 and "init_log_std" not in p
    else:
        assert p["ent_coef"] == 0.0 and p["init_log_std"] == -0.5


@pytest.mark.parametrize("f", [facts(), facts(horizon=1000, action_size=17),
                               facts(horizon=500, action_size=2, discrete=True,
                                     terminates=True)])
def test_arms_budgets_and_patience(f):
    s = derive_from_facts(f)
    assert s.k_candidates == ARMS and s.bandit_trials == 2 * len(ARMS)
    assert (s.epochs, s.fresh_epochs) == (MAX_EPOCHS, MAX_EPOCHS)
    assert (s.min_epochs, s.fixed_epochs, s.patience) == (
        MIN_EPOCHS, 2 * MIN_EPOCHS, PATIENCE)
    assert s.ppo["anneal_horizon"] == MAX_EPOCHS * s.ppo_updates
    assert s.ppo["anneal_lr"] is True and s.ppo["normalize_reward"] is True
    assert s.ppo["normalize_obs"] is False


def test_obs_size_and_termination_change_nothing():
    base = derive_from_facts(facts(obs_size=4, terminates=False))
    for f in [facts(obs_size=100), facts(terminates=True)]:
        assert derive_from_facts(f) == base


# -------------------------------------------------------------- from a spec
@pytest.mark.parametrize("name,obs,act,discrete,horizon,terminates", [
    ("reach/d16", 16, 16, False, 50, False),
    ("Pendulum-v1", 3, 1, False, 200, False),
    ("CartPole-v1", 4, 2, True, 500, True),
])
def test_task_facts_and_derive_read_the_spec(name, obs, act, discrete, horizon,
                                             terminates):
    spec = envs.get_spec(name)
    f = task_facts(spec)
    assert f == TaskFacts(obs_size=obs, action_size=act, discrete=discrete,
                          horizon=horizon, terminates=terminates)
    assert derive(spec) == derive_from_facts(f)


def test_pendulum_derived():
    s = derive(envs.get_spec("Pendulum-v1"))
    assert s.demo_steps == 200 and s.demo_episodes == 25
    assert s.ppo["num_steps"] == 200 and s.ppo["gamma"] == pytest.approx(0.975)
    assert s.ppo["num_minibatches"] == 16 and s.ppo_updates == 16  # round(15.625)


# ------------------------------------------------------------ RunConfig
FILLED = {"epochs": "epochs", "fresh_epochs": "fresh_epochs", "min_epochs": "min_epochs",
          "patience": "patience", "ppo_updates": "ppo_updates",
          "expert_episodes": "demo_episodes", "expert_steps": "demo_steps",
          "k_candidates": "k_candidates", "bandit_trials": "bandit_trials"}


def test_resolved_fills_from_derive():
    d = derive(envs.get_spec("reach/d16"))
    r = RunConfig(env="reach/d16").resolved()
    for field, setting in FILLED.items():
        assert getattr(r, field) == getattr(d, setting), field
    assert dict(r.ppo) == d.ppo
    assert r.absorbing is False
    assert r.env == envs.get_spec("reach/d16")
    assert r.fresh_budget == d.fresh_epochs


def test_resolved_keeps_the_users_values():
    d = derive(envs.get_spec("reach/d16"))
    r = RunConfig(env="reach/d16", epochs=3, patience=0, min_epochs=1, ppo_updates=7,
                  fresh_epochs=4, expert_episodes=2, k_candidates=(3,)).resolved()
    assert (r.epochs, r.patience, r.min_epochs, r.ppo_updates, r.fresh_epochs) == (
        3, 0, 1, 7, 4)
    assert (r.expert_episodes, r.k_candidates) == (2, (3,))
    assert (r.expert_steps, r.bandit_trials) == (d.demo_steps, d.bandit_trials)


def test_methods_without_a_criterion_take_the_fixed_epochs():
    d = derive(envs.get_spec("reach/d16"))
    assert RunConfig(env="reach/d16", method="bc").resolved().epochs == d.fixed_epochs
    assert (RunConfig(env="reach/d16", method="gail").resolved().epochs
            == 2 * d.fixed_epochs)  # GAIL's epoch_scale
    assert RunConfig(env="reach/d16", method="poly").resolved().epochs == d.epochs


def test_resolved_ppo_is_derived_with_the_users_on_top():
    d = derive(envs.get_spec("reach/d16"))
    cfg = RunConfig(env="reach/d16", ppo=(("gamma", 0.9), ("lr", 3e-4)))
    r = cfg.resolved()
    assert dict(r.ppo) == {**d.ppo, "gamma": 0.9, "lr": 3e-4}
    assert r.ppo == tuple(sorted(r.ppo))  # sorted pairs: hashable, order-free
    assert cfg.ppo == (("gamma", 0.9), ("lr", 3e-4))  # the caller's left as it was

    back = RunConfig.from_dict(r.to_dict())
    assert back == dataclasses.replace(r, env="reach/d16")
    assert back.resolved() == r
    assert RunConfig.from_dict(cfg.to_dict()).resolved() == r


def test_ppo_flag_parses_each_field_as_its_type_and_refuses_the_rest():
    from jaxirl import cli
    from jaxirl.errors import UserError

    got = dict(cli.ppo_settings(["gamma=0.9", "hidden_sizes=32,32",
                                 "anneal_horizon=none", "normalize_obs=true",
                                 "num_envs=8", "activation=relu"]))
    assert got == {"gamma": 0.9, "hidden_sizes": (32, 32), "anneal_horizon": None,
                   "normalize_obs": True, "num_envs": 8, "activation": "relu"}
    for bad, msg in (("gama=0.9", "PPOConfig field"), ("gamma", "FIELD=VALUE"),
                     ("num_envs=eight", "cannot read"), ("normalize_obs=yes",
                                                         "cannot read"),
                     ("num_updates=3", "--ppo-updates")):
        with pytest.raises(UserError, match=msg):
            cli.ppo_settings([bad])


def test_the_ppo_flag_reaches_the_runs_ppo(tmp_path):
    # --ppo on the command line: in the resolved config, and in the compiled step's
    # PPOConfig (with the demonstrations' standardisation added by the run)
    from jaxirl import cli, pipeline, train

    args = train.build_parser().parse_args(
        ["--env", "reach/d4", "--ppo", "gamma=0.9", "--out", str(tmp_path / "r")])
    cfg = cli.run_config(args)
    assert dict(cfg.ppo)["gamma"] == 0.9
    assert pipeline.static_config(*pipeline.shapes(cfg)).ppo.gamma == 0.9


def test_the_policys_input_is_standardised_by_the_demonstrations():
    from types import SimpleNamespace

    from jaxirl import pipeline, ppo
    from jaxirl.run_config import RunConfig

    cfg = RunConfig(env="reach/d4").resolved()
    obs = np.array([[0.0, 1.0, 5.0, 2.0], [2.0, 3.0, 5.0, 2.0]], np.float32)
    got = dict(pipeline.with_demonstrations(cfg, SimpleNamespace(expert_obs=obs)).ppo)
    np.testing.assert_allclose(got["obs_shift"], [1.0, 2.0, 5.0, 2.0])
    # the spread, with a floor of a thousandth of the largest where the expert is still
    np.testing.assert_allclose(got["obs_scale"], [1.0, 1.0, 1e-3, 1e-3], rtol=1e-6)
    pcfg = ppo.PPOConfig(**{k: v for k, v in got.items()})
    z = ppo.normalize_obs(pcfg, None, jnp.asarray(obs))
    np.testing.assert_allclose(z[:, :2], [[-1.0, -1.0], [1.0, 1.0]], atol=1e-6)
    # a user's own normalisation is kept as it is
    mine = dataclasses.replace(cfg, ppo=(("normalize_obs", True),))
    assert pipeline.with_demonstrations(mine, SimpleNamespace(expert_obs=obs)) is mine
    with pytest.raises(ValueError, match="not both"):
        ppo.PPOConfig(normalize_obs=True, obs_shift=(0.0,), obs_scale=(1.0,))


@pytest.mark.parametrize("name, terminates", [("seals/CartPole-v0", False),
                                              ("MountainCar-v0", True)])
def test_the_outside_weight_learns_where_there_are_no_absorbing_states(name,
                                                                       terminates):
    # Where episodes terminate, rbf holds their ends by default (no absorbing
    # state), so the outside weight learns there too; --absorbing brings back the
    # absorbing state, and with it the outside weight off.
    from jaxirl.pipeline import run_hparams, shapes

    cfg = RunConfig(env=name).resolved()
    assert cfg.hold_ends is terminates and cfg.absorbing is False and cfg.outside
    assert float(run_hparams(cfg, False).outside) == 1.0
    assert shapes(cfg)[-1] is terminates
    dac = RunConfig(env=name, absorbing=True).resolved()
    assert dac.hold_ends is False and dac.outside is False
    for choice in (True, False):  # the flag chooses either way
        assert RunConfig(env=name, outside=choice).resolved().outside is choice


def test_only_the_methods_that_hold_ends_hold_them_and_never_beside_absorbing():
    from jaxirl.methods.base import check_counts, get_method

    for method in ("rbf", "poly", "nearest", "gail", "airl", "bc", "pwil"):
        cfg = RunConfig(env="CartPole-v1", method=method).resolved()
        assert cfg.hold_ends is get_method(method).holds_ends, method
        assert cfg.absorbing is not cfg.hold_ends, method
    for bad, words in (({"hold_ends": True, "absorbing": True}, "choose one"),
                       ({"hold_ends": True, "method": "gail"}, "does not hold")):
        with pytest.raises(UserError, match=words):
            check_counts(RunConfig(env="CartPole-v1", **bad).resolved())


def test_a_sweeps_method_that_cannot_hold_ends_takes_the_absorbing_state():
    # A sweep resolves its settings once (rbf's: ends held on CartPole-v1); GAIL's
    # row then takes the absorbing state, as its own run would, and poly's keeps them.
    from types import SimpleNamespace

    from jaxirl.methods.base import get_method
    from jaxirl.methods.shared import sweep_config

    scfg = SimpleNamespace(run=RunConfig(env="CartPole-v1").resolved(), method_epochs=None)
    gail = sweep_config(scfg, get_method("gail"))
    assert (gail.hold_ends, gail.absorbing) == (False, True)
    assert gail.absorbing == RunConfig(env="CartPole-v1", method="gail").resolved().absorbing
    poly = sweep_config(scfg, get_method("poly"))
    assert (poly.hold_ends, poly.absorbing) == (True, False)
