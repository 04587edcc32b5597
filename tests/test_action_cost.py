"""A state reward with a learned action cost: values, gradients, the feature-matching
update, the IRL step on a continuous task, saving, the controls, the CLI's checks."""


import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from jaxirl import checkpoint, config, irl, ppo, scoring, widths
from jaxirl.families import ACTION_COST, RBF, family_of
from jaxirl.families.action_cost import (
    ActionCostParams,
    action_features,
    inputs,
    on_states,
    with_action_cost,
)
from jaxirl.losses import feature_expectations
from jaxirl.reward import reward


@pytest.fixture(scope="module")
def states():
    rng = np.random.default_rng(0)
    return rng.normal(size=(300, 3)).astype(np.float32)


def _params(states, weight=-2.0, low=-2.0, high=2.0):
    base = widths.init_rbf(states, 3, "cluster", seed=0)
    p = with_action_cost(base, np.full(2, low), np.full(2, high))
    return p._replace(weights=jnp.asarray([weight], jnp.float32))


def test_reward_is_the_state_reward_plus_the_clipped_scaled_action_cost(states):
    p = _params(states)
    s = jnp.asarray(states[:4])
    a = jnp.array([[0.0, 0.0], [1.0, -1.0], [4.0, 0.5], [-3.0, -9.0]])
    # (clip(a) / 2)^2: [0, 0], [.25, .25], [1, .0625], [1, 1]; their means times -2
    cost = -2.0 * jnp.array([0.0, 0.25, 0.53125, 1.0])
    np.testing.assert_allclose(reward(p, inputs(s, a)), reward(p.base, s) + cost,
                               rtol=1e-6, atol=1e-6)
    assert family_of(p) is ACTION_COST and on_states(p) is p.base
    assert on_states(p.base) is p.base
    np.testing.assert_allclose(action_features(p, a)[:, 0], [0.0, 0.25, 0.53125, 1.0])
    phi = ACTION_COST.features(p, inputs(s, a))
    assert phi.shape == (4, 3 + 1)
    np.testing.assert_allclose(phi[:, :3], RBF.features(p.base, s), rtol=1e-6)


def test_inputs_of_another_width_are_refused(states):
    p = _params(states)
    with pytest.raises(ValueError, match=r"\[\.\.\., 5\]"):
        reward(p, jnp.zeros((2, 3)))


def test_gradients_match_finite_differences(states, x64):
    p = jax.tree.map(lambda x: jnp.asarray(x, jnp.float64), _params(states))
    rng = np.random.default_rng(1)
    x = jnp.asarray(np.concatenate(
        [states[:16], rng.uniform(-1.5, 1.5, (16, 2))], 1), jnp.float64)

    def total(weights, centres, log_widths):
        q = p._replace(weights=weights,
                       base=p.base._replace(centres=centres, log_widths=log_widths))
        return reward(q, x).sum()

    check_grads(total, (p.weights, p.base.centres, p.base.log_widths), order=1,
                modes=("rev",), atol=1e-5, rtol=1e-5)
    # and in the state and the action themselves (a differentiable module)
    check_grads(lambda z: reward(p, z).sum(), (x,), order=1, modes=("rev",),
                atol=1e-5, rtol=1e-5)


def test_feature_matching_charges_a_policy_that_acts_harder_than_the_expert(states):
    # The action weight's gradient step is lr * (E_E[e(a)] - E_pi[e(a)]), e the mean
    # square of a / bound.
    p = _params(states, weight=0.0)
    hp = config.make_hparams(lr=0.5)
    opt = irl.make_optimizer(ACTION_COST, p, hp).init(p)
    rng = np.random.default_rng(2)
    expert = inputs(jnp.asarray(states), 0.1 * rng.normal(size=(300, 2)))
    policy = inputs(jnp.asarray(states[:200]).reshape(20, 10, 3),
                    rng.uniform(-2, 2, (20, 10, 2)))
    w = jnp.ones((20, 10))
    mu_e, mu_p = feature_expectations(ACTION_COST, p, expert, policy, w)
    new, _, _ = irl.update_reward(ACTION_COST, p, opt, p, hp, expert, policy, w)
    np.testing.assert_allclose(new.weights, 0.5 * (mu_e - mu_p)[3:], rtol=1e-5)
    assert new.weights[0] < -0.1  # E_pi[e] = 1/3 against 0.0025
    np.testing.assert_allclose(new.base.weights, 0.5 * (mu_e - mu_p)[:3], rtol=1e-5,
                               atol=1e-7)
    np.testing.assert_array_equal(new.low, p.low)


def test_the_irl_step_learns_an_action_cost_on_a_continuous_task():
    env = "Pendulum-v1"
    tiny = ppo.default_config(env, warm_start=True, num_envs=4, num_steps=16,
                              num_updates=2, num_minibatches=2)
    cfg = config.StaticConfig(env_name=env, ppo=tiny, rollout_envs=4, rollout_steps=20)
    m = irl.make_irl(cfg, ACTION_COST)
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(200, 3)).astype(np.float32)
    base = widths.init_rbf(obs, 2, "cluster", seed=0)
    p = with_action_cost(base, -2.0, 2.0)
    state = m.init(jax.random.key(0), p, config.make_hparams(lr=1.0))
    # an expert that barely acts; PPO's Gaussian starts with std 1, so after a short
    # training the weight is about E_E[(a/2)^2] - E_pi[(a/2)^2] ~ 0 - 0.25
    expert = irl.Expert(jnp.asarray(obs), jnp.float32(1.0),
                        jnp.asarray(0.01 * rng.normal(size=(200, 1)), jnp.float32))
    new, metrics = jax.jit(m.step)(state, expert)
    assert new.reward_params.weights.shape == (1,)
    assert -0.4 < float(new.reward_params.weights[0]) < -0.1
    np.testing.assert_allclose(metrics["action_weight"], new.reward_params.weights[0])


def test_a_saved_action_cost_reward_loads_and_needs_the_actions(states, tmp_path):
    p = _params(states)
    checkpoint.save_reward(tmp_path, p)
    fn = checkpoint.load_reward(tmp_path)
    s, a = states[:5], np.full((5, 2), 0.7, np.float32)
    np.testing.assert_allclose(fn(s, a), reward(p, inputs(s, a)), rtol=1e-6)
    with pytest.raises(ValueError, match="states and actions"):
        fn(s)
    # a reward of states ignores actions
    (tmp_path / "b").mkdir()
    checkpoint.save_reward(tmp_path / "b", p.base)
    np.testing.assert_allclose(checkpoint.load_reward(tmp_path / "b")(s, a),
                               reward(p.base, s), rtol=1e-6)


def test_every_control_keeps_the_learned_action_cost_and_bias(states):
    p = _params(states)
    p = p._replace(base=p.base._replace(bias=jnp.float32(0.7),
                                        weights=jnp.asarray([0.5, -1.0, 2.0])))
    controls = scoring.control_rewards(p, jax.random.key(0), flip=True)
    assert list(controls) == ["bias_control", "flipped_bias_control", "random_control"]
    base = scoring.control_rewards(p.base, jax.random.key(0), flip=True)
    s, a = states[:6], np.full((6, 2), 1.5, np.float32)
    for name, c in controls.items():
        assert isinstance(c, ActionCostParams)
        np.testing.assert_array_equal(c.weights, p.weights)  # the learned cost, -2
        np.testing.assert_array_equal(c.base.weights, base[name].weights)
        # the control's reward is its state reward plus the learned reward's cost
        np.testing.assert_allclose(reward(c, inputs(s, a)) - reward(c.base, s),
                                   reward(p, inputs(s, a)) - reward(p.base, s),
                                   rtol=1e-6)
    # the bias control: state weights 0, the learned bias; its twin negates the bias
    np.testing.assert_array_equal(controls["bias_control"].base.weights, 0.0)
    np.testing.assert_allclose(reward(controls["bias_control"].base, s), 0.7)
    np.testing.assert_allclose(reward(controls["flipped_bias_control"].base, s), -0.7)
    # the random control: the learned bias and the learned weights' norm, a new shape
    rand = controls["random_control"].base
    assert rand.bias == p.base.bias
    np.testing.assert_allclose(np.linalg.norm(rand.weights),
                               np.linalg.norm(p.base.weights), rtol=1e-5)


def test_the_outside_weight_is_a_state_weight_of_the_controls(states):
    # A learned outside weight is 0 in the constant controls and drawn with the state
    # weights in the random one (the norm over both); without one the controls are
    # what they were (the random weights the same draw).
    p = _params(states).base._replace(bias=jnp.float32(0.7),
                                       weights=jnp.asarray([0.5, -1.0, 2.0]))
    q = p._replace(outside=jnp.float32(-1.5))
    c, d = (scoring.control_rewards(x, jax.random.key(0), flip=True) for x in (p, q))
    for name in ("bias_control", "flipped_bias_control"):
        assert float(d[name].outside) == 0.0
        np.testing.assert_allclose(reward(d[name], states), reward(c[name], states))
    rand, rand0 = d["random_control"], c["random_control"]
    assert float(rand0.outside) == 0.0 and float(rand.outside) != 0.0
    np.testing.assert_allclose(np.hypot(np.linalg.norm(rand.weights), rand.outside),
                               np.hypot(np.linalg.norm(p.weights), -1.5), rtol=1e-5)
    assert rand.bias == q.bias
    # the same direction among the state weights as without an outside weight
    np.testing.assert_allclose(rand.weights / np.linalg.norm(rand.weights),
                               rand0.weights / np.linalg.norm(rand0.weights), rtol=1e-5)


def test_no_negated_twin_without_termination_or_without_a_bias(states):
    p = _params(states).base
    assert list(scoring.control_rewards(p, jax.random.key(0), flip=True)) == [
        "bias_control", "random_control"]  # bias 0: the twin would be the same
    p = p._replace(bias=jnp.float32(0.7))
    assert list(scoring.control_rewards(p, jax.random.key(0), flip=False)) == [
        "bias_control", "random_control"]


def test_action_cost_on_discrete_actions_is_a_one_line_error(demo_file, tmp_path,
                                                           capsys):
    from jaxirl import train

    out = tmp_path / "run"
    assert train.main(["--env", "CartPole-v1", "--demos", demo_file, "--action-cost",
                       "--epochs", "1", "--out", str(out)]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [(
        "error: --action-cost needs continuous actions; CartPole-v1's "
        "demonstrations have discrete ones")]
    assert not out.exists()
