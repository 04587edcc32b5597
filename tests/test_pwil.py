"""PWIL's reward (``--method pwil``): the greedy coupling against a numpy loop of the
paper's Algorithm 1, the episode resets, jit, vmap and the gradient in the state, and
a run through the command line."""

import json

import jax
import jax.numpy as jnp
import numpy as np

from jaxirl import train
from jaxirl.features import fit_standardiser, standardise
from jaxirl.methods import get_method, method_names
from jaxirl.methods.pwil import ALPHA, BETA, PWILParams, couple, full_mass, rewards
from jaxirl.pipeline import stack

RNG = np.random.default_rng(0)
EXPERT = RNG.normal(size=(40, 3)).astype(np.float32) * [1.0, 2.0, 0.5]


def _params(expert=EXPERT):
    std = fit_standardiser(expert)
    return PWILParams(standardise(std, jnp.asarray(expert)), std)


def _paper_rewards(atoms, agent, horizon, alpha=ALPHA, beta=BETA):
    """One episode's rewards by the paper's loop: each step's mass ``1/T`` goes to
    the nearest atom left, which is removed once its mass is used up."""
    atoms = [np.asarray(a, np.float64) for a in atoms]
    weights = [1.0 / len(atoms)] * len(atoms)
    sigma = beta * horizon / np.sqrt(len(atoms[0]))
    out = []
    for z in agent:
        mass, cost = 1.0 / horizon, 0.0
        while mass > 1e-12 and atoms:
            norms = [np.linalg.norm(a - z) for a in atoms]
            j = int(np.argmin(norms))
            if mass >= weights[j]:
                mass -= weights[j]
                cost += weights[j] * norms[j]
                del atoms[j], weights[j]
            else:
                cost += mass * norms[j]
                weights[j] -= mass
                mass = 0.0
        out.append(alpha * np.exp(-sigma * cost))
    return np.asarray(out)


def test_coupling_is_the_papers_greedy_loop():
    p = _params()
    for horizon, steps in ((25, 25), (100, 60), (7, 7)):  # atoms of 1/40 vs steps of 1/T
        agent = RNG.normal(size=(steps, 3)).astype(np.float32) * 1.5
        z = np.asarray(standardise(p.standardiser, jnp.asarray(agent)))
        want = _paper_rewards(np.asarray(p.atoms), z, horizon)
        got, left = rewards(p, jnp.asarray(agent)[:, None], jnp.zeros((steps, 1)),
                            full_mass(40)[None], horizon)
        np.testing.assert_allclose(np.asarray(got)[:, 0], want, rtol=2e-3, atol=1e-5)
        moved = min(steps / horizon, 1.0)  # what the episode has used of the atoms
        np.testing.assert_allclose(float(left.sum()), 1.0 - moved, atol=1e-5)


def test_the_experts_own_episode_earns_the_most():
    # Atoms = the episode's states, T = N: each step is coupled with itself, cost 0.
    p = _params()
    r, _ = rewards(p, jnp.asarray(EXPERT)[:, None], jnp.zeros((40, 1)),
                   full_mass(40)[None], 40)
    np.testing.assert_allclose(np.asarray(r), ALPHA, rtol=1e-5)
    shifted, _ = rewards(p, jnp.asarray(EXPERT + 0.5)[:, None], jnp.zeros((40, 1)),
                         full_mass(40)[None], 40)
    assert float(shifted.max()) < ALPHA * 0.99


def test_an_episode_end_restores_every_atom():
    p = _params()
    agent = jnp.asarray(RNG.normal(size=(20, 2, 3)), jnp.float32)
    ended = jnp.zeros((20, 2)).at[9, 0].set(1.0)  # env 0's episode ends after step 9
    r, _ = rewards(p, agent, ended, jnp.tile(full_mass(40)[None], (2, 1)), 10)
    again, _ = rewards(p, agent[10:, :1], jnp.zeros((10, 1)), full_mass(40)[None], 10)
    np.testing.assert_allclose(np.asarray(r[10:, 0]), np.asarray(again[:, 0]), rtol=1e-5)
    first = _paper_rewards(np.asarray(p.atoms),
                           np.asarray(standardise(p.standardiser, agent[:, 1])), 10)
    np.testing.assert_allclose(np.asarray(r[:, 1]), first, rtol=2e-3, atol=1e-5)


def test_jit_vmap_and_the_gradient_in_the_state():
    p, q = _params(), _params(EXPERT[::-1].copy() + 1.0)
    agent = jnp.asarray(RNG.normal(size=(12, 4, 3)), jnp.float32)
    args = (jnp.zeros((12, 4)), jnp.tile(full_mass(40)[None], (4, 1)))
    eager = rewards(p, agent, *args, 12)[0]
    fn = jax.jit(rewards, static_argnums=4)
    np.testing.assert_allclose(fn(p, agent, *args, 12)[0], eager, rtol=1e-5)
    both = jax.vmap(lambda prm: rewards(prm, agent, *args, 12)[0])(stack([p, q]))
    np.testing.assert_allclose(both[0], eager, rtol=1e-5)
    np.testing.assert_allclose(both[1], rewards(q, agent, *args, 12)[0], rtol=1e-5)
    # a first step's reward in its state, against central differences (away from ties)
    z0 = np.asarray(standardise(p.standardiser, agent[0, 0]))

    def first(z):
        return ALPHA * jnp.exp(-BETA * 12 / jnp.sqrt(3.0)
                               * couple(p.atoms, full_mass(40), z, 1.0 / 12)[0])

    grad = np.asarray(jax.grad(first)(jnp.asarray(z0)))
    eps = 1e-3
    fd = [(first(jnp.asarray(z0 + eps * e)) - first(jnp.asarray(z0 - eps * e))) / (2 * eps)
          for e in np.eye(3, dtype=np.float32)]
    np.testing.assert_allclose(grad, np.asarray(fd), rtol=3e-2, atol=1e-3)
    assert np.linalg.norm(grad) > 0


TINY = ["--epochs", "2", "--min-epochs", "1", "--ppo-updates", "2", "--eval-episodes",
        "2", "--quiet"]


def test_a_run_of_it(demo_file, tmp_path, capsys):
    assert "pwil" in method_names()
    assert get_method("pwil").scored_policy == "irl_policy"
    out = tmp_path / "pwil"
    assert train.main(["--env", "CartPole-v1", "--demos", demo_file, "--method", "pwil",
                       "--out", str(out), *TINY]) == 0
    row = json.load(open(out / "table_row.json"))
    assert row["method"] == "pwil" and row["scored_policy"] == "irl_policy"
    assert {"irl_policy", "random_policy"} <= set(row["returns"])
    rows = [json.loads(x) for x in open(out / "metrics.jsonl")]
    assert len(rows) == 2 and all(0 < r["reward_return"] <= ALPHA * 500 for r in rows)
    assert "PWIL" in capsys.readouterr().out
