"""The standard methods in the harness: one tiny epoch of each under jit and vmap, the
gradient penalty and AIRL's discriminator on hand-computed cases, the CLI's runs, and
(slow) GAIL reaching the expert on seals/CartPole-v0."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxirl
from jaxirl import (
    adversarial,
    bc,
    config,
    demos,
    irl,
    methods,
    pipeline,
    ppo,
    runs,
    task_settings,
    train,
    widths,
)
from jaxirl.families import POLY, RBF
from jaxirl.families import mlp as mlp_family
from jaxirl.features import fit_standardiser
from jaxirl.methods.nearest import NEAREST, nearest_params
from jaxirl.methods.pwil import make_pwil
from jaxirl.pipeline import index, stack
from jaxirl.run_config import RunConfig

ENV = "CartPole-v1"


def _static(env=ENV):
    tiny = ppo.default_config(env, warm_start=True, num_envs=4, num_steps=16,
                              num_updates=2, num_minibatches=2, normalize_reward=True)
    return config.StaticConfig(env_name=env, ppo=tiny, rollout_envs=4, rollout_steps=20)


@pytest.fixture(scope="module")
def run_data(demo_file):
    return pipeline.run_data(demos.load_demos(demo_file, env_name=ENV), 20)


def _method(name, run_data, env=ENV):
    """``(step, init(seed) -> state, expert)`` of a method on the tiny config."""
    static = _static(env)
    obs = run_data.expert_obs
    expert = adversarial.expert_data(run_data)
    if name == "nearest":  # a fixed reward: the frozen IRL step
        m = irl.make_irl(static, NEAREST)
        params = nearest_params(obs, 0)
        hp = irl.frozen(config.make_hparams())
        return m.step, lambda s: m.init(jax.random.key(s), params, hp), jnp.asarray(obs)
    if name == "pwil":  # a fixed reward of the episode so far: its own step
        m, std = make_pwil(static, 20), fit_standardiser(obs)
        return m.step, lambda s: m.init(jax.random.key(s), jnp.asarray(obs), std), expert
    if name in ("rbf", "poly"):
        m = irl.make_irl(static, RBF if name == "rbf" else POLY)
        params = (widths.init_rbf(obs, 2, "learned", seed=0) if name == "rbf"
                  else widths.init_poly(obs))
        hp = config.make_hparams(lr=1.0, learn_widths=name == "rbf")
        return m.step, lambda s: m.init(jax.random.key(s), params, hp), jnp.asarray(obs)
    if name in adversarial.KINDS:
        m = adversarial.make_adversarial(
            static, adversarial.AdversarialConfig(name, disc_steps=2, disc_batch=32)
        )
        params = m.init_params(jax.random.key(7), expert)
        hp = adversarial.make_adversarial_hparams(name)
        return m.step, lambda s: m.init(jax.random.key(s), params, hp), expert
    m = bc.make_bc(static, bc.BCConfig(steps_per_epoch=20, batch_size=16))
    hp = bc.make_bc_hparams()
    return m.step, lambda s: m.init(jax.random.key(s), expert, hp), expert


def _finite(metrics):
    return all(np.isfinite(np.asarray(x)).all() for x in jax.tree.leaves(metrics))


@pytest.mark.parametrize("name", methods.method_names())
def test_each_method_runs_a_tiny_epoch_under_jit_and_vmap(name, run_data):
    step, init, expert = _method(name, run_data)
    single, m1 = jax.jit(step)(init(0), expert)
    assert int(single.epoch) == 1 and _finite(m1)
    assert np.isfinite(float(m1["rollout_return"]))
    stacked, m2 = jax.jit(jax.vmap(step, (0, None)))(stack([init(0), init(1)]), expert)
    assert np.asarray(stacked.epoch).tolist() == [1, 1] and _finite(m2)
    # Row 0 of the vmapped step is the single run with the same seed; the seeds differ.
    # (Reassociated float sums under vmap: equal to float32 noise, not bit for bit.)
    key = next(k for k in ("loss", "disc_loss", "reward_return") if k in m1)
    np.testing.assert_allclose(m2[key][0], m1[key], rtol=1e-3, atol=1e-4)
    p1 = jax.tree.leaves(index(stacked, 0).ppo_state.params)
    p2 = jax.tree.leaves(index(stacked, 1).ppo_state.params)
    assert any(not np.allclose(a, b) for a, b in zip(p1, p2, strict=True))


@pytest.mark.parametrize("name", ["gail", "airl", "bc"])
def test_continuous_actions(name):
    # Pendulum: GAIL standardises the torque, AIRL and BC use the Gaussian log pi.
    from envs.episodes import run_episodes
    from envs.pendulum import SPEC

    eps = run_episodes("Pendulum-v1", SPEC.scripted_policy, 2, seed=0, max_steps=40)
    d = demos.from_episodes(eps, {"environment": "Pendulum-v1", "seed": 0})
    data = pipeline.run_data(d, 40)
    step, init, expert = _method(name, data, "Pendulum-v1")
    assert expert.actions.shape == (80, 1) and expert.actions.dtype == np.float32
    state, metrics = jax.jit(step)(init(0), expert)
    assert _finite(metrics) and int(state.epoch) == 1


# ----------------------------------------------------------- hand-computed cases
def test_gradient_penalty_on_hand_computed_cases():
    # Linear D(x) = w.x: the gradient is w everywhere, so the penalty is
    # (||w|| - t)^2 = (5 - 0.4)^2 = 21.16 for w = (3, 4), whatever the interpolates.
    w = jnp.array([3.0, 4.0])
    xe = jnp.array([[1.0, 2.0], [0.0, -1.0]])
    xp = jnp.array([[-3.0, 0.5], [2.0, 2.0]])
    alpha = jnp.array([0.3, 0.9])
    gp = adversarial.gradient_penalty(lambda x: w @ x, xe, xp, alpha, 0.4)
    np.testing.assert_allclose(gp, 21.16, rtol=1e-5)
    # D(x) = ||x||^2 / 2: the gradient is x_hat itself. Pairs (e, p, alpha):
    # ((2, 0), (0, 0), 0.5) -> x_hat (1, 0), norm 1 -> (1 - 0.4)^2 = 0.36;
    # ((0, 3), (0, -1), 0.25) -> x_hat 0.25 (0, 3) + 0.75 (0, -1) = (0, 0),
    # norm ~0 -> 0.16. Mean 0.26.
    xe = jnp.array([[2.0, 0.0], [0.0, 3.0]])
    xp = jnp.array([[0.0, 0.0], [0.0, -1.0]])
    gp = adversarial.gradient_penalty(lambda x: 0.5 * x @ x, xe, xp,
                                      jnp.array([0.5, 0.25]), 0.4)
    np.testing.assert_allclose(gp, 0.26, atol=1e-5)


def test_airl_discriminator_and_reward_on_hand_computed_cases():
    # g(s) = 1, h(s) = 0.5, h(s') = 2, gamma = 0.9, pi(a|s) = 0.25:
    # f = 1 + 0.9 * 2 - 0.5 = 2.3; D = e^2.3 / (e^2.3 + 0.25) = 0.97549...;
    # reward log D - log(1 - D) = f - log pi = 2.3 + log 4 = 3.68629.
    # Terminated: no h(s') term, f = 0.5, reward 0.5 + log 4 = 1.88629.
    g, h, h2 = jnp.array([1.0, 1.0]), jnp.array([0.5, 0.5]), jnp.array([2.0, 2.0])
    done, logp = jnp.array([0.0, 1.0]), jnp.log(jnp.array([0.25, 0.25]))
    logits = adversarial.airl_logits(g, h, h2, done, logp, 0.9)
    np.testing.assert_allclose(logits, [2.3 + np.log(4.0), 0.5 + np.log(4.0)],
                               rtol=1e-6)
    d = jax.nn.sigmoid(logits)
    np.testing.assert_allclose(d[0], np.exp(2.3) / (np.exp(2.3) + 0.25), rtol=1e-6)
    np.testing.assert_allclose(jnp.log(d) - jnp.log1p(-d), logits, rtol=1e-5)


def test_airl_policy_reward_is_f_minus_log_pi_and_g_is_a_state_reward(run_data):
    static = _static()
    m = adversarial.make_adversarial(static, adversarial.AdversarialConfig("airl"))
    expert = adversarial.expert_data(run_data)
    params = m.init_params(jax.random.key(0), expert)
    b = adversarial.Batch(jnp.asarray(expert.obs[:5]), jnp.asarray(expert.actions[:5]),
                           jnp.asarray(expert.next_obs[:5]),
                           jnp.asarray(expert.terminated[:5]), jnp.full((5,), -0.3))
    g_s, h_s, h_next = adversarial.airl_terms(params, b.obs, b.next_obs)
    gamma = static.ppo.gamma
    np.testing.assert_allclose(m.policy_reward(params, b),
                               g_s + gamma * (1 - b.terminated) * h_next - h_s + 0.3,
                               rtol=1e-5, atol=1e-6)
    # g is the MLP family's reward of raw states: jaxirl.reward dispatches to it.
    g = adversarial.recovered_reward(params)
    np.testing.assert_allclose(jaxirl.reward(g, b.obs), g_s, rtol=1e-6)


def test_gail_reward_forms(run_data):
    # softplus(logit) = -log(1 - D); "logit" = log D - log(1 - D).
    static = _static()
    expert = adversarial.expert_data(run_data)
    rs = {}
    for form in adversarial.GAIL_REWARDS:
        m = adversarial.make_adversarial(
            static, adversarial.AdversarialConfig("gail", gail_reward=form))
        params = m.init_params(jax.random.key(0), expert)
        b = adversarial.Batch(jnp.asarray(expert.obs[:8]),
                               jnp.asarray(expert.actions[:8]), None, None, None)
        rs[form] = m.policy_reward(params, b)
    d = jax.nn.sigmoid(rs["logit"])
    np.testing.assert_allclose(rs["softplus"], -jnp.log1p(-d), rtol=1e-5)


def test_absorbing_logit_on_hand_computed_cases():
    # Frequencies (t + 1/2) / (n + t + 1): the expert 0 terminations in 99
    # transitions -> 0.5 / 100; the policy 1 in 98 -> 1.5 / 100: logit log(1/3).
    np.testing.assert_allclose(adversarial.absorbing_logit(99, 0, 98, 1), np.log(1 / 3),
                               rtol=1e-6)
    # An expert that ends its episodes more often than the policy: positive.
    # 9 in 90 -> 9.5 / 100; 0 in 199 -> 0.5 / 200: log(38).
    np.testing.assert_allclose(adversarial.absorbing_logit(90, 9, 199, 0), np.log(38.0),
                               rtol=1e-6)


@pytest.mark.parametrize("kind", adversarial.KINDS)
def test_absorbing_state_value_shifts_the_policy_reward(kind, run_data):
    # With absorbing states the policy's reward is r(s, a) - r(abs): ending an
    # episode (PPO's terminal value 0) is worth r(abs) relative to living.
    static = _static()
    expert = adversarial.expert_data(run_data)
    b = adversarial.Batch(jnp.asarray(expert.obs[:6]), jnp.asarray(expert.actions[:6]),
                           jnp.asarray(expert.next_obs[:6]),
                           jnp.asarray(expert.terminated[:6]), jnp.full((6,), -0.7))
    r = {}
    for absorbing in (False, True):
        m = adversarial.make_adversarial(static, adversarial.AdversarialConfig(
            kind, gail_reward="softplus", absorbing=absorbing))
        params = m.init_params(jax.random.key(0), expert)._replace(
            absorbing=jnp.float32(-2.0))
        r[absorbing] = m.policy_reward(params, b)
    # GAIL's softplus reward of the absorbing logit; AIRL's logit itself.
    shift = float(jax.nn.softplus(-2.0)) if kind == "gail" else -2.0
    np.testing.assert_allclose(r[True], r[False] - shift, rtol=1e-5, atol=1e-6)
    if kind == "airl":  # the fresh policy's reward: g - g(abs)
        g = adversarial.recovered_reward(params)
        g_s, _, _ = adversarial.airl_terms(params, b.obs, b.next_obs)
        np.testing.assert_allclose(jaxirl.reward(g, b.obs), g_s + 2.0, rtol=1e-5)


def test_recovered_reward_of_stacked_params_is_each_rows(run_data):
    # A sweep's AIRL rewards are stacked over seeds: the head's bias [N, 1] shifts by
    # each row's own absorbing logit [N] (a broadcast to [N, N] failed every AIRL
    # sweep of more than one seed).
    m = adversarial.make_adversarial(_static(), adversarial.AdversarialConfig("airl"))
    expert = adversarial.expert_data(run_data)
    rows = [m.init_params(jax.random.key(s), expert)._replace(absorbing=jnp.float32(a))
            for s, a in ((0, -2.0), (1, 0.5), (2, 1.5))]
    stacked = adversarial.recovered_reward(stack(rows))
    obs = jnp.asarray(expert.obs[:4])
    for i, row in enumerate(rows):
        want = jaxirl.reward(adversarial.recovered_reward(row), obs)
        np.testing.assert_allclose(jaxirl.reward(index(stacked, i), obs), want,
                                   rtol=1e-6)


def test_absorbing_epoch_counts_the_policys_terminations(run_data):
    # CartPole-v1 falls: the state accumulates rollout transitions and terminations
    # over every round, and the discriminator's absorbing logit is the closed form's.
    static = _static()
    expert = adversarial.expert_data(run_data)
    m = adversarial.make_adversarial(static, adversarial.AdversarialConfig(
        "gail", disc_steps=1, disc_batch=16, absorbing=True))
    params = m.init_params(jax.random.key(0), expert)
    state = m.init(jax.random.key(1), params, adversarial.make_adversarial_hparams())
    step = jax.jit(m.step)
    state, _ = step(state, expert)
    state, metrics = step(state, expert)
    n, t = np.asarray(state.policy_counts)
    assert n == 2 * static.ppo.num_updates * static.ppo.batch_size and t >= 1
    want = adversarial.absorbing_logit(len(expert.obs), expert.terminated.sum(), n, t)
    np.testing.assert_allclose(state.reward_params.absorbing, want, rtol=1e-5)
    assert np.isfinite(float(metrics["absorbing_logit"]))


def test_mlp_family_saves_loads_and_controls(tmp_path, run_data):
    from jaxirl import checkpoint
    from jaxirl.features import fit_standardiser

    std = fit_standardiser(run_data.expert_obs)
    p = mlp_family.init_params(jax.random.key(0), std, (8, 8))
    checkpoint.save_reward(tmp_path, p)
    f = jaxirl.load_reward(tmp_path)
    x = run_data.expert_obs[:6]
    np.testing.assert_allclose(f(x), jaxirl.reward(p, x), rtol=1e-6)
    head = p.net["params"]["Dense_2"]
    p = p._replace(net={"params": {**p.net["params"], "Dense_2": {
        **head, "bias": head["bias"] + 0.5}}})  # a learned bias that is not 0
    controls = mlp_family.control_rewards(p, jax.random.key(1), flip=True)
    assert list(controls) == ["bias_control", "flipped_bias_control", "random_control"]
    b = float(p.net["params"]["Dense_2"]["bias"][0])
    np.testing.assert_allclose(jaxirl.reward(controls["bias_control"], x), b, rtol=1e-6)
    np.testing.assert_allclose(jaxirl.reward(controls["flipped_bias_control"], x), -b,
                               rtol=1e-6)
    rand = controls["random_control"]
    assert not np.allclose(jaxirl.reward(rand, x), jaxirl.reward(p, x))


# ----------------------------------------------------------------------- the CLI
TINY = ["--epochs", "1", "--ppo-updates", "2", "--eval-episodes", "2", "--quiet"]


@pytest.mark.parametrize("method", ["gail", "airl", "bc"])
def test_cli_method_writes_the_run_directory(method, demo_file, tmp_path, capsys):
    out = tmp_path / method
    extra = [] if method == "airl" else ["--no-controls"]
    assert train.main(["--env", "CartPole-v1", "--demos", demo_file, "--method", method, "--out", str(out),
                       *TINY, *extra]) == 0
    row = json.load(open(out / "table_row.json"))
    assert row["method"] == method and row["scored_policy"] in row["returns"]
    assert json.load(open(out / "config.json"))["method"] == method
    assert len(open(out / "metrics.jsonl").readlines()) == 1
    assert (out / "checkpoint.msgpack").exists()
    rand, expert = (row["returns"][k]["mean"] for k in ("random_policy", "expert"))
    score = row["returns"][row["scored_policy"]]["mean"]
    np.testing.assert_allclose(row["normalised"][row["scored_policy"]],
                               (score - rand) / (expert - rand))
    if method == "airl":  # g is saved, loads, and has the controls beside it
        f = jaxirl.load_reward(out)
        assert f(np.zeros((3, 4), np.float32)).shape == (3,)
        # CartPole-v1 terminates: both signs of the learned constant beside it
        want = {"bias_control", "random_control", "irl_policy"}
        assert want <= set(row["returns"])
    else:
        assert not (out / "reward.msgpack").exists()
    assert "scored:" in capsys.readouterr().out


def _toy_method():
    """A sixth method defined here alone: polynomial features whose reward never moves
    (frozen hyperparameters), scored by a fresh policy on that reward."""
    from jaxirl.methods import Method, Setup
    from jaxirl.methods.shared import initial_states
    from jaxirl.methods.poly import learned_reward

    def setup(cfg, data, seeds=None):
        m = pipeline.make_machine(cfg, POLY)
        poly = widths.init_poly(data.fit_obs)
        hp = irl.frozen(pipeline.run_hparams(cfg, False))
        return Setup(m, initial_states(lambda k: m.irl.init(k, poly, hp), cfg, seeds),
                     data.expert)

    return Method(name="toy", label="toy frozen reward", short="toy",
                  scored_policy="learned_reward_policy", setup=setup,
                  learned_reward=learned_reward, features="poly")


def test_a_new_method_is_one_value(demo_file, tmp_path, monkeypatch, capsys):
    # Registered, the toy method runs through both commands and the one run and
    # sweep, with nothing else changed; its reward is the initial one.
    from jaxirl import methods as m
    from jaxirl import sweep

    toy = _toy_method()
    monkeypatch.setitem(m.base._METHODS, "toy", toy)
    out = tmp_path / "toy"
    assert train.main(["--env", "CartPole-v1", "--demos", demo_file, "--method", "toy", "--out", str(out),
                       "--no-controls", *TINY]) == 0
    row = json.load(open(out / "table_row.json"))
    assert row["method"] == "toy" and row["label"] == "toy frozen reward"
    assert set(row["returns"]) == {"expert", "irl_policy", "learned_reward_policy",
                                   "random_policy"}
    assert "toy frozen reward" in capsys.readouterr().out
    saved = jaxirl.load_reward_params(out)
    init = widths.init_poly(pipeline.load_data(RunConfig(env="CartPole-v1", demos=demo_file).resolved())
                            .fit_obs)
    np.testing.assert_array_equal(saved.weights, init.weights)
    sw = tmp_path / "sweep"
    assert sweep.main(["--env", "CartPole-v1", "--demos", demo_file, "--methods", "toy", "--seeds", "2",
                       "--out", str(sw), *TINY]) == 0
    table = open(sw / "table.md").read()
    assert "| toy |" in table, table


def test_a_method_owns_its_options(monkeypatch):
    # The flags a method reads are its own: --help lists each under the methods that
    # read it (from the registry, a toy method's too), and a flag that no method of
    # the run reads is one error line, in both commands.
    import dataclasses

    from jaxirl import cli, sweep
    from jaxirl import methods as m
    from jaxirl.errors import UserError
    from jaxirl.methods import options

    toy = dataclasses.replace(_toy_method(), options=(options.LR,))
    monkeypatch.setitem(m.base._METHODS, "toy", toy)
    text = train.build_parser().format_help()
    group = text[text.index("options of rbf, poly and toy:"):]
    assert group.split("\n")[1].lstrip().startswith("--lr"), group
    assert "options of rbf, nearest and pwil:" in text  # the reward's units
    for args in (["--method", "toy", "--lr", "0.5"], ["--method", "rbf", "--ard"],
                 ["--method", "nearest", "--geometry", "relevance"]):
        cli.check_method_options(train.build_parser().parse_args(args), (args[1],))
    for args, line in (
            (["--method", "toy", "--l2", "1"],
             "--l2 is an option of rbf and poly; --method toy does not read it"),
            (["--method", "gail", "--no-outside"],
             "--outside is an option of rbf; --method gail does not read it"),
            (["--method", "bc", "--k", "3"], "--k is an option of rbf;")):
        with pytest.raises(UserError, match=line):
            train.config_from_args(train.build_parser().parse_args(args))
    # a sweep: a flag counts when any of its methods reads it
    sweep.config_from_args(sweep.build_parser().parse_args(
        ["--methods", "rbf,gail", "--coverage", "0.3", "--k", "2,3"]))
    with pytest.raises(UserError, match="--coverage is an option of rbf; none of "
                       "--methods gail,bc reads it"):
        sweep.config_from_args(sweep.build_parser().parse_args(
            ["--methods", "gail,bc", "--coverage", "0.3"]))


def test_resumed_gail_run_equals_uninterrupted(demo_file, tmp_path, monkeypatch):
    from jaxirl import checkpoint

    small = ["--env", "CartPole-v1", "--demos", demo_file, "--method", "gail", "--epochs", "2",
             "--ppo-updates", "2", "--eval-episodes", "2", "--quiet"]
    full, part = tmp_path / "full", tmp_path / "part"
    assert train.main([*small, "--out", str(full)]) == 0
    real_save = checkpoint.save

    def interrupt_after_first_epoch(path, tree):
        real_save(path, tree)
        raise KeyboardInterrupt

    monkeypatch.setattr(checkpoint, "save", interrupt_after_first_epoch)
    assert train.main([*small, "--out", str(part)]) == 130
    monkeypatch.setattr(checkpoint, "save", real_save)
    assert train.main(["--resume", str(part), "--quiet"]) == 0
    a, b = ([json.loads(x) for x in open(d / "metrics.jsonl")] for d in (full, part))
    assert len(a) == len(b) == 2
    for ra, rb in zip(a, b, strict=True):
        for k in ("disc_loss", "rollout_return", "expert_d", "policy_d"):
            np.testing.assert_allclose(ra[k], rb[k], rtol=1e-5, err_msg=k)
    ta, tb = (json.load(open(d / "table_row.json")) for d in (full, part))
    assert ta["returns"] == tb["returns"]


def test_default_method_is_rbf_and_out_dirs_name_the_method():
    args = train.build_parser().parse_args([])
    assert args.method == "rbf"
    cfg = RunConfig(env="seals/CartPole-v0").resolved()
    assert cfg.method == "rbf" and cfg.out.endswith("seals-CartPole-v0-learned-s0")
    gail = RunConfig(env="seals/CartPole-v0", method="gail").resolved()
    assert gail.out.endswith("seals-CartPole-v0-gail-s0")
    derived = task_settings.derive(cfg.spec)
    assert cfg.epochs == derived.epochs  # a criterion's maximum
    assert gail.epochs == 2 * derived.fixed_epochs  # no criterion: a fixed count
    assert RunConfig.from_dict(gail.to_dict()).resolved() == gail


# ------------------------------------------------------------------------- slow
@pytest.mark.slow
def test_gail_reaches_the_expert_on_seals_cartpole(tmp_path):
    # The default GAIL run on seals/CartPole-v0 (the cached PPO expert's 10 x 500-step
    # demonstrations, 10 epochs of 60 PPO updates): its policy clears 95% of the
    # expert's return over 100 gymnasium episodes.
    cfg = RunConfig(env="seals/CartPole-v0", method="gail",
                    out=str(tmp_path / "gail")).resolved()
    row = runs.run(cfg, progress=False)
    r = row["returns"]
    assert r["irl_policy"]["mean"] >= 0.95 * r["expert"]["mean"], r


def test_gail_reward_is_the_logit_where_episodes_terminate():
    # -log(1 - D) > 0 pays for survival on a task that ends when it succeeds: the
    # logit there, the original's reward on fixed-horizon tasks or with --no-absorbing.
    def reward_of(**kw):
        cfg = RunConfig(method="gail", **kw).resolved()
        return methods.adversarial_machine(cfg, adversarial.GAIL).irl.adv.gail_reward

    assert reward_of(env="Acrobot-v1") == "logit"
    assert reward_of(env="seals/CartPole-v0") == "softplus"
    assert reward_of(env="Acrobot-v1", absorbing=False) == "softplus"
