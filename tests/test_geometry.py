"""Tests of jaxirl.geometry: the reward's units inferred from the data."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.stats import ks_2samp

import envs
from jaxirl import geometry
from jaxirl.errors import UserError
from jaxirl.features import fit_standardiser
from jaxirl.geometry import (
    DROPPED_STD,
    GEOMETRIES,
    RELEVANCE_FLOOR,
    as_drawn,
    contrasted,
    expert_standardiser,
    unused,
    ks_statistics,
    relevance,
    relevance_standardiser,
    uncontrolled,
)
from jaxirl.run_config import RunConfig


def test_ks_statistics_is_scipys() -> None:
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(300, 3)), rng.normal(0.3, 1.5, size=(200, 3))
    a[:50, 2] = 0.0  # ties
    want = [ks_2samp(a[:, j], b[:, j]).statistic for j in range(3)]
    np.testing.assert_allclose(ks_statistics(a, b), want, rtol=1e-12)


def _expert(rng, n_episodes, steps, relevant, d) -> np.ndarray:
    """An expert's episodes: from uniform starts in [-1, 1]^d the ``relevant``
    coordinates go to 0.5 and stay; the other ``d - relevant`` keep their start values
    for the episode (distractors)."""
    out = []
    for _ in range(n_episodes):
        start = rng.uniform(-1, 1, d)
        x = np.tile(start, (steps, 1))
        gap = 0.5 - start[:relevant]
        t = np.arange(steps)[:, None]
        x[:, :relevant] = start[:relevant] + np.clip(0.1 * t, 0, np.abs(gap)) * np.sign(gap)
        out.append(x)
    return np.concatenate(out)


def test_relevance_finds_two_relevant_coordinates_of_twelve() -> None:
    """A reward that depends on 2 of 12 coordinates, distractors fixed within an
    episode (20 distinct values each, so the KS statistic is noisy there): relevance
    picks the 2 and all but drops the 10; the units stretch the 10 accordingly."""
    rng = np.random.default_rng(1)
    expert = _expert(rng, 20, 50, 2, 12)
    start = rng.uniform(-1, 1, (1024, 12))
    rho = relevance(expert, start)
    assert rho[:2].min() > 0.8
    assert rho[2:].max() < 0.2
    std = relevance_standardiser(expert, start).std
    assert std[2:].min() > 4 * std[:2].max()


def test_every_coordinate_relevant_gives_even_units() -> None:
    rng = np.random.default_rng(2)
    rho = relevance(_expert(rng, 20, 50, 8, 8), rng.uniform(-1, 1, (1024, 8)))
    assert rho.min() > 0.5  # within the statistic's noise of one another


def test_a_steady_expert_gives_no_needle() -> None:
    """Units are never narrower than the start states' spread, however steady the
    expert: a fresh learner sees a slope, not a spike."""
    rng = np.random.default_rng(3)
    expert = rng.normal(0.0, [0.005, 1.0], size=(2000, 2))
    start = rng.normal(0.0, [0.03, 0.01], size=(1024, 2))
    std = relevance_standardiser(expert, start).std
    assert std[0] >= start[:, 0].std() and std[1] >= expert[:, 1].std() * (1 - 1e-12)


def test_constant_coordinates_are_dropped_and_nothing_relevant_is_even() -> None:
    rng = np.random.default_rng(4)
    expert = np.c_[rng.normal(size=(500, 2)), np.full(500, 3.0)]
    start = np.c_[rng.normal(size=(400, 2)), np.full(400, 3.0)]
    s = relevance_standardiser(expert, start)
    assert s.std[2] == DROPPED_STD
    assert np.all(np.isfinite(s.std)) and np.all(s.std[:2] > 0)
    # expert and start alike: no coordinate stands out
    np.testing.assert_allclose(relevance(expert[:, :2], expert[:, :2]), 1.0)
    assert RELEVANCE_FLOOR > 0


def test_bad_start_states_are_a_user_error() -> None:
    with pytest.raises(UserError, match="start states"):
        relevance_standardiser(np.zeros((10, 3)), np.zeros((10, 2)))
    with pytest.raises(UserError, match="start states"):
        relevance_standardiser(np.zeros((10, 2)), np.full((10, 2), np.nan))


def test_the_expert_geometry_is_the_scale_floor() -> None:
    """``expert`` with a floor is ``floored_standardiser`` on the start states' spread;
    without one, None (the expert's own)."""
    rng = np.random.default_rng(5)
    obs = rng.normal(0, 0.001, size=(300, 4))
    cfg = RunConfig(env="seals/CartPole-v0").resolved()
    std = GEOMETRIES["expert"].units(cfg, obs).std
    np.testing.assert_allclose(std, np.maximum(obs.std(0), envs.start_obs_std(cfg.env)))
    off = RunConfig(env="Pendulum-v1", scale_floor=0.0).resolved()
    assert GEOMETRIES["expert"].units(off, obs[:, :3]) is None
    rel = GEOMETRIES["relevance"].units(cfg, obs).std
    assert np.all(rel >= envs.start_obs_std(cfg.env))


def test_the_floor_scales_coordinates_left_as_drawn_along() -> None:
    """An expert that moves 2 of 12 coordinates to a goal (std 2.4 times narrower than
    the start's) and leaves 10 as drawn: the 10 are not floored (they would shrink
    against the 2 by that factor, and the kernels would resolve distractors the
    reward ignores) but scaled by the same factor, so the proportions stay the
    expert's own."""
    rng = np.random.default_rng(1)
    expert = _expert(rng, 20, 50, 2, 12)
    start = rng.uniform(-1, 1, (1024, 12))
    assert not as_drawn(expert, start)[:2].any() and as_drawn(expert, start)[2:].all()
    own = expert.std(0)
    std = expert_standardiser(expert, start).std
    np.testing.assert_allclose(std[:2], start.std(0)[:2])  # floored
    factor = np.median(std[:2] / own[:2])
    assert factor > 2
    np.testing.assert_allclose(std[2:], own[2:] * factor)  # scaled along
    # without the rule the distractors' units would be narrower than the goal's
    floored = np.maximum(own, start.std(0))
    assert (floored[2:] / floored[:2].mean()).max() < (std[2:] / std[:2].mean()).min()


def test_as_drawn_counts_a_coordinate_fixed_within_an_episode_once_an_episode() -> None:
    """The KS test's sample is a coordinate's runs: 20 episodes of a distractor are 20
    draws (their statistic against the start, about 0.2, is noise), while a coordinate
    that moves every step and is as narrow as a steady expert's is told apart, and so is
    a distractor whose values are not the start's."""
    rng = np.random.default_rng(3)
    start = rng.uniform(-1, 1, (1024, 40))
    fixed = np.repeat(rng.uniform(-1, 1, (20, 40)), 50, axis=0)
    assert as_drawn(fixed, start).all()
    assert not as_drawn(rng.uniform(-0.5, 0.5, (1000, 40)), start).any()
    assert not as_drawn(np.repeat(rng.uniform(0, 1, (20, 40)), 50, axis=0), start).any()
    moving = rng.uniform(-1, 1, (1000, 40))  # drawn afresh every step: as drawn too
    assert as_drawn(moving, start).mean() > 0.95


def _controlled_gains(name: str, fit) -> tuple[np.ndarray, np.ndarray]:
    """How much ``fit``'s basis scales the displacement of each physical coordinate of
    the drawn task ``name`` in the reward's units: ``(controlled [c], distractors
    [u])``."""
    from envs.random_tasks import draw

    task = draw(int(name.split("/")[1]))
    move = task.rotation / np.asarray(fit.std)[:, None]  # physical j -> z, column j
    gain = (np.linalg.norm(move.T @ np.asarray(fit.basis), axis=1)
            / np.linalg.norm(move.T, axis=1))
    c = task.physical - task.distractors
    return gain[:c], gain[c:]


def _expert_states(name: str, episodes: int = 40) -> np.ndarray:
    """The scripted demonstrator's states of ``name``, ``episodes`` whole episodes in
    their order."""
    from envs.random_tasks import draw

    spec, task = envs.get_spec(name), draw(int(name.split("/")[1]))
    env, policy = spec.make(), spec.scripted_policy
    step = jax.jit(jax.vmap(env.step))
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.key(3), episodes))
    out = []
    for _ in range(task.horizon):
        out.append(np.asarray(state.obs))
        state = step(state, jnp.asarray(policy(np.asarray(state.obs))))
    return np.stack(out, 1).reshape(-1, spec.observation_size)  # episode by episode


@pytest.mark.parametrize("name", ["random/149", "random/12"])
def test_what_no_action_moves_is_found_and_shrunk(name: str) -> None:
    """random/149 (one controlled double integrator, five moving distractors, all of it
    seen through a random rotation) and random/12 (three controlled pendulums, six
    distractors, unrotated): the functionals no action changes are exactly the
    distractors' (they annihilate every controlled coordinate's displacement), and the
    contrasted units shrink every distractor to a fifth of its length or less while
    leaving every controlled coordinate as it was."""
    from envs.random_tasks import draw

    spec, task = envs.get_spec(name), draw(int(name.split("/")[1]))
    diff = geometry._differences(spec)
    w = uncontrolled(diff)
    assert w.shape[1] == task.distractors
    ctrl = task.rotation[:, : task.physical - task.distractors]
    np.testing.assert_allclose(w.T @ ctrl, 0.0, atol=1e-4)
    start = envs.start_obs(spec, 16384, seed=1)
    fit = fit_standardiser(start)
    out = contrasted(fit, diff, start, _expert_states(name), task.horizon)
    kept, shrunk = _controlled_gains(name, out)
    np.testing.assert_allclose(kept, 1.0, atol=1e-6)
    assert shrunk.max() <= 0.2


def test_every_direction_moved_leaves_the_expert_units_as_they_were() -> None:
    """CartPole-v1: every coordinate moves with the action, so the contrasted units are
    the expert geometry's own (no basis; the same files as without the rule), and
    ``--no-contrast`` gives them too on a task with distractors."""
    rng = np.random.default_rng(0)
    cfg = RunConfig(env="CartPole-v1").resolved()
    obs = envs.start_obs(cfg.spec)[:300] + rng.normal(0, 0.01, (300, 4))
    assert GEOMETRIES["expert"].units(cfg, obs).basis is None
    on = RunConfig(env="random/149", demonstrator="scripted").resolved()
    off = dataclasses.replace(on, contrast=False)
    x = _expert_states("random/149")
    assert GEOMETRIES["expert"].units(on, x).basis is not None
    assert GEOMETRIES["expert"].units(off, x).basis is None


def test_uncontrolled_needs_exact_zeros() -> None:
    """A direction an action moves by little is still moved, whatever the units: only
    singular values under ``CONTROL_TOL`` of the largest count as none."""
    rng = np.random.default_rng(2)
    diff = rng.normal(size=(200, 3)) * np.array([1.0, 1e-3, 0.0])
    w = uncontrolled(diff)
    assert w.shape == (3, 1)
    np.testing.assert_allclose(np.abs(w[:, 0]), [0.0, 0.0, 1.0], atol=1e-9)
    assert uncontrolled(diff * np.array([1e6, 1e-6, 1.0])).shape == (3, 1)  # units
    assert uncontrolled(np.zeros((0, 3))).shape == (3, 0)
    assert uncontrolled(np.zeros((5, 3))).shape == (3, 3)


def _goal_states(rng, episodes: int, steps: int, n: int, distractors: int):
    """A point going to a target drawn at reset at speed 0.1, then holding it, beside
    ``distractors`` coordinates drawn at reset and left alone: observations ``[p, g,
    x]`` in the order of their episodes, and the start states."""
    out = []
    for _ in range(episodes):
        p, g = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
        x = rng.uniform(-1, 1, distractors)
        for _ in range(steps):
            out.append(np.concatenate([p, g, x]))
            step = g - p
            p = p + step * min(1.0, 0.1 / max(np.linalg.norm(step), 1e-9))
    start = rng.uniform(-1, 1, (16384, 2 * n + distractors))
    return np.asarray(out), start


def test_a_target_the_expert_goes_to_is_read_and_a_distractor_is_not() -> None:
    """Neither the target ``g`` nor the distractors move with the action; the expert's
    point follows ``g``, so the rule keeps ``g`` (the reward must see ``p - g``) and
    sets aside only the distractors: the functionals it returns read the distractors
    and next to nothing of ``g``. Without distractors it returns none; with the states
    of 20 episodes or fewer (too few to tell chance apart) none either."""
    rng = np.random.default_rng(0)
    n, u, steps = 3, 4, 50
    expert, start = _goal_states(rng, 60, steps, n, u)
    d = 2 * n + u
    w = np.eye(d)[:, n:]  # what no action moves: g and the distractors
    cov = np.cov(start.T, bias=True)
    kept = unused(w, cov, expert, steps)
    assert kept.shape[1] == u
    share = np.linalg.norm(kept[: 2 * n], axis=0) / np.linalg.norm(kept, axis=0)
    assert share.max() < 0.15  # next to nothing of p and g (60 draws of g: noise)
    assert np.linalg.matrix_rank(kept[2 * n:]) == u
    goal_only, start_g = _goal_states(rng, 60, steps, n, 0)
    assert unused(np.eye(2 * n)[:, n:], np.cov(start_g.T, bias=True), goal_only,
                  steps).shape[1] == 0
    assert unused(w, cov, expert[: 20 * steps], steps).shape[1] == 0  # 20 episodes
    assert unused(w, cov, expert[: 21 * steps], steps).shape[1] > 0
