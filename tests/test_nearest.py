"""The nearest-expert-state reward (``--method nearest``): the distance it claims,
pure (jit, vmap, a gradient that finite differences agree with), and a method of the
harness end to end."""

import json

import jax
import jax.numpy as jnp
import numpy as np

import jaxirl
from jaxirl import train
from jaxirl.demos import expert_states, load_demos
from jaxirl.features import fit_standardiser
from jaxirl.methods import get_method, method_names
from jaxirl.methods.nearest import CHUNK, MAX_STATES, NEAREST, nearest_params
from jaxirl.pipeline import stack

RNG = np.random.default_rng(0)
EXPERT = RNG.normal(size=(300, 5)).astype(np.float32) * [1.0, 2.0, 0.5, 3.0, 1.0]


def _brute(expert, x):
    """minus the distance to the nearest expert state in the expert's own units,
    over sqrt(d), by a plain loop."""
    std = fit_standardiser(expert)
    mean, scale = np.asarray(std.mean), np.asarray(std.std)
    e, z = (expert - mean) / scale, (x - mean) / scale
    return np.array([-min(np.linalg.norm(row - ei) for ei in e) for row in z]) / np.sqrt(
        expert.shape[1])


def test_reward_is_minus_the_nearest_distance():
    p = nearest_params(EXPERT, seed=0)
    x = RNG.normal(size=(40, 5)).astype(np.float32) * 2
    np.testing.assert_allclose(np.asarray(jaxirl.reward(p, x)), _brute(EXPERT, x),
                               rtol=1e-4, atol=1e-4)
    on_expert = np.asarray(NEAREST.reward(p, jnp.asarray(EXPERT[:10])))
    np.testing.assert_allclose(on_expert, 0.0, atol=1e-3)  # an expert state: 0
    assert np.asarray(NEAREST.reward(p, jnp.asarray(x[:1]) + 100.0))[0] < -10.0
    assert NEAREST.reward(p, jnp.asarray(x[0])).shape == ()  # one state
    assert len(EXPERT) % CHUNK != 0  # the last chunk of expert states is padded


def test_expert_states_drawn_by_the_seed():
    many = RNG.normal(size=(MAX_STATES + 500, 3)).astype(np.float32)
    a, b, c = (nearest_params(many, s) for s in (0, 0, 1))
    assert a.states.shape == (MAX_STATES, 3)
    np.testing.assert_array_equal(a.states, b.states)
    assert not np.array_equal(a.states, c.states)
    # standardised by every state, not by the draw
    np.testing.assert_allclose(a.standardiser.mean, many.mean(0), atol=1e-5)


def test_jit_vmap_and_gradient():
    p = nearest_params(EXPERT, seed=0)
    x = jnp.asarray(RNG.normal(size=(8, 5)).astype(np.float32))
    eager = NEAREST.reward(p, x)
    np.testing.assert_allclose(jax.jit(NEAREST.reward)(p, x), eager, rtol=1e-5)
    q = nearest_params(EXPERT[::-1].copy() + 1.0, seed=0)
    both = jax.vmap(NEAREST.reward, (0, None))(stack([p, q]), x)
    np.testing.assert_allclose(both[0], eager, rtol=1e-5)
    np.testing.assert_allclose(both[1], NEAREST.reward(q, x), rtol=1e-5)
    # d/ds of one state's reward against central differences (float64 on the host)
    s0 = np.asarray(x[0], np.float64)
    grad = np.asarray(jax.grad(lambda s: NEAREST.reward(p, s))(x[0]))
    eps = 1e-3
    fd = [(_brute(EXPERT, (s0 + eps * e)[None])[0] - _brute(EXPERT, (s0 - eps * e)[None])[0])
          / (2 * eps) for e in np.eye(5)]
    np.testing.assert_allclose(grad, fd, rtol=2e-2, atol=2e-3)
    assert np.linalg.norm(grad) > 0


TINY = ["--epochs", "1", "--min-epochs", "1", "--fresh-epochs", "1", "--ppo-updates",
        "2", "--eval-episodes", "2", "--quiet"]


def test_a_run_of_it(demo_file, tmp_path, capsys):
    assert "nearest" in method_names() and get_method("nearest").features == "nearest"
    out = tmp_path / "nearest"
    assert train.main(["--env", "CartPole-v1", "--demos", demo_file, "--method",
                       "nearest", "--out", str(out), *TINY]) == 0
    row = json.load(open(out / "table_row.json"))
    assert row["method"] == "nearest" and row["scored_policy"] == "learned_reward_policy"
    assert {"learned_reward_policy", "irl_policy", "random_policy"} <= set(row["returns"])
    assert not any(k.endswith("_control") for k in row["returns"])  # nothing learned
    assert "nearest expert state" in capsys.readouterr().out
    saved = jaxirl.load_reward_params(out)  # the fixed reward, saved and reloaded
    demos = expert_states(load_demos(demo_file, env_name="CartPole-v1"))
    x = demos[:20] + 0.3
    np.testing.assert_allclose(np.asarray(jaxirl.reward(saved, x)),
                               np.asarray(NEAREST.reward(saved, jnp.asarray(x))))
    assert float(np.asarray(jaxirl.reward(saved, demos[:5])).min()) > -1e-2


def test_a_reward_with_a_basis_trains_saves_and_loads(tmp_path):
    # Units with a basis (the contrast's, on a task with moving distractors): the
    # step's optimiser takes the parameters, and the saved reward loads with its basis.
    from jaxirl import checkpoint
    from jaxirl.config import make_hparams
    from jaxirl.features import Standardiser
    from jaxirl.irl import frozen, make_optimizer

    std = fit_standardiser(EXPERT)
    basis = np.diag([1.0, 1.0, 0.05, 1.0, 1.0]).astype(np.float32)
    units = Standardiser(*(np.asarray(a, np.float32) for a in (std.mean, std.std, basis)))
    p = nearest_params(EXPERT, seed=0, standardiser=units)
    make_optimizer(NEAREST, p, frozen(make_hparams())).init(p)  # no structure error
    checkpoint.save_reward(tmp_path, p)
    saved = jaxirl.load_reward_params(tmp_path)
    np.testing.assert_array_equal(np.asarray(saved.standardiser.basis), basis)
    x = RNG.normal(size=(20, 5)).astype(np.float32)
    np.testing.assert_allclose(np.asarray(jaxirl.reward(saved, x)),
                               np.asarray(jaxirl.reward(p, x)), rtol=1e-6)
    # the distractor-like coordinate counts a twentieth
    y = x.copy()
    y[:, 2] += 1.0
    assert np.abs(np.asarray(jaxirl.reward(p, y)) - np.asarray(jaxirl.reward(p, x))
                  ).max() < 0.1
