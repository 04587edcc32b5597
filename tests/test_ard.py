"""The RBF reward's learned metric (``jaxirl.families.rbf.with_ard``): the same reward
at first, gradients against finite differences, jit and vmap, the Linen module, saved
and loaded, and a fit that finds the one coordinate a reward depends on."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from jaxirl import checkpoint
from jaxirl.config import make_hparams
from jaxirl.families import RBF
from jaxirl.families.rbf import ARD_LOG_RANGE, has_ard, with_ard
from jaxirl.irl import make_optimizer, update_reward
from jaxirl.reward import RBFReward, reward
from jaxirl.widths import init_rbf
from tests.test_reward import _states, make_rbf


def _ard(seed: int = 0, covariance: bool = True):
    p = with_ard(make_rbf(seed, covariance=covariance))
    scales = np.random.default_rng(seed).uniform(-0.8, 0.8, size=p.log_scales.shape)
    return p._replace(log_scales=jnp.asarray(scales, p.centres.dtype))


def test_a_metric_of_scales_one_is_the_same_reward() -> None:
    p = make_rbf(3)
    assert not has_ard(p) and p.log_scales.shape == (0,)
    q = with_ard(p)
    assert has_ard(q) and q.log_scales.shape == (2,)
    s = _states(3, n=20)
    np.testing.assert_array_equal(jax.jit(reward)(q, s), jax.jit(reward)(p, s))


def test_a_scale_divides_its_coordinate() -> None:
    # Scaling coordinate 0 by 2 is measuring it in units twice as wide: the reward of
    # the metric's params at s is the plain reward at centres and states with that
    # coordinate halved (a standardiser with the std doubled).
    p = with_ard(make_rbf(4, covariance=False))
    p = p._replace(log_scales=jnp.asarray([np.log(2.0), 0.0], jnp.float32))
    mean, std = p.standardiser.mean, p.standardiser.std
    plain = make_rbf(4, covariance=False)._replace(
        standardiser=p.standardiser._replace(std=std * jnp.asarray([2.0, 1.0])),
        centres=p.centres * jnp.asarray([0.5, 1.0]))
    s = _states(4, n=10)
    np.testing.assert_allclose(reward(p, s), reward(plain, s), rtol=1e-5, atol=1e-6)
    assert mean.shape == (2,)


@pytest.mark.usefixtures("x64")
@pytest.mark.parametrize("covariance", [False, True], ids=["isotropic", "cov"])
@pytest.mark.parametrize("name", ["log_scales", "centres", "states"])
def test_gradients_match_finite_differences(name: str, covariance: bool) -> None:
    params = _ard(1, covariance)
    states = _states(1)
    assert params.log_scales.dtype == jnp.float64
    if name == "states":
        check_grads(jax.jit(lambda s: reward(params, s)), (states,), order=1, eps=1e-6)
        return
    f = jax.jit(lambda v: reward(params._replace(**{name: v}), states))
    check_grads(f, (getattr(params, name),), order=1, eps=1e-6)


def test_jit_vmap_and_a_stack_of_metrics() -> None:
    stack = [_ard(s) for s in range(3)]
    states = _states(2, n=7)
    eager = reward(stack[0], states)
    np.testing.assert_allclose(jax.jit(reward)(stack[0], states), eager, rtol=1e-6)
    stacked = jax.tree.map(lambda *xs: jnp.stack(xs), *stack)
    vp = jax.jit(jax.vmap(reward, in_axes=(0, None)))(stacked, states)
    np.testing.assert_allclose(
        vp, jnp.stack([reward(p, states) for p in stack]), rtol=1e-5, atol=1e-6)


def test_the_linen_module_trains_the_metric() -> None:
    params = _ard(5)
    states = _states(5)
    module, variables = RBFReward.from_params(params)
    assert module.ard and variables["params"]["log_scales"].shape == (2,)
    np.testing.assert_allclose(module.apply(variables, states), reward(params, states),
                               rtol=1e-6)
    mod = RBFReward(k_max=3, dim=2, init_params=params)
    back = RBFReward.to_params(mod.init({}, states))
    np.testing.assert_allclose(back.log_scales, params.log_scales)
    grads = jax.grad(lambda v: module.apply(v, states).sum())(variables)
    assert np.any(np.asarray(grads["params"]["log_scales"]) != 0)
    plain, plain_vars = RBFReward.from_params(make_rbf(5))  # no metric, no key
    assert not plain.ard and "log_scales" not in plain_vars["params"]


def test_saved_and_loaded_with_its_metric(tmp_path) -> None:
    p = _ard(6)
    checkpoint.save_reward(tmp_path, p)
    back = checkpoint.load_reward_params(tmp_path)
    np.testing.assert_allclose(back.log_scales, p.log_scales)
    s = _states(6)
    np.testing.assert_allclose(reward(back, s), reward(p, s), rtol=1e-6)
    assert checkpoint.to_bytes(back) == checkpoint.to_bytes(p)


def test_a_run_learns_and_saves_its_metric(demo_file, tmp_path) -> None:
    # --ard through the command: the saved reward carries the learned scales (its
    # meta says so).
    from jaxirl import train
    from tests.test_train import SMALL

    args = ["--env", "CartPole-v1", "--demos", demo_file, *SMALL, "--ard"]
    assert train.main([*args, "--out", str(tmp_path / "run")]) == 0
    meta = json.loads((tmp_path / "run" / checkpoint.REWARD_META).read_text())
    assert meta["ard"] == 1
    learned = checkpoint.load_reward_params(tmp_path / "run")
    assert learned.log_scales.shape == (4,) and np.any(learned.log_scales != 0)


def test_the_fit_finds_the_one_relevant_coordinate() -> None:
    # States (x, y, x - y): the expert keeps x - y near 0 (x and y spread over the
    # square), the policy does not. A reward of the relation x - y alone needs kernels
    # that ignore x and y: feature matching with the metric learned stretches the
    # scales of x and y far more than that of x - y, and then pays every state on the
    # relation (x = y) more than any state 0.1 off it; the same fit without the metric
    # pays some states off the relation more than some on it (between two centres).
    rng = np.random.default_rng(0)

    def states(n, spread):
        x, y = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
        y = np.where(spread > 0, y, x + 0.05 * rng.normal(size=n))
        return np.stack([x, y, x - y], -1).astype(np.float32)

    expert = jnp.asarray(states(400, 0))
    policy = jnp.asarray(states(400, 1))[:, None, :]  # [T, B=1, d]
    weights = jnp.ones(policy.shape[:2])
    init = init_rbf(np.asarray(expert), 6, "cluster", seed=0)
    hp = make_hparams(lr=0.5, width_lr=0.05, learn_widths=True)

    def fit(params, steps=150):
        opt = make_optimizer(RBF, params, hp).init(params)
        step = jax.jit(lambda p, o: update_reward(RBF, p, o, params, hp, expert,
                                                  policy, weights))
        for _ in range(steps):
            params, opt, _ = step(params, opt)
        return params

    t = np.linspace(-1, 1, 101, dtype=np.float32)
    on = np.stack([t, t, 0 * t], -1)
    off = np.stack([t, t - 0.1, 0 * t + 0.1], -1)

    def margin(p):  # the worst state on the relation less the best 0.1 off it
        return float(reward(p, on).min() - reward(p, off).max())

    learned = fit(with_ard(init))
    s = np.asarray(learned.log_scales)
    assert s[0] > s[2] + 1.5 and s[1] > s[2] + 1.5, s
    assert np.all(np.abs(s) <= ARD_LOG_RANGE + 1e-6)
    assert margin(learned) > 0 > margin(fit(init))
