"""PPO: invariants (vmap, jit, keys, warm start), injected rewards, GAE, policies.

Compilation dominates on CPU, so the compiled functions are built once per module
(``functools.cache``) and shared; the configs are tiny except where learning is the
point.
"""

from __future__ import annotations

import dataclasses
import functools

import chex
import flax.linen as nn
import jax
import jax.extend.core as jex_core
import jax.numpy as jnp
import numpy as np
import pytest

import envs

from envs import gymnasium_adapter
from jaxirl import ppo
from jaxirl.evaluation import as_numpy_policy
from jaxirl.types import Transition

TINY = ppo.PPOConfig(
    num_envs=2,
    num_steps=8,
    num_updates=2,
    update_epochs=1,
    num_minibatches=2,
    anneal_lr=True,
    anneal_horizon=4,
    hidden_sizes=(16,),
    normalize_obs=True,
)


# Pendulum's tiny runs also exercise the return-based reward normalisation.
TINY_PENDULUM = dataclasses.replace(TINY, normalize_reward=True)


@functools.cache
def _tiny(env_name: str = "CartPole-v1"):
    cfg = TINY_PENDULUM if env_name == "Pendulum-v1" else TINY
    init, train = ppo.make_ppo(env_name, cfg)
    return init, train, jax.jit(init), jax.jit(train)


# --------------------------------------------------------------------------- units
def test_gae_bootstraps_truncation_not_termination():
    # One env, 3 steps: step 0 ordinary, step 1 truncated (bootstrap V = 10 of the
    # state it reached), step 2 terminated (no bootstrap). gamma 0.5, lambda 1.
    rewards = jnp.array([[1.0], [1.0], [1.0]])
    values = jnp.array([[2.0], [3.0], [4.0]])
    next_values = jnp.array([[3.0], [10.0], [99.0]])
    terminated = jnp.array([[0.0], [0.0], [1.0]])
    done = jnp.array([[0.0], [1.0], [1.0]])
    adv, target = ppo.compute_gae(
        rewards, values, next_values, terminated, done, 0.5, 1.0
    )
    # t=2: 1 - 4 = -3. t=1: 1 + 0.5 * 10 - 3 = 3 (episode ends: no recursion).
    # t=0: delta 1 + 0.5 * 3 - 2 = 0.5, plus 0.5 * 1 * A_1 = 1.5 -> 2.0.
    np.testing.assert_allclose(adv[:, 0], [2.0, 3.0, -3.0])
    np.testing.assert_allclose(target, adv + values)


@pytest.mark.parametrize("clip_value", [True, False])
def test_ppo_loss_hand_computed_with_binding_clips(clip_value):
    # Four samples, two actions, uniform new logits: logp_new = log 1/2 everywhere,
    # entropy log 2. Old log-probs set so the ratios are r = (1.5, 0.5, 1.1, 0.9).
    # A = (1, -1, 2, -2): mean 0, std sqrt(2.5) = s. With clip_eps 0.2:
    #   i0: r a = 1.5/s, clip 1.2/s -> 1.2/s (clip binds)
    #   i1: r a = -0.5/s, clip -0.8/s -> -0.8/s (clip binds)
    #   i2: 2.2/s, i3: -1.8/s (inside the clip range)
    # actor = -(1.2 - 0.8 + 2.2 - 1.8) / (4 s) = -0.2 / sqrt(2.5) = -0.126491106.
    # Values: old 0, new (0.1, 0.5, -0.3, 0), target (1, 1, -1, 0):
    #   unclipped errors (0.81, 0.25, 0.49, 0); clipped new (0.1, 0.2, -0.2, 0)
    #   gives (0.81, 0.64, 0.64, 0); the max is (0.81, 0.64, 0.64, 0).
    #   value = 0.5 * 2.09 / 4 = 0.26125 (clip_value), 0.5 * 1.55 / 4 = 0.19375.
    # approx_kl = mean(r - 1 - log r) = 0.0744330; clip_frac = 2/4.
    cfg = ppo.PPOConfig(
        clip_eps=0.2, vf_coef=0.5, ent_coef=0.01, clip_value=clip_value
    )
    r = np.array([1.5, 0.5, 1.1, 0.9], np.float32)
    params = {
        "logits": jnp.zeros((4, 2)),
        "value": jnp.array([0.1, 0.5, -0.3, 0.0]),
    }
    mb = ppo.PPOBatch(
        obs_in=jnp.zeros((4, 1)),
        action=jnp.array([0, 1, 0, 1], jnp.int32),
        logp=jnp.asarray(np.log(0.5) - np.log(r)),
        value=jnp.zeros(4),
        advantage=jnp.array([1.0, -1.0, 2.0, -2.0]),
        target=jnp.array([1.0, 1.0, -1.0, 0.0]),
    )

    def apply_fn(p, obs_in):
        return p["logits"], p["value"]

    total, aux = ppo.compute_ppo_loss(apply_fn, params, mb, cfg, True)
    value_loss = 0.26125 if clip_value else 0.19375
    expected = {
        "actor_loss": -0.126491106,
        "value_loss": value_loss,
        "entropy": 0.693147181,
        "approx_kl": 0.0744330,
        "clip_frac": 0.5,
        "total_loss": -0.126491106 + 0.5 * value_loss - 0.01 * 0.693147181,
    }
    for name, want in expected.items():
        np.testing.assert_allclose(aux[name], want, atol=2e-6, err_msg=name)
    np.testing.assert_allclose(total, expected["total_loss"], atol=2e-6)
    # Clipped samples pass no policy gradient (and the entropy's is 0 at uniform
    # logits); the others do.
    grads, _ = jax.grad(ppo.compute_ppo_loss, argnums=1, has_aux=True)(
        apply_fn, params, mb, cfg, True
    )
    np.testing.assert_array_equal(grads["logits"][:2], 0.0)
    assert np.all(np.abs(np.asarray(grads["logits"][2:])) > 1e-3)


def test_running_stats_match_numpy():
    rng = np.random.default_rng(0)
    xs = [rng.normal(3.0, 2.0, size=(n, 3)).astype(np.float32) for n in (5, 40, 7)]
    stats = ppo.init_stats(3)
    for x in xs:
        stats = ppo.update_stats(stats, jnp.asarray(x))
    allx = np.concatenate(xs)
    np.testing.assert_allclose(stats.mean, allx.mean(0), rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(stats.var, allx.var(0), rtol=1e-3)
    assert float(stats.count) == pytest.approx(52, abs=1e-3)


def test_discounted_returns_restart_after_episode_end():
    r = jnp.ones((4, 1))
    done = jnp.array([[0.0], [1.0], [0.0], [0.0]])
    running, rets = ppo.discounted_returns(jnp.zeros(1), r, done, 0.5)
    np.testing.assert_allclose(rets[:, 0], [1.0, 1.5, 1.0, 1.5])
    np.testing.assert_allclose(running, [1.5])


def test_config_validation_and_defaults():
    with pytest.raises(ValueError, match="num_minibatches"):
        ppo.PPOConfig(num_envs=3, num_steps=5, num_minibatches=2)
    with pytest.raises(ValueError, match="unknown environment"):
        ppo.default_config("NoSuchEnv-v0")
    for name in envs.env_names():
        cfg = ppo.default_config(name)
        hash(cfg)  # static: usable as a jit static argument
        warm = ppo.default_config(name, warm_start=True)  # the task's IRL epoch
        assert warm.anneal_horizon > warm.num_updates  # decays over many epochs
    cfg = ppo.default_config("CartPole-v1", hidden_sizes=[32, 32])
    assert cfg.hidden_sizes == (32, 32)


@pytest.mark.parametrize("shape", [(4, 64), (64, 64), (64, 2), (16, 1)])
def test_orthogonal_init_matches_flax(shape):
    key = jax.random.key(3)
    ours = ppo.orthogonal(np.sqrt(2.0))(key, shape)
    ref = nn.initializers.orthogonal(np.sqrt(2.0))(key, shape)
    np.testing.assert_allclose(ours, ref, atol=2e-6)


def _jaxprs_in_params(params) -> list:
    """The sub-jaxprs of an equation's params (``jax.extend.core.jaxprs_in_params``
    from jax 0.10 on; pyproject.toml allows jax 0.6)."""
    out = []
    for v in params.values():
        for x in v if isinstance(v, (tuple, list)) else (v,):
            if isinstance(x, jex_core.ClosedJaxpr):
                out.append(x.jaxpr)
            elif isinstance(x, jex_core.Jaxpr):
                out.append(x)
    return out


def _primitives(jaxpr) -> set[str]:
    names = set()
    for eqn in jaxpr.eqns:
        names.add(eqn.primitive.name)
        for sub in _jaxprs_in_params(eqn.params):
            names |= _primitives(sub)
    return names


def test_vmapped_init_and_train_call_no_lapack():
    # jaxlib's batched LAPACK kernels (QR of flax's orthogonal init under vmap) have
    # deadlocked XLA's 2-thread CPU pool here; the whole run must stay free of them.
    init, train = _tiny()[:2]
    keys = jax.random.split(jax.random.key(0), 2)
    jaxpr = jax.make_jaxpr(jax.vmap(lambda k: train(init(k), None)))(keys)
    lapack = {"qr", "geqrf", "householder_product", "eigh", "svd", "lu", "cholesky"}
    assert not (_primitives(jaxpr.jaxpr) & lapack)


# --------------------------------------------------------------------------- invariants
def test_vmap_over_seeds_equals_single_calls():
    init, train, jinit, jtrain = _tiny()
    keys = jax.random.split(jax.random.key(0), 4)
    states, metrics = jax.jit(jax.vmap(train, (0, None)))(jax.vmap(init)(keys), None)
    for i in range(4):
        s_i, m_i = jtrain(jinit(keys[i]), None)
        chex.assert_trees_all_close(
            jax.tree.map(lambda x, i=i: x[i], (states.params, metrics)),
            (s_i.params, m_i),
            rtol=1e-4,
            atol=1e-5,
        )


def test_same_key_same_numbers_and_keys_matter():
    _, _, jinit, jtrain = _tiny()
    a = jtrain(jinit(jax.random.key(7)), None)
    b = jtrain(jinit(jax.random.key(7)), None)
    c = jtrain(jinit(jax.random.key(8)), None)
    chex.assert_trees_all_equal(
        jax.tree.map(jax.random.key_data, a[0].key),
        jax.tree.map(jax.random.key_data, b[0].key),
    )
    chex.assert_trees_all_equal(a[0].params, b[0].params)
    chex.assert_trees_all_equal(a[1], b[1])
    assert not np.allclose(a[1]["total_loss"], c[1]["total_loss"])


def test_jit_equals_nojit_where_cheap():
    # Op-by-op ``disable_jit`` of a whole ``train`` costs ~15 s of per-op compilation
    # on this CPU; the pure pieces it is made of are compared here (the whole run's
    # invariants are the vmap and same-key tests).
    _, _, jinit, _ = _tiny("Pendulum-v1")
    state = jinit(jax.random.key(3))
    obs = 3.0 * jax.random.normal(jax.random.key(4), (5, 3))
    stats = ppo.update_stats(state.obs_norm, obs)
    pol = ppo.make_policy("Pendulum-v1", TINY_PENDULUM, deterministic=False)
    pp = ppo.PolicyParams(state.params, stats)
    r = jnp.arange(12.0).reshape(6, 2)
    term = jnp.zeros((6, 2)).at[3].set(1.0)
    done = jnp.zeros((6, 2)).at[3:5].set(1.0)

    def pieces(pp, obs, key):
        return (
            pol(pp, obs, key),
            ppo.update_stats(pp.obs_norm, obs),
            ppo.compute_gae(r, 0.5 * r, r + 1.0, term, done, 0.9, 0.8),
            ppo.discounted_returns(jnp.ones(2), r, done, 0.9),
        )

    out_jit = jax.jit(pieces)(pp, obs, jax.random.key(5))
    with jax.disable_jit():
        out_eager = pieces(pp, obs, jax.random.key(5))
    chex.assert_trees_all_close(out_jit, out_eager, rtol=1e-5, atol=1e-6)


def test_warm_start_continues_schedule_and_state():
    _, _, jinit, jtrain = _tiny()
    fresh = jinit(jax.random.key(0))
    s1, m1 = jtrain(fresh, None)
    s2, m2 = jtrain(s1, None)
    assert int(s1.update_step) == 2 and int(s2.update_step) == 4
    # lr 2.5e-4 annealed over 4 updates: 1, 0.75 in the first call, 0.5, 0.25 after.
    np.testing.assert_allclose(
        np.concatenate([m1["lr"], m2["lr"]]), 2.5e-4 * np.array([1, 0.75, 0.5, 0.25])
    )
    # The second call starts from s1 (not from a re-initialised state): its result
    # differs from another first call, and the obs statistics kept accumulating.
    s1_again, _ = jtrain(fresh, None)
    chex.assert_trees_all_equal(s1_again.params, s1.params)
    assert not np.allclose(
        s2.params["params"]["actor_out"]["kernel"],
        s1.params["params"]["actor_out"]["kernel"],
    )
    assert float(s2.obs_norm.count) > float(s1.obs_norm.count) > 1.0
    assert jtrain._cache_size() == 1  # no recompilation for the warm start


def test_injected_reward_replaces_the_true_one():
    # CartPole-v1's true reward is 1 at every step, so an injected constant 1 must
    # give the same training as the true reward, and a constant 2 (no reward
    # normalisation) must not; vmapped over reward parameters in one call.
    _, _, _, train_true = _tiny()
    init, train = ppo.make_ppo(
        "CartPole-v1", TINY, reward_fn=lambda p, obs: jnp.full(obs.shape[:1], p)
    )
    states = jax.vmap(init)(jnp.stack([jax.random.key(0)] * 3))
    s, m = jax.jit(jax.vmap(train))(states, jnp.array([1.0, 2.0, -0.5]))
    s_true, _ = train_true(init(jax.random.key(0)), None)
    np.testing.assert_allclose(m["reward"], [[1.0] * 2, [2.0] * 2, [-0.5] * 2])
    np.testing.assert_allclose(m["true_reward"], 1.0)
    one = jax.tree.map(lambda x: x[0], s.params)
    chex.assert_trees_all_close(one, s_true.params, rtol=1e-5, atol=1e-6)
    # Doubling the reward doubles the value targets (about 4x the value loss) and
    # changes the parameters; Adam's step sizes alone hide it in any single bias.
    vl = np.asarray(m["value_loss"]).mean(1)
    assert vl[1] > 2.5 * vl[0], vl
    two = jax.tree.map(lambda x: x[1], s.params)
    diffs = jax.tree.map(lambda a, b: float(jnp.abs(a - b).max()), one, two)
    assert max(jax.tree.leaves(diffs)) > 1e-5, diffs


def test_held_ends_pay_a_terminated_step_the_held_states_reward_for_ever():
    # hold_ends: a terminated step earns its reward plus gamma / (1 - gamma) times the
    # reward of the state it ended in. With a constant reward c every step then
    # earns c or c / (1 - gamma), so the mean optimised reward of the first update
    # (the same rollout: same key, same initial policy) rises by c gamma / (1 -
    # gamma) a termination; CartPole-v1's first policies drop the pole, and over 64
    # steps nothing is truncated, so every episode that ended terminated.
    cfg = dataclasses.replace(TINY, num_steps=64)
    const = lambda p, obs: jnp.full(obs.shape[:1], p)  # noqa: E731
    metrics = {}
    for hold in (False, True):
        init, train = ppo.make_ppo("CartPole-v1", cfg, reward_fn=const, hold_ends=hold)
        _, metrics[hold] = jax.jit(train)(init(jax.random.key(0)), jnp.float32(2.0))
    ends = float(metrics[False]["episodes"][0])
    assert ends > 0 and float(metrics[True]["episodes"][0]) == ends
    steps = cfg.num_envs * cfg.num_steps
    np.testing.assert_allclose(float(metrics[False]["reward"][0]), 2.0)
    np.testing.assert_allclose(float(metrics[True]["reward"][0]),
                               2.0 + 2.0 * cfg.gamma / (1 - cfg.gamma) * ends / steps,
                               rtol=1e-5)


def test_reward_sees_raw_pre_step_observations():
    # x^2 + theta^2 of raw CartPole states is small (resets are uniform(-0.05, 0.05)
    # and a random policy's episodes are short); on normalised inputs it would be O(1).
    init, train = ppo.make_ppo(
        "CartPole-v1",
        TINY,
        reward_fn=lambda p, obs: p * (obs[:, 0] ** 2 + obs[:, 2] ** 2),
    )
    _, m = jax.jit(train)(init(jax.random.key(0)), jnp.float32(1.0))
    assert (np.asarray(m["reward"]) < 0.05).all(), m["reward"]
    assert (np.asarray(m["reward"]) > 0).all()


def test_policies_shapes_and_numpy_adapter():
    _, _, jinit, _ = _tiny()
    state = jinit(jax.random.key(0))
    pol = ppo.make_policy("CartPole-v1", TINY)
    a = jax.jit(pol)(state, jnp.zeros((5, 4)))
    assert a.shape == (5,) and a.dtype == jnp.int32
    a2 = pol(state.policy_params, jnp.zeros((5, 4)))
    np.testing.assert_array_equal(a, a2)
    with pytest.raises(ValueError, match="needs a key"):
        ppo.make_policy("CartPole-v1", TINY, deterministic=False)(
            state, jnp.zeros((1, 4))
        )
    npol = as_numpy_policy("CartPole-v1", TINY, state, deterministic=False, seed=1)
    eps = gymnasium_adapter.run_episodes("CartPole-v1", npol, 3, seed=0, max_steps=5)
    assert [len(x) for x in eps.actions] == [5, 5, 5]

    _, _, pinit, _ = _tiny("Pendulum-v1")
    pstate = pinit(jax.random.key(0))
    act = ppo.make_policy("Pendulum-v1", TINY_PENDULUM)(pstate, jnp.zeros((5, 3)))
    assert act.shape == (5, 1) and act.dtype == jnp.float32


def test_rollout_fields_and_truncation():
    _, _, jinit, _ = _tiny("Pendulum-v1")
    state = jinit(jax.random.key(0))
    roll = jax.jit(ppo.make_rollout("Pendulum-v1", TINY_PENDULUM, 3, 205))
    traj = roll(state, jax.random.key(1))
    assert isinstance(traj, Transition)
    chex.assert_shape([traj.obs, traj.next_obs], (205, 3, 3))
    chex.assert_shape(traj.action, (205, 3, 1))
    chex.assert_shape([traj.reward, traj.done, traj.truncation], (205, 3))
    np.testing.assert_array_equal(traj.done, 0.0)  # Pendulum never terminates
    np.testing.assert_array_equal(traj.truncation.sum(0), 1.0)
    np.testing.assert_array_equal(traj.truncation[199], 1.0)  # the 200-step limit
    # Within an episode next_obs is the next obs; after the cut a fresh start.
    np.testing.assert_allclose(traj.next_obs[:199], traj.obs[1:200], atol=1e-6)
    assert not np.allclose(traj.next_obs[199], traj.obs[200])
    again = roll(state, jax.random.key(1))
    chex.assert_trees_all_equal(traj, again)


# --------------------------------------------------------------------------- slow
@pytest.mark.slow
def test_cartpole_reaches_500_in_gymnasium_three_seeds():
    name = "CartPole-v1"
    cfg = ppo.default_config(name)
    init, train = ppo.make_ppo(name, cfg)
    keys = jax.random.split(jax.random.key(0), 3)
    states, _ = jax.jit(jax.vmap(lambda k: train(init(k), None)))(keys)
    means = []
    for i in range(3):
        state = jax.tree.map(lambda x, i=i: x[i], states)
        returns = gymnasium_adapter.evaluate_policy(
            name, as_numpy_policy(name, cfg, state), 100, seed=1000 * i
        )
        means.append(returns.mean())
    # Which seed falls short, if one does, depends on the CPU's vector instructions
    # (XLA's rounding): on an AVX2 CPU seed 0 earns 257.5 and the others 500; with
    # XLA_FLAGS=--xla_cpu_max_isa=AVX all three earn 500. So: two of three seeds at
    # 500, and none below 200 (a random policy earns about 20).
    assert sum(m == 500.0 for m in means) >= 2 and min(means) >= 200.0, means


@pytest.mark.slow
def test_seals_cartpole_expert_in_gymnasium():
    name = "seals/CartPole-v0"
    cfg = ppo.default_config(name)
    init, train = ppo.make_ppo(name, cfg)
    state, _ = jax.jit(lambda k: train(init(k), None))(jax.random.key(0))
    returns = gymnasium_adapter.evaluate_policy(
        name, as_numpy_policy(name, cfg, state), 100, seed=0
    )
    assert returns.mean() >= 495.0, returns.mean()


@pytest.mark.slow
def test_pendulum_expert_in_gymnasium():
    name = "Pendulum-v1"
    cfg = ppo.default_config(name)
    init, train = ppo.make_ppo(name, cfg)
    state, _ = jax.jit(lambda k: train(init(k), None))(jax.random.key(0))
    returns = gymnasium_adapter.evaluate_policy(
        name, as_numpy_policy(name, cfg, state), 100, seed=0
    )
    # Value iteration on a fine grid gives about -137 over random starts; the target
    # is -150 (rl-zoo's tuned TD3 / SAC reach about -150 to -160).
    assert returns.mean() >= -150.0, returns.mean()


def _x_reward(p, obs):
    """``p[0] + p[1] * x``: a constant, or a bonus for the cart's side of the track."""
    return p[0] + p[1] * obs[:, 0]


@functools.cache
def _x_runs():
    cfg = ppo.default_config("CartPole-v1", num_updates=100, anneal_lr=False)
    init, train = ppo.make_ppo("CartPole-v1", cfg, reward_fn=_x_reward)
    params = jnp.array([[2.0, 0.0], [1.0, 1.0], [1.0, -1.0]])
    states = jax.vmap(init)(jax.random.split(jax.random.key(1), 3))
    vtrain = jax.jit(jax.vmap(train))
    s1, m1 = vtrain(states, params)
    s2, m2 = vtrain(s1, params)  # warm start
    return cfg, s1, m1, s2, m2


def _mean_return(m, sl):
    er, n = np.asarray(m["episode_return"][:, sl]), np.asarray(m["episodes"][:, sl])
    return (er * n).sum(1) / np.maximum(n.sum(1), 1)


@pytest.mark.slow
def test_warm_start_keeps_learning():
    _, _, m1, s2, m2 = _x_runs()
    assert (np.asarray(s2.update_step) == 200).all()
    np.testing.assert_allclose(m2["reward"][0], 2.0)  # the injected constant
    early = _mean_return(m1, slice(0, 5))[0]
    late = _mean_return(m2, slice(-5, None))[0]
    # True return from ~25 (random) to near 500; the second call carried on.
    assert late > max(4 * early, 300), (early, late)


@pytest.mark.slow
def test_injected_reward_steers_the_policy():
    cfg, _, _, s2, _ = _x_runs()
    roll = jax.jit(jax.vmap(ppo.make_rollout("CartPole-v1", cfg, 16, 200), (0, None)))
    traj = roll(s2, jax.random.key(5))
    mean_x = np.asarray(traj.obs[..., 0].mean((1, 2)))
    assert mean_x[1] > 0.3 and mean_x[2] < -0.3, mean_x
