"""The IRL epoch: Algorithm 1's update, masks, padding, vmap, determinism, no collapse."""

import dataclasses

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from typing import NamedTuple

from jaxirl import config, irl, ppo, widths
from jaxirl.families import POLY, RBF
from jaxirl.families.base import RewardFamily
from jaxirl.losses import feature_expectations

ENV = "CartPole-v1"


@pytest.fixture(scope="module")
def expert_obs():
    rng = np.random.default_rng(0)
    # Three clumps of near-upright CartPole states.
    centres = np.array([[-0.5, 0.0, 0.0, 0.0], [0.5, 0.0, 0.02, 0.0], [0.0, 0.5, -0.02, 0.3]])
    x = centres[rng.integers(0, 3, 600)] + 0.05 * rng.normal(size=(600, 4))
    return x.astype(np.float32)


@pytest.fixture(scope="module")
def machine():
    tiny = ppo.default_config(
        ENV, warm_start=True, num_envs=4, num_steps=16, num_updates=2, num_minibatches=2
    )
    cfg = config.StaticConfig(env_name=ENV, ppo=tiny, rollout_envs=4, rollout_steps=20)
    m = irl.make_irl(cfg, RBF)
    return m, jax.jit(m.step)


def _state(machine, expert_obs, method="learned", k=3, k_max=None, seed=0):
    m, _ = machine
    params = widths.init_rbf(expert_obs, k, method, seed=0, k_max=k_max)
    hp = config.make_hparams(learn_widths=method == "learned", width_lr=0.1)
    return m.init(jax.random.key(seed), params, hp)


def test_weight_update_is_algorithm_1(expert_obs):
    # SGD on L: w <- w + lr * (mu_E - mu_R), exactly (no L2, widths frozen).
    params = widths.init_rbf(expert_obs, 3, "cluster", seed=0)
    hp = config.make_hparams(lr=0.5)
    opt_state = irl.make_optimizer(RBF, params, hp).init(params)
    policy_obs = jnp.asarray(expert_obs[::-1][:200].reshape(20, 10, 4) + 0.4)
    w = jnp.ones((20, 10))
    mu_e, mu_p = feature_expectations(RBF, params, jnp.asarray(expert_obs), policy_obs, w)
    new, _, _ = irl.update_reward(
        RBF, params, opt_state, params, hp, jnp.asarray(expert_obs), policy_obs, w
    )
    np.testing.assert_allclose(new.weights, 0.5 * (mu_e - mu_p), rtol=1e-5, atol=1e-7)
    np.testing.assert_array_equal(new.log_widths, params.log_widths)
    np.testing.assert_array_equal(new.centres, params.centres)


def test_learned_widths_stay_bounded_and_finite(expert_obs):
    # An adversarial setting: rollouts sit on single expert states, which rewards
    # shrinking widths onto them. 300 Adam steps later the widths are bounded by
    # init +- log_width_range and pulled back by the regulariser: no collapse, no NaN.
    params = widths.init_rbf(expert_obs, 3, "learned", seed=0)
    hp = config.make_hparams(learn_widths=True, width_lr=0.2, lr=5.0)
    opt_state = irl.make_optimizer(RBF, params, hp).init(params)
    policy_obs = jnp.asarray(np.repeat(expert_obs[:3], 40, 0).reshape(12, 10, 4) + 0.3)
    w = jnp.ones((12, 10))
    ex = jnp.asarray(expert_obs)
    step = jax.jit(irl.update_reward, static_argnums=0)
    p = params
    for _ in range(300):
        p, opt_state, loss = step(RBF, p, opt_state, params, hp, ex, policy_obs, w)
    assert np.isfinite(float(loss))
    lo = params.log_widths - hp.log_width_range - 1e-6
    hi = params.log_widths + hp.log_width_range + 1e-6
    assert np.all(p.log_widths >= lo) and np.all(p.log_widths <= hi)
    assert not np.allclose(p.log_widths, params.log_widths)  # they did learn
    assert np.all(np.exp(p.log_widths) > 0.2 * np.exp(params.log_widths))


def test_only_learned_method_moves_widths(machine, expert_obs):
    _, step = machine
    for method, moves in (("cluster", False), ("learned", True)):
        s = _state(machine, expert_obs, method)
        # Epoch 1 starts from w = 0, where dL/dlog(sigma) = w * (...) = 0; epoch 2 moves.
        s2, m = step(*step(s, jnp.asarray(expert_obs))[:1], jnp.asarray(expert_obs))
        moved = not np.allclose(s2.reward_params.log_widths, s.reward_params.log_widths)
        assert moved == moves, method
        assert not np.allclose(s2.reward_params.weights, 0.0)
        assert np.isfinite(float(m["gap"])) and float(m["gap"]) > 0


def test_frozen_hparams_keep_the_reward(machine, expert_obs):
    m, step = machine
    params = widths.init_rbf(expert_obs, 3, "learned", seed=0)
    params = params._replace(weights=jnp.array([1.0, -1.0, 0.5]))
    s = m.init(jax.random.key(0), params, irl.frozen(config.make_hparams(learn_widths=True)))
    s2, _ = step(s, jnp.asarray(expert_obs))
    chex.assert_trees_all_close(s2.reward_params, params)
    assert int(s2.ppo_state.update_step) == 2  # but the policy trained


def test_same_key_same_numbers_and_jit_equals_eager(machine, expert_obs):
    m, step = machine
    s = _state(machine, expert_obs)
    a, ma = step(s, jnp.asarray(expert_obs))
    b, mb = step(s, jnp.asarray(expert_obs))
    chex.assert_trees_all_equal(ma, mb)
    c, mc = m.step(s, jnp.asarray(expert_obs))
    chex.assert_trees_all_close(ma, mc, rtol=1e-4, atol=1e-5)


def test_padded_k_equals_unpadded(machine, expert_obs):
    _, step = machine
    s3 = _state(machine, expert_obs, "cluster", k=3)
    s5 = _state(machine, expert_obs, "cluster", k=3, k_max=5)
    a, ma = step(s3, jnp.asarray(expert_obs))
    b, mb = step(s5, jnp.asarray(expert_obs))
    np.testing.assert_allclose(ma["gap"], mb["gap"], rtol=1e-5)
    wa, wb = ma["reward_params"].weights, mb["reward_params"].weights
    np.testing.assert_allclose(wb[:3], wa, rtol=1e-5, atol=1e-8)
    np.testing.assert_array_equal(wb[3:], 0.0)


def test_vmapped_step_equals_single_steps(machine, expert_obs):
    # A sweep: K in {2, 3} (padded to 3) x two width methods, one compiled call.
    _, step = machine
    states = [
        _state(machine, expert_obs, method, k=k, k_max=3, seed=i)
        for i, (method, k) in enumerate([("cluster", 2), ("learned", 3)])
    ]
    stacked = jax.tree.map(lambda *x: jnp.stack(x), *states)
    out, m = jax.jit(jax.vmap(step, (0, None)))(stacked, jnp.asarray(expert_obs))
    for i, s in enumerate(states):
        _, mi = step(s, jnp.asarray(expert_obs))
        chex.assert_trees_all_close(
            jax.tree.map(lambda x: x[i], m), mi, rtol=2e-4, atol=1e-5
        )


def test_poly_baseline_runs_through_the_same_loop(machine, expert_obs):
    m = irl.make_irl(machine[0].cfg, POLY)
    poly = widths.init_poly(expert_obs)
    s = m.init(jax.random.key(0), poly, config.make_hparams())
    s2, met = jax.jit(m.step)(s, jnp.asarray(expert_obs))
    assert s2.reward_params.weights.shape == (14,)  # 4 + 4*5/2
    assert not np.allclose(s2.reward_params.weights, 0.0)
    assert np.isfinite(float(met["gap"]))


def test_first_episode_weights():
    done = jnp.array([[0, 0], [1, 0], [0, 0], [0, 1]], jnp.float32)
    trunc = jnp.zeros_like(done)
    from jaxirl.types import Transition

    t = Transition(done, done, done, done, trunc, done)
    np.testing.assert_array_equal(
        irl.first_episode_weights(t), [[1, 1], [1, 1], [0, 1], [0, 1]]
    )


def test_static_config_round_trips():
    cfg = config.StaticConfig(env_name="Pendulum-v1", ppo=ppo.default_config("Pendulum-v1"))
    assert config.StaticConfig.from_dict(cfg.to_dict()) == cfg
    hash(cfg)
    assert dataclasses.replace(cfg, rollout_envs=8) != cfg


class ToyParams(NamedTuple):
    """A third family, defined here only: ``R(s) = w . tanh(A s + b) + c``."""

    proj: jax.Array  # [F, d], moved by the "shape" optimiser when widths may learn
    offset: jax.Array  # [F]
    weights: jax.Array  # [F]
    bias: jax.Array  # []


def _toy_features(p, s):
    return jnp.tanh(jnp.asarray(s) @ p.proj.T + p.offset)


TOY = RewardFamily(
    name="toy-tanh",
    params_type=ToyParams,
    reward=lambda p, s: _toy_features(p, s) @ p.weights + p.bias,
    features=_toy_features,
    labels=lambda p: ToyParams("shape", "frozen", "weights", "frozen"),
    mask_grads=lambda g, hp: g._replace(proj=g.proj * hp.width_mask),
    penalties=lambda p, init, hp: (hp.width_reg * jnp.sum((p.proj - init.proj) ** 2),),
    project=lambda p, init, hp: p._replace(proj=jnp.clip(p.proj, -10.0, 10.0)),
    report=lambda p: {"proj_norm": jnp.linalg.norm(p.proj)},
    meta=lambda p: {"features": int(p.weights.shape[0])},
    template=lambda meta: None,
)


def test_a_third_family_runs_the_unchanged_irl_step(machine, expert_obs):
    # make_irl takes any RewardFamily: jit and vmap over two seeds, Algorithm 1 on its
    # weights (w0 = 0, so the first step is lr * (mu_E - mu_R) exactly), its "shape"
    # parameters moving by Adam once the weights are non-zero.
    m = irl.make_irl(machine[0].cfg, TOY)
    rng = np.random.default_rng(0)
    p0 = ToyParams(jnp.asarray(rng.normal(size=(6, 4)), jnp.float32), jnp.zeros(6),
                   jnp.zeros(6), jnp.zeros(()))
    hp = config.make_hparams(lr=0.5, learn_widths=True, width_lr=0.1)
    ex = jnp.asarray(expert_obs)
    states = jax.tree.map(lambda *x: jnp.stack(x),
                          *[m.init(jax.random.key(i), p0, hp) for i in range(2)])
    step = jax.jit(jax.vmap(m.step, (0, None)))
    s1, m1 = step(states, ex)
    s2, m2 = step(s1, ex)
    assert np.all(np.isfinite(m2["gap"])) and np.all(m1["gap"] > 0)
    assert m2["proj_norm"].shape == (2,)
    np.testing.assert_allclose(m1["reward_params"].weights, s1.reward_params.weights)
    assert not np.allclose(s1.reward_params.weights[0], s1.reward_params.weights[1])
    np.testing.assert_array_equal(s1.reward_params.proj, states.reward_params.proj)
    assert not np.allclose(s2.reward_params.proj, s1.reward_params.proj)
    # One update on fixed "rollout" states is Algorithm 1 on the toy features too:
    w = jnp.ones((4, 5))
    pol = ex[:20].reshape(4, 5, 4) + 0.3
    mu_e, mu_p = feature_expectations(TOY, p0, ex, pol, w)
    new, _, _ = irl.update_reward(
        TOY, p0, irl.make_optimizer(TOY, p0, hp).init(p0), p0, hp, ex, pol, w
    )
    np.testing.assert_allclose(new.weights, 0.5 * (mu_e - mu_p), rtol=1e-5, atol=1e-7)


# ---------------------------------------------------------------- absorbing states
def test_live_fraction_counts_absorbed_steps_only_after_a_termination():
    from jaxirl.losses import live_fraction

    # 3 episodes against a 10-step horizon: terminated at 4 (6 absorbed steps),
    # truncated at 7 (its own length), cut at 12 (longer than the horizon: none).
    live = live_fraction(jnp.array([4.0, 7.0, 12.0]), jnp.array([1.0, 0.0, 0.0]), 10)
    np.testing.assert_allclose(float(live), 23 / 29, rtol=1e-6)
    # Nothing terminated: exactly 1 (so the loss is unchanged, bit for bit).
    assert float(live_fraction(jnp.array([5.0, 9.0]), jnp.zeros(2), 10)) == 1.0
    # The expert's host-side mirror agrees on a demonstrations file.
    from types import SimpleNamespace

    from jaxirl import demos

    eps = SimpleNamespace(
        observations=[np.zeros((5, 2)), np.zeros((8, 2))],
        actions=[np.zeros(4, np.int64), np.zeros(7, np.int64)],
        rewards=[np.zeros(4), np.zeros(7)],
        terminations=[np.array([0, 0, 0, 1], bool), np.zeros(7, bool)],
        truncations=[np.zeros(4, bool), np.array([0] * 6 + [1], bool)],
    )
    d = demos.from_episodes(eps, {"environment": "x"})
    assert demos.live_fraction(d, 10) == pytest.approx(11 / 17)
    assert demos.live_fraction(d, 4) == 1.0


def test_absorbing_bias_gradient_is_the_live_fraction_gap(expert_obs):
    # With absorbing states the reward's constant has gradient live_R - live_E (the
    # absorbing state pays 0): a policy that dies sooner than the expert raises the
    # bias (surviving pays), one that lives longer than the expert lowers it.
    params = widths.init_rbf(expert_obs, 3, "cluster", seed=0)
    policy_obs = jnp.asarray(expert_obs[:200].reshape(20, 10, 4))
    w = jnp.ones((20, 10))
    for absorbing, e_live, p_live, step in ((1.0, 1.0, 0.25, 0.75), (1.0, 0.1, 1.0, -0.9),
                                            (0.0, 0.1, 1.0, 0.0)):
        hp = config.make_hparams(lr=1.0, absorbing=bool(absorbing))
        opt_state = irl.make_optimizer(RBF, params, hp).init(params)
        new, _, _ = irl.update_reward(RBF, params, opt_state, params, hp,
                                      jnp.asarray(expert_obs), policy_obs, w,
                                      jnp.float32(e_live), jnp.float32(p_live))
        np.testing.assert_allclose(float(new.bias - params.bias), step, atol=1e-5)


def test_absorbing_state_weights_match_live_means_whatever_the_live_fractions(expert_obs):
    # The state weights move by mu_E - mu_R, means over each side's live states: an
    # expert that ends its episodes a tenth of the way in (reaching its goal) does not
    # shrink its features against a policy alive throughout; only the constant learns
    # from the live fractions.
    params = widths.init_rbf(expert_obs, 3, "cluster", seed=0)
    policy_obs = jnp.asarray(expert_obs[200:400].reshape(20, 10, 4) * 1.5)
    w = jnp.ones((20, 10))
    mu_e, mu_p = feature_expectations(RBF, params, jnp.asarray(expert_obs), policy_obs, w)
    steps = []
    for e_live, p_live in ((1.0, 1.0), (0.1, 1.0), (1.0, 0.3)):
        hp = config.make_hparams(lr=1.0, absorbing=True)
        opt_state = irl.make_optimizer(RBF, params, hp).init(params)
        new, _, _ = irl.update_reward(RBF, params, opt_state, params, hp,
                                      jnp.asarray(expert_obs), policy_obs, w,
                                      jnp.float32(e_live), jnp.float32(p_live))
        steps.append(np.asarray(new.weights - params.weights))
        np.testing.assert_allclose(float(new.bias - params.bias), e_live - p_live,
                                   atol=1e-5)
    np.testing.assert_allclose(steps[0], np.asarray(mu_e - mu_p), rtol=1e-4, atol=1e-6)
    for s in steps[1:]:
        np.testing.assert_allclose(s, steps[0], rtol=1e-5, atol=1e-7)


def test_the_outside_weight_falls_when_the_policy_leaves_the_kernels(expert_obs):
    # The outside feature 1 - max_k phi_k is matched like the others: its weight moves
    # by lr (E_expert[1 - max phi] - E_policy[1 - max phi]); a policy whose states lie
    # further from every kernel than the expert's lowers it, so that leaving the
    # expert's states stops paying the bias. With hp.outside = 0 it stays at 0.
    params = widths.init_rbf(expert_obs, 3, "cluster", seed=0)
    expert = jnp.asarray(expert_obs)
    policy_obs = jnp.asarray(expert_obs[:200].reshape(20, 10, 4) * 3.0)
    w = jnp.ones((20, 10))
    out_e = float((1 - RBF.features(params, expert).max(-1)).mean())
    out_p = float((1 - RBF.features(params, policy_obs).max(-1)).mean())
    assert out_p > out_e + 0.1
    for outside, step in ((True, out_e - out_p), (False, 0.0)):
        hp = config.make_hparams(lr=1.0, outside=outside)
        opt_state = irl.make_optimizer(RBF, params, hp).init(params)
        new, _, _ = irl.update_reward(RBF, params, opt_state, params, hp, expert,
                                      policy_obs, w, jnp.float32(1.0), jnp.float32(1.0))
        np.testing.assert_allclose(float(new.outside - params.outside), step, atol=1e-5)
        np.testing.assert_allclose(float(new.bias), 0.0)
    far = jnp.full((1, 4), 1e3)  # outside every kernel: the bias plus the outside weight
    np.testing.assert_allclose(
        RBF.reward(new._replace(outside=jnp.float32(-0.5)), far), [-0.5], atol=1e-6)


def test_absorbing_off_ignores_the_experts_live_fraction(machine, expert_obs):
    # hp.absorbing = 0 is the plain-means objective whatever Expert.live says, and an
    # [N, d] array is an Expert with live 1: one program, the same numbers.
    m, step = machine
    s = _state(machine, expert_obs)
    a, ma = step(s, jnp.asarray(expert_obs))
    b, mb = step(s, irl.Expert(jnp.asarray(expert_obs), jnp.float32(0.3)))
    chex.assert_trees_all_equal(a.reward_params, b.reward_params)
    assert float(ma["live"]) == 1.0 and float(a.reward_params.bias) == 0.0


def test_policy_live_fraction_of_a_rollout():
    # 2 envs, 6 steps: env 0 terminates at step 2 (3 live states, 3 absorbed), env 1
    # is truncated at step 3 and then terminates in its second episode (ignored).
    from types import SimpleNamespace

    done = jnp.zeros((6, 2)).at[2, 0].set(1.0).at[5, 1].set(1.0)
    trunc = jnp.zeros((6, 2)).at[3, 1].set(1.0)
    traj = SimpleNamespace(done=done, truncation=trunc)
    w = irl.first_episode_weights(traj)
    on, off = config.make_hparams(absorbing=True), config.make_hparams()
    np.testing.assert_allclose(float(irl.policy_live_fraction(traj, w, on)), 7 / 10)
    assert float(irl.policy_live_fraction(traj, w, off)) == 1.0


def test_absorbing_step_lowers_the_bias_when_the_expert_ends_sooner(machine, expert_obs):
    # An expert that ends its episodes by termination a quarter of the way into the
    # horizon (live 0.25) against a policy alive throughout its 20-step rollout
    # (CartPole's first steps): the bias falls by lr * (live_R - live_E).
    m, step = machine
    params = widths.init_rbf(expert_obs, 3, "cluster", seed=0)
    hp = config.make_hparams(lr=1.0, absorbing=True)
    s = m.init(jax.random.key(0), params, hp)
    new, metrics = step(s, irl.Expert(jnp.asarray(expert_obs), jnp.float32(0.25)))
    live = float(metrics["live"])
    assert live > 0.25
    np.testing.assert_allclose(float(new.reward_params.bias), 0.25 - live, rtol=1e-4)


# ---------------------------------------------------------------- held ends
def test_policy_held_counts_each_terminated_episodes_last_state_to_the_horizon():
    # 2 envs, 6 steps: env 0 terminates at step 2 and its last state counts for the
    # 3 steps left; env 1 is truncated at step 3 (nothing held) and what follows is
    # not its first episode.
    from types import SimpleNamespace

    done = jnp.zeros((6, 2)).at[2, 0].set(1.0).at[5, 1].set(1.0)
    trunc = jnp.zeros((6, 2)).at[3, 1].set(1.0)
    obs = jnp.arange(12.0).reshape(6, 2, 1)
    traj = SimpleNamespace(done=done, truncation=trunc, obs=obs, next_obs=obs + 100.0,
                           action=jnp.zeros((6, 2, 1)))
    w = irl.first_episode_weights(traj)
    x, held = irl.policy_held(RBF, traj, w)
    assert x.shape == (12, 2, 1) and held.shape == (12, 2)
    np.testing.assert_array_equal(held[:6], w)
    want = np.zeros((6, 2))
    want[2, 0] = 3.0
    np.testing.assert_array_equal(held[6:], want)
    np.testing.assert_array_equal(x[6 + 2, 0], obs[2, 0] + 100.0)
    # the weighted mean of a state's coordinate: the held state among the live ones
    mean = float((x[..., 0] * held).sum() / held.sum())
    np.testing.assert_allclose(mean, (0 + 2 + 4 + 3 * 104 + 1 + 3 + 5 + 7) / 10)


def test_held_expert_ends_move_the_weights_toward_where_the_expert_ends(expert_obs):
    # An expert whose episodes all end in the clump of its first state: holding
    # those ends for the rest of the horizon raises that clump's kernel in the
    # expert's means the most (and so its weight's step), the others fall.
    params = widths.init_rbf(expert_obs, 3, "cluster", seed=0)
    ends = jnp.repeat(jnp.asarray(expert_obs[:1]), 10, 0)
    home = int(jnp.argmax(RBF.features(params, ends[:1])[0]))
    expert = irl.Expert(jnp.asarray(expert_obs), jnp.float32(1.0), None, ends,
                        jnp.full((10,), 60.0))
    x, w = irl.expert_held(RBF, expert)
    assert x.shape == (610, 4) and float(w.sum()) == 600 + 600
    mu_plain, _ = feature_expectations(RBF, params, jnp.asarray(expert_obs),
                                       jnp.asarray(expert_obs)[None], jnp.ones((1, 600)))
    mu_held, _ = feature_expectations(RBF, params, x, jnp.asarray(expert_obs)[None],
                                      jnp.ones((1, 600)), w)
    assert int(jnp.argmax(mu_held - mu_plain)) == home
    assert float(mu_held[home]) > float(mu_plain[home]) + 0.2
    assert np.all(np.delete(np.asarray(mu_held - mu_plain), home) < 0)


def test_held_ends_step_jits_and_vmaps(expert_obs):
    # StaticConfig.hold_ends: the step reads the expert's held ends and the rollouts'
    # (CartPole's first policies drop the pole) and vmaps over seeds.
    tiny = ppo.default_config(
        ENV, warm_start=True, num_envs=4, num_steps=16, num_updates=2, num_minibatches=2
    )
    held_cfg = config.StaticConfig(env_name=ENV, ppo=tiny, rollout_envs=4,
                                   rollout_steps=20, hold_ends=True)
    m = irl.make_irl(held_cfg, RBF)
    params = widths.init_rbf(expert_obs, 3, "cluster", seed=0)
    hp = config.make_hparams(lr=1.0)
    states = jax.vmap(lambda k: m.init(k, params, hp))(
        jax.random.split(jax.random.key(0), 2))
    ends = jnp.asarray(expert_obs[:3])
    expert = irl.Expert(jnp.asarray(expert_obs), jnp.float32(1.0), None, ends,
                        jnp.full((3,), 10.0))
    new, metrics = jax.jit(jax.vmap(m.step, in_axes=(0, None)))(states, expert)
    assert new.reward_params.weights.shape == (2, 3)
    assert np.all(np.isfinite(np.asarray(metrics["gap"])))
    assert float(metrics["live"][0]) == 1.0  # no absorbing state: nothing is "dead"
