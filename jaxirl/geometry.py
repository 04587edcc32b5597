"""The RBF reward's geometry: the per-coordinate units its kernels measure distance in.

Host-side (numpy). A geometry maps the expert's states, and the environment's start
states (where every fresh learner begins, ``envs.start_obs``), to the ``Standardiser``
that the centres, the widths and the features all use; the kernels are isotropic in its
units, so it decides which coordinates a kernel resolves.

``expert`` (the report's): the expert's own mean and std, each std raised to at least
``scale_floor`` (default 1) times the spread of the start states
(``jaxirl.widths.floored_standardiser``). A coordinate the expert leaves as the reset
drew it (``as_drawn``: a target, a distractor) is not floored but scaled along with the
floored ones, so that flooring the coordinates the expert controls does not shrink them
against those it ignores. As drawn means that the two-sample KS test at level
``AS_DRAWN_ALPHA`` does not tell the expert's states from the start states, the
expert's sample counted by its runs (stretches of consecutive equal values): a
coordinate fixed within an episode has one run an episode, so its sample is as many
draws as there are episodes, not steps.

What no action moves (``contrast``, on by default; ``--no-contrast``): from the same
states of random play, two copies of the environment take two random actions and then
the same ones (``action_differences``); the functionals of the observation on which
the copies never differ (``uncontrolled``: a moving distractor, a target drawn at
reset, a constant, through any rotation of the observation) are read by no policy;
those the expert does not follow either (``unused``: not a target it goes to) stretch
the reward's kernels to ``1 / RELEVANCE_FLOOR`` of their length (``contrasted``), and
every other direction is measured as before. Otherwise a kernel
on 20 distractors and 4 controlled coordinates varies more with the distractors than
with the goal, and a fresh learner finds no slope toward it. An environment whose
every direction an action moves gets the units above unchanged (no ``basis``: the
same reward, bit for bit).

``relevance``: units from the data alone, nothing to set per environment::

    s_j   = max(expert_std_j, start_std_j) / max(rho_j, RELEVANCE_FLOOR)
    rho_j = max(KS(expert_j, start_j) - KS(expert_j first half, second half), 0),
            divided by its largest value over j

The numerator is the scale floor at 1: however steady the demonstrator, a kernel is
never narrower than the spread a learner starts with, so a fresh learner finds a slope,
not a needle. ``KS`` is the two-sample Kolmogorov-Smirnov statistic: a coordinate is
relevant in so far as the expert's distribution over it differs from the start
distribution by more than the expert's first half of the demonstrations differs from
its second half (the statistic's own noise, large for a coordinate drawn at reset and
fixed within an episode: brax reacher's target). A coordinate the expert leaves as it
was drawn is measured in units ``1 / RELEVANCE_FLOOR`` times wider: kernels stretch
along it and the reward all but ignores it. A coordinate constant in every state is
dropped (``DROPPED_STD``). If no coordinate is relevant, every ``rho_j`` is 1.

The start states, not a random policy's: on a task whose state drifts without bound
once it fails (seals' CartPole) a random policy's spread is that drift, and units that
wide leave the pole's angle unresolved (CHANGELOG.md has the figures).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

import envs
from jaxirl.errors import UserError
from jaxirl.features import STD_FLOOR, Standardiser, fit_standardiser
from jaxirl.widths import floored_standardiser

RELEVANCE_FLOOR = 0.05
CONTRAST_ENVS = 32  # pairs of copies ``action_differences`` steps
CONTRAST_WARMUP = 50  # steps of random play before they part (at most half an episode)
CONTRAST_LOOKAHEAD = 16  # steps after (at least the observation's size plus one)
CONTROL_TOL = 1e-5  # rounding through a rotation: 5e-7; CartPole-v1's least moved: 6e-4
CONTRAST_RIDGE = 1e-6
CONTRAST_STARTS = 65536
READ_SHIFTS = 20  # the chance correlations ``unused`` compares with
DROPPED_STD = 1e6
AS_DRAWN_ALPHA = 1e-3


def ks_statistics(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``[d]`` two-sample Kolmogorov-Smirnov statistic of each column of ``a [n, d]``
    against ``b [m, d]``: the largest gap between their empirical CDFs, in [0, 1]."""
    out = np.empty(a.shape[1])
    for j in range(a.shape[1]):
        x, y = np.sort(a[:, j]), np.sort(b[:, j])
        grid = np.concatenate([x, y])
        cdf_x = np.searchsorted(x, grid, side="right") / len(x)
        cdf_y = np.searchsorted(y, grid, side="right") / len(y)
        out[j] = np.abs(cdf_x - cdf_y).max()
    return out


def as_drawn(expert: np.ndarray, start: np.ndarray,
             alpha: float = AS_DRAWN_ALPHA) -> np.ndarray:
    """``[d]`` bool: where the KS test at level ``alpha`` does not tell the expert's
    states ``[N, d]`` (in the order of their episodes) from the start states ``[M, d]``,
    with ``n`` the coordinate's runs (module docstring): its statistic is at most
    ``sqrt(-ln(alpha / 2) / 2) * sqrt(1 / n + 1 / M)``."""
    runs = 1 + np.count_nonzero(np.diff(expert, axis=0), axis=0)
    critical = np.sqrt(-np.log(alpha / 2) / 2) * np.sqrt(1 / runs + 1 / len(start))
    return ks_statistics(expert, start) <= critical


def relevance(expert: np.ndarray, start: np.ndarray) -> np.ndarray:
    """``[d]`` relevance ``rho_j`` in [0, 1] of each coordinate (module docstring)."""
    half = len(expert) // 2
    noise = ks_statistics(expert[:half], expert[half:])
    rho = np.maximum(ks_statistics(expert, start) - noise, 0.0)
    top = rho.max()
    return rho / top if top > 0 else np.ones_like(rho)


def relevance_standardiser(expert: np.ndarray, start: np.ndarray) -> Standardiser:
    """The ``relevance`` geometry's standardiser of expert states ``[N, d]`` (in the
    order of their episodes) and start states ``[M, d]``."""
    x = np.asarray(expert, np.float64)
    y = _checked_start(start, x.shape[1])
    fit = fit_standardiser(x)
    spread = np.maximum(x.std(0), y.std(0))
    std = spread / np.maximum(relevance(x, y), RELEVANCE_FLOOR)
    std = np.where(spread > STD_FLOOR, std, DROPPED_STD)
    return fit._replace(std=std)


def expert_units(cfg, expert_obs: np.ndarray,
                 episode: int | None = None) -> Standardiser | None:
    """The ``expert`` geometry: the expert's std, each at least ``cfg.scale_floor``
    times the spread of the environment's start states, except where the expert
    leaves a coordinate as drawn, and the directions no policy moves all but ignored
    (module docstring); None (the expert's own, fitted with the centres) for a floor
    of 0."""
    if not cfg.scale_floor:
        return None
    fit = expert_standardiser(expert_obs, _start_obs(cfg.spec), cfg.scale_floor)
    if not cfg.contrast:
        return fit
    diff, episode = _differences(cfg.spec), int(episode or cfg.expert_steps)
    if (uncontrolled(diff).shape[1] == 0  # every direction moves
            or _too_few_episodes(len(expert_obs), episode)):  # ``unused``: none
        return fit
    return contrasted(fit, diff, _contrast_starts(cfg.spec), expert_obs, episode)


def action_differences(spec, lookahead: int, envs_n: int = CONTRAST_ENVS,
                       seed: int = 0) -> np.ndarray:
    """``[M, d]``: how far apart the observations of two copies of the environment
    drift when, from the same state (``envs_n`` environments after up to half an
    episode of random play), one copy takes one random action and the other another,
    and both then take the same random actions for up to ``lookahead`` steps (while
    neither episode has ended). A coordinate no action moves is exactly equal in both
    copies: the environments are deterministic given their state."""
    rng = np.random.default_rng(seed)
    warm = max(1, min(int(spec.time_limit) // 2, CONTRAST_WARMUP))

    def acts(n):
        a = spec.random_actions(rng, n * envs_n)
        return a.reshape((n, envs_n) + a.shape[1:])

    env = envs.make_training_env(spec, envs_n)
    warm_a, first, common = acts(warm), acts(2), acts(lookahead)

    def play(state, a):
        return env.step(state, a), None

    def branch(state, a0):
        nxt = env.step(state, a0)

        def follow(carry, a):
            st, live = carry
            obs = st.info["final_obs"]
            live = live * (1.0 - st.done)
            return (env.step(st, a), live), (obs, live)

        return jax.lax.scan(follow, (nxt, jnp.ones_like(nxt.done)), common)[1]

    @jax.jit
    def run(key):
        state = jax.lax.scan(play, env.reset(key), warm_a)[0]
        (o1, l1), (o2, l2) = branch(state, first[0]), branch(state, first[1])
        return o1 - o2, l1 * l2

    diff, live = (np.asarray(x, np.float64) for x in run(jax.random.key(seed)))
    return diff[live > 0].reshape(-1, diff.shape[-1])


def uncontrolled(differences: np.ndarray, tol: float = CONTROL_TOL) -> np.ndarray:
    """``[d, u]`` the functionals ``x @ w`` of the observation that no action changes:
    the complement of the span of ``differences [M, d]`` (``action_differences``),
    each coordinate first scaled by its own largest difference (so that no unit makes
    a coordinate the actions move look still), its singular values under ``tol`` of
    the largest counted as none."""
    d = differences.shape[-1]
    scale = np.abs(differences).max(0) if len(differences) else np.zeros(d)
    if not scale.any():
        return np.eye(d)[:, :0] if len(differences) == 0 else np.eye(d)
    unit = np.where(scale > 0, scale, 1.0)
    _, sv, vt = np.linalg.svd(differences / unit, full_matrices=True)
    rank = int(np.sum(sv > tol * sv.max()))
    return vt[rank:].T / unit[:, None]


def _whitener(cov: np.ndarray) -> np.ndarray:
    """``[n, m]``: ``x @ it`` has identity covariance on ``cov``'s support."""
    vals, vecs = np.linalg.eigh(cov)
    keep = vals > 1e-9 * max(vals.max(initial=0.0), STD_FLOOR)
    return vecs[:, keep] / np.sqrt(vals[keep])


def _span(m: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """Orthonormal columns spanning the columns of ``m``."""
    q, sv, _ = np.linalg.svd(m, full_matrices=False)
    return q[:, sv > tol * max(sv.max(initial=0.0), STD_FLOOR)]


def _correlations(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Canonical correlations of ``a [n, p]`` and ``b [n, q]``, descending and padded
    with zeros to ``a``'s every canonical direction (columns, in ``a``'s coordinates,
    uncorrelated with each other over ``a``)."""
    a, b = a - a.mean(0), b - b.mean(0)
    wa, wb = _whitener(a.T @ a / len(a)), _whitener(b.T @ b / len(b))
    left, rho, _ = np.linalg.svd(wa.T @ (a.T @ b / len(a)) @ wb, full_matrices=True)
    return np.pad(rho, (0, left.shape[1] - len(rho))), wa @ left


def _too_few_episodes(n: int, episode: int) -> bool:
    """Whether ``n`` states of episodes of about ``episode`` steps are too few
    episodes (``READ_SHIFTS`` or fewer) to tell a followed target from chance."""
    return n // max(episode, 1) <= READ_SHIFTS


def unused(w: np.ndarray, start_cov: np.ndarray, expert_z: np.ndarray,
           episode: int) -> np.ndarray:
    """The functionals of ``w [d, u]`` (no action changes them) that the expert's
    behaviour does not read: ``w`` itself, or where it reads some of them (a target it
    goes to), the others, ``[d, u']``; none where the expert's states ``[N, d]`` (in
    the order of their episodes, about ``episode`` steps each) are ``READ_SHIFTS``
    episodes or fewer (brax's reacher's ten: ten targets correlate with anything by
    chance, so no test tells a target the expert follows from a distractor).

    In the directions the states span, the canonical correlations between what ``w``
    reads and what the actions move (the reads blind to where ``w``'s coordinates vary
    at reset, ``start_cov @ w``) over the expert's states: a direction is read where
    its correlation is above every correlation of the same reads paired with the
    actions' part of other episodes (the expert's states shifted by whole episodes,
    ``READ_SHIFTS`` of them): a point going to its target correlates with it
    in every coordinate (about 0.9), distractors the expert ignores only by chance
    and through time, which the shifted pairs share."""
    n = len(expert_z)
    if _too_few_episodes(n, episode):
        return w[:, :0]
    z = expert_z - expert_z.mean(0)
    vals, vecs = np.linalg.eigh(start_cov + z.T @ z / n)
    r = vecs[:, vals > 1e-9 * vals.max()]  # the states' support
    wr = _span(r.T @ w)
    c = np.linalg.svd(r.T @ start_cov @ r @ wr, full_matrices=True)[0][:, wr.shape[1]:]
    if c.shape[1] == 0:
        return w
    a, b = z @ r @ wr, z @ r @ c
    rho, directions = _correlations(a, b)
    chance = max(_correlations(np.roll(a, k * episode, axis=0), b)[0][0]
                 for k in range(1, READ_SHIFTS + 1))
    read = rho > chance
    if not read.any():
        return w
    # the rest: uncorrelated with those read over the (many, independent) start states
    cross = directions[:, read].T @ (wr.T @ r.T @ start_cov @ r @ wr)
    return r @ wr @ np.linalg.svd(cross, full_matrices=True)[2][int(read.sum()):].T


def contrasted(fit: Standardiser, differences: np.ndarray, states: np.ndarray,
               expert: np.ndarray, episode: int) -> Standardiser:
    """``fit`` with what no action moves, and the expert does not read, shrunk to
    ``RELEVANCE_FLOOR`` of its length.

    ``W`` (``uncontrolled``, less what the expert's states ``[N, d]``, episodes of
    about ``episode`` steps, read: ``unused``) reads the coordinates no action moves;
    they vary as the environment's start states ``[S, d]`` show, along ``U = S W``
    (``S`` their covariance in ``fit``'s units: where the reset draws what no action
    moves apart from the rest, that is where it moves, and nowhere else).
    ``basis = (I - (1 - floor) P)^T`` with ``P = U (W^T U)^-1 W^T`` the projection
    onto ``U`` along every direction an action moves, so the kernels stretch along
    ``U`` and measure the rest as before. ``fit`` itself where there is none.
    """
    mean, std = np.asarray(fit.mean, np.float64), np.asarray(fit.std, np.float64)
    w = uncontrolled(differences) * std[:, None]  # functionals of z = (x - mean) / std
    if w.shape[1] == 0:
        return fit
    z = (states - mean) / std
    z = z - z.mean(0)
    cov = z.T @ z / len(z)
    w = unused(w, cov, (np.asarray(expert, np.float64) - mean) / std, episode)
    if w.shape[1] == 0:
        return fit
    u = cov @ w
    inner = w.T @ u + CONTRAST_RIDGE * np.eye(w.shape[1])
    proj = u @ np.linalg.solve(inner, w.T)
    return fit._replace(basis=(np.eye(len(std)) - (1.0 - RELEVANCE_FLOOR) * proj).T)


def expert_standardiser(expert: np.ndarray, start: np.ndarray,
                        floor: float = 1.0) -> Standardiser:
    """The ``expert`` geometry's standardiser of expert states ``[N, d]`` (in the order
    of their episodes) and start states ``[M, d]``: ``floored_standardiser`` at
    ``floor`` times the start states' std, with a floor of 0 (scaled along with the
    others) where the expert leaves a coordinate as drawn."""
    x = np.asarray(expert, np.float64)
    y = _checked_start(start, x.shape[1])
    floor_std = np.where(as_drawn(x, y), 0.0, floor * y.std(axis=0))
    return floored_standardiser(x, floor_std)


def _checked_start(start: np.ndarray, d: int) -> np.ndarray:
    y = np.asarray(start, np.float64)
    if y.ndim != 2 or y.shape[1] != d or not np.all(np.isfinite(y)):
        raise UserError(f"start states must be finite, shape [M, {d}]; got {y.shape}")
    return y


def relevance_units(cfg, expert_obs: np.ndarray, episode: int | None = None
                    ) -> Standardiser:
    """The ``relevance`` geometry against the environment's start states (the 1024
    the scale floor reads, so reset once)."""
    return relevance_standardiser(expert_obs, _start_obs(cfg.spec))


@functools.lru_cache(maxsize=8)
def _start_obs(spec) -> np.ndarray:
    return envs.start_obs(spec)


@functools.lru_cache(maxsize=8)
def _contrast_starts(spec) -> np.ndarray:
    """``CONTRAST_STARTS`` start states: where the reset draws what no action moves
    apart from the rest (``contrasted``), with little sampling error between them."""
    keys = jax.random.split(jax.random.key(1), CONTRAST_STARTS)  # as envs.start_obs
    reset = jax.jit(jax.vmap(spec.make().reset))
    chunk = CONTRAST_STARTS // 8  # a brax environment's states, 8 times fewer at once
    return np.concatenate([np.asarray(reset(keys[i:i + chunk]).obs, np.float64)
                           for i in range(0, CONTRAST_STARTS, chunk)])


@functools.lru_cache(maxsize=8)
def _differences(spec) -> np.ndarray:
    lookahead = max(CONTRAST_LOOKAHEAD, spec.observation_size + 1)
    return action_differences(spec, min(lookahead, int(spec.time_limit)))


class Geometry(NamedTuple):
    """A geometry as a value.

    Attributes:
      units: ``(cfg, expert_obs [N, d], episode) -> Standardiser | None`` (None: the
        expert's own; ``episode``: the states' mean episode length, or None).
      bandit_in_units: whether the bandit's KMeans and silhouette run in these units
        (else in the expert's own, as the report's: its K then separates whatever
        spreads the expert's states, distractors included).
    """

    units: Callable[..., Standardiser | None]
    bandit_in_units: bool


GEOMETRIES: dict[str, Geometry] = {
    "expert": Geometry(expert_units, bandit_in_units=False),
    "relevance": Geometry(relevance_units, bandit_in_units=True),
}

