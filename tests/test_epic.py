"""EPIC distance: invariant to shaping and scale, sensitive to real differences."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from jaxirl.epic import epic_distance, pearson

GAMMA = 0.9


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(0)
    n, m, d = 400, 300, 3
    obs = jnp.asarray(rng.normal(size=(n, d)), jnp.float32)
    next_obs = obs + 0.1 * jnp.asarray(rng.normal(size=(n, d)), jnp.float32)
    acts = jnp.asarray(rng.normal(size=(n, 1)), jnp.float32)
    cov_s = jnp.asarray(rng.normal(size=(m, d)), jnp.float32)
    cov_a = jnp.asarray(rng.normal(size=(m, 1)), jnp.float32)
    return obs, acts, next_obs, cov_s, cov_a


def base(s, a, s2):
    return -jnp.sum(s2**2, -1) + 0.3 * a[..., 0] * s[..., 0]


def potential(s):
    return 5.0 * (jnp.sin(s[..., 0]) + s[..., 1] ** 3)


def test_shaped_and_scaled_reward_is_equivalent(data):
    def shaped(s, a, s2):
        return 3.0 * base(s, a, s2) + 2.0 + GAMMA * potential(s2) - potential(s)

    d = epic_distance(base, shaped, *data, gamma=GAMMA)
    assert float(d) < 1e-3
    # Without canonicalisation the shaping is visible: plain Pearson distance is large.
    r_a, r_b = base(*data[:3]), shaped(*data[:3])
    assert float(jnp.sqrt((1 - pearson(r_a, r_b)) / 2)) > 0.1


def test_different_rewards_are_far_and_negation_is_maximal(data):
    def other(s, a, s2):
        return jnp.cos(3 * s2[..., 2])

    assert float(epic_distance(base, other, *data, gamma=GAMMA)) > 0.3
    neg = epic_distance(base, lambda s, a, s2: -base(s, a, s2), *data, gamma=GAMMA)
    np.testing.assert_allclose(float(neg), 1.0, atol=1e-4)


def test_constant_reward_gives_nan_and_jits(data):
    const = lambda s, a, s2: jnp.ones(s.shape[:-1])  # noqa: E731
    d = jax.jit(lambda *x: epic_distance(base, const, *x, gamma=GAMMA))(*data)
    assert np.isnan(float(d))


def test_pendulum_state_reward_close_to_true_reward():
    # The true Pendulum reward against its own state-only part (action cost dropped):
    # nearly equivalent, so EPIC is small.
    rng = np.random.default_rng(1)
    th = rng.uniform(-np.pi, np.pi, 500)
    thd = rng.uniform(-8, 8, 500)
    obs = jnp.asarray(np.stack([np.cos(th), np.sin(th), thd], -1), jnp.float32)
    spec = envs.get_spec("Pendulum-v1")
    acts = jnp.asarray(spec.random_actions(rng, 500))
    nxt = jnp.roll(obs, 1, 0)

    def state_only(s, a, s2):
        return spec.state_reward(s)

    true = spec.transition_reward

    d = epic_distance(true, state_only, obs, acts, nxt, obs, acts, gamma=0.99)
    assert float(d) < 0.01


def test_pearson_of_a_constant_is_nan_even_after_float_rounding():
    ones = jnp.ones(6561, jnp.float32)  # its float32 mean is not exactly 1
    y = jnp.linspace(0, 1, 6561)
    assert np.isnan(float(pearson(ones, y)))
    np.testing.assert_allclose(float(pearson(y, 2 * y + 1)), 1.0, atol=1e-6)


def test_epic_is_defined_on_seals_thanks_to_random_coverage(demo_file):
    """seals' true reward is 1 on every expert state; the random policy's falls give
    EPIC states where it is 0, so a reward that tells upright from fallen is close."""
    from jaxirl import widths
    from jaxirl.evaluation import random_transitions, reward_agreement
    from jaxirl.pipeline import load_data
    from jaxirl.run_config import RunConfig

    spec = envs.get_spec("seals/CartPole-v0")
    obs, _, nxt = random_transitions(spec, 8, 64, seed=0)
    r = np.asarray(spec.transition_reward(obs, None, nxt))
    assert 0.0 < r.mean() < 1.0  # both upright and fallen states
    data = load_data(RunConfig(env="CartPole-v1", demos=demo_file).resolved())
    x = data.expert_obs
    params = widths.init_rbf(x, 3, "cluster", seed=0)
    upright = params._replace(weights=jnp.ones(3))  # high near the expert's states
    agree = reward_agreement(spec, upright, x, data.transitions)
    assert agree["corr_expert"] is None  # constant true reward there
    anti = reward_agreement(
        spec, upright._replace(weights=-jnp.ones(3)), x, data.transitions
    )
    assert agree["epic"] is not None and anti["epic"] is not None
    assert agree["epic"] < 0.6 < anti["epic"]


def test_epic_has_a_scale_zero_for_the_shaped_true_reward_and_chance_for_random(
        demo_file):
    """The calibration rows every run reports: the true reward shaped by a random
    potential and scaled is at EPIC 0 (float32 rounding: below 1e-3), and random
    rewards of the learned reward's shape sit near an uncorrelated reward's
    sqrt(1/2) = 0.707 (their mean over 12 draws within 0.1 of it: each draw's rho
    is small but not 0)."""
    from jaxirl import scoring, widths
    from jaxirl.evaluation import reward_agreement, shaped_true_epic
    from jaxirl.pipeline import load_data
    from jaxirl.run_config import RunConfig

    # CartPole-v1's demonstrations, scored with seals' reward (upright or not)
    data = load_data(RunConfig(env="CartPole-v1", demos=demo_file).resolved(),
                     log=lambda _: None)
    spec = envs.get_spec("seals/CartPole-v0")
    for seed in (0, 1, 2):
        zero = shaped_true_epic(spec, data.transitions, seed=seed)
        assert zero["epic"] < 1e-3, zero
        assert zero["epic_ci"][0] <= zero["epic"] + 1e-6 and zero["epic_ci"][1] < 1e-3
    learned = widths.init_rbf(data.expert_obs, 4, "cluster", seed=0)
    learned = learned._replace(weights=jnp.asarray([1.0, -0.5, 0.3, 2.0]))
    ds = []
    for k in range(12):
        rand = scoring.control_rewards(learned, jax.random.key(k))["random_control"]
        agree = reward_agreement(spec, rand, data.expert_obs, data.transitions)
        lo, hi = agree["epic_ci"]
        assert lo <= agree["epic"] <= hi
        ds.append(agree["epic"])
    assert abs(np.mean(ds) - np.sqrt(0.5)) < 0.1, ds
