"""PPO inside an epoch step trains on the reward carried in the state, not on the
initial one.

The bug this guards against (seen in a peer project): the reward's parameters reach
PPO through a closure made at init time instead of through the carry, so every policy
silently trains on the initial reward while the reward itself still updates. For rbf
feature matching, GAIL and AIRL, built as their methods build them (``Method.setup`` on
a tiny ``RunConfig``), an epoch from ``s1`` (one epoch in) is run twice: as is, and with
``s0``'s reward put back in the carry, all else (keys, policy, optimiser states) equal.
Stepping ``s1`` twice as is gives bit-identical states (the control), so any difference
between the two variants comes from the carried reward alone: a policy that reads the
carried reward must differ, a closure-captured one would not. The last tests build
such a closure-captured step and show that these checks catch it.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import numpy as np
import pytest

from jaxirl import adversarial, irl, methods, pipeline, ppo
from jaxirl.adversarial import step as adversarial_step
from jaxirl.run_config import RunConfig

ENV = "CartPole-v1"
METHODS = ("rbf", "gail", "airl")


# ------------------------------------------------------------------------- helpers
def _arrays(tree) -> list[np.ndarray]:
    """The leaves of ``tree`` as numpy arrays (typed PRNG keys as their data)."""
    def host(x):
        if jax.dtypes.issubdtype(getattr(x, "dtype", None), jax.dtypes.prng_key):
            x = jax.random.key_data(x)
        return np.asarray(x)

    return [host(x) for x in jax.tree.leaves(tree)]


def _identical(a, b) -> bool:
    """Same tree structure and every leaf equal, bit for bit."""
    if jax.tree.structure(a) != jax.tree.structure(b):
        return False
    return all(x.dtype == y.dtype and x.shape == y.shape
               and np.array_equal(x, y, equal_nan=True)
               for x, y in zip(_arrays(a), _arrays(b), strict=True))


def _differs(a, b) -> bool:
    """Same tree structure, some leaf different."""
    assert jax.tree.structure(a) == jax.tree.structure(b)
    return not _identical(a, b)


class Epochs(NamedTuple):
    """``s1 = step(s0)``, then three epochs from ``s1``: ``carried`` and ``again``
    (the same call twice), ``initial`` (``s1`` with ``s0``'s reward in the carry);
    each of the three a ``(state, metrics)``."""

    s0: Any
    s1: Any
    m1: dict
    carried: tuple
    again: tuple
    initial: tuple


def _epochs(step, s0, expert) -> Epochs:
    s1, m1 = step(s0, expert)
    swapped = s1._replace(reward_params=s0.reward_params)
    # only the reward differs between the two starting states
    assert _identical(swapped._replace(reward_params=None),
                      s1._replace(reward_params=None))
    return Epochs(s0, s1, m1, step(s1, expert), step(s1, expert), step(swapped, expert))


class Run(NamedTuple):
    machine: Any  # jaxirl.pipeline.Machine
    expert: Any
    epochs: Epochs


def _config(name: str, demo_file: str, out: str):
    """The method's tiny run: 2 PPO updates an epoch, 4 x 20 rollouts, K = 2."""
    return RunConfig(env=ENV, demos=demo_file, method=name, k=2, ppo_updates=2,
                     epochs=2, rollout_envs=4, expert_steps=20, controls=False,
                     baseline=False, out=out).resolved()


@pytest.fixture(scope="module")
def runs(demo_file, tmp_path_factory):
    """``runs(name) -> Run``: the method's real setup and its jitted step, made once."""
    cache: dict[str, Run] = {}

    def get(name: str) -> Run:
        if name not in cache:
            cfg = _config(name, demo_file, str(tmp_path_factory.mktemp(name)))
            data = pipeline.load_data(cfg, log=lambda *_: None)
            s = methods.get_method(name).setup(cfg, data)
            step = jax.jit(s.machine.irl.step)
            cache[name] = Run(s.machine, s.expert, _epochs(step, s.state, s.expert))
        return cache[name]

    return get


def _patch_make_ppo(monkeypatch, calls: list, fixed=None) -> None:
    """``ppo.make_ppo`` (as ``make_irl`` calls it) with a ``train`` that records the
    reward parameters it trains on and its per-update mean optimised reward
    (``metrics["reward"]``) in ``calls``; with ``fixed`` it trains on ``fixed``
    whatever it is given (the closure-captured reward bug)."""
    real = ppo.make_ppo

    def make_ppo(*args, **kwargs):
        init, train = real(*args, **kwargs)

        def recorded(ppo_state, reward_params):
            used = reward_params if fixed is None else fixed
            new, metrics = train(ppo_state, used)
            jax.debug.callback(
                lambda p, r: calls.append((jax.tree.map(np.asarray, p), np.asarray(r))),
                used, metrics["reward"])
            return new, metrics

        return init, recorded

    monkeypatch.setattr(ppo, "make_ppo", make_ppo)


def _recorded_epochs(run: Run, monkeypatch, fixed=None) -> tuple[Epochs, list]:
    """``_epochs`` of the rbf step rebuilt (uncached) around ``_patch_make_ppo``;
    the ``calls`` of the ``carried`` and ``initial`` epochs."""
    calls: list = []
    _patch_make_ppo(monkeypatch, calls, fixed)
    m = irl.make_irl(run.machine.static, run.machine.irl.family)
    step = jax.jit(m.step)

    def in_order(state, expert):  # each epoch's record before the next epoch runs
        out = jax.block_until_ready(step(state, expert))
        jax.effects_barrier()
        return out

    e = _epochs(in_order, run.epochs.s0, run.expert)
    assert len(calls) == 4  # s0 -> s1, carried, again, initial
    return e, [calls[1], calls[3]]


# --------------------------------------------------------------------------- tests
@pytest.mark.parametrize("name", METHODS)
def test_an_epoch_updates_the_carried_reward(name, runs):
    e = runs(name).epochs
    assert _differs(e.s1.reward_params, e.s0.reward_params)
    assert _identical(e.m1["reward_params"], e.s1.reward_params)
    assert _differs(e.carried[0].reward_params, e.s1.reward_params)
    assert all(np.isfinite(x).all() for x in _arrays((e.carried, e.initial)))


@pytest.mark.parametrize("name", METHODS)
def test_stepping_the_same_state_twice_is_bit_identical(name, runs):
    # the control: the same carry gives the same epoch, bit for bit, so whatever
    # differs between the two variants below is caused by the reward alone
    e = runs(name).epochs
    assert _identical(e.carried, e.again)


@pytest.mark.parametrize("name", METHODS)
def test_ppo_trains_on_the_carried_reward(name, runs):
    # the decisive check: same keys, policy and optimiser states, only the carried
    # reward differs; a policy trained on a closure-captured reward would not change
    e = runs(name).epochs
    (carried, _), (initial, _) = e.carried, e.initial
    assert _differs(carried.ppo_state.params, initial.ppo_state.params)
    assert _identical(carried.ppo_state.params, e.again[0].ppo_state.params)


@pytest.mark.parametrize("name", ["gail", "airl"])
def test_adversarial_metrics_show_the_optimised_reward_differs(name, runs):
    # the step's ``reward`` metric is the mean of PPO's (the reward it optimised)
    e = runs(name).epochs
    carried, initial = float(e.carried[1]["reward"]), float(e.initial[1]["reward"])
    assert np.isfinite(carried) and np.isfinite(initial)
    assert carried != initial
    assert carried == float(e.again[1]["reward"])


def test_rbf_ppo_is_given_the_carried_reward(runs, monkeypatch):
    # the IRL step does not forward PPO's metrics: record what its PPO is given
    run = runs("rbf")
    e, (carried, initial) = _recorded_epochs(run, monkeypatch)
    # the recording changes nothing: the same epochs as the unrecorded step's
    for x, y in zip(_arrays(e.carried[0].ppo_state.params),
                    _arrays(run.epochs.carried[0].ppo_state.params), strict=True):
        np.testing.assert_allclose(x, y, rtol=1e-5, atol=1e-6)
    assert _identical(carried[0], e.s1.reward_params)
    assert _identical(initial[0], e.s0.reward_params)
    assert carried[1].shape == (run.machine.static.ppo.num_updates,)
    assert not np.array_equal(carried[1], initial[1])  # the mean optimised reward


# ------------------------------------------- the checks catch a closure-captured reward
@pytest.mark.parametrize("name", METHODS)
def test_the_checks_catch_a_closure_captured_reward(name, runs, monkeypatch):
    """A step whose PPO trains on ``s0``'s reward whatever the carry holds (captured
    when the step is built) while the reward still updates: the reward-update check
    passes, the decisive one (and the optimised reward's) fails."""
    run = runs(name)
    p0 = run.epochs.s0.reward_params
    if name == "rbf":
        e, (carried, _) = _recorded_epochs(run, monkeypatch, fixed=p0)
        assert _identical(carried[0], p0)  # PPO was given s0's reward, not s1's
    else:
        real = adversarial_step._make_policy_reward

        def captured(*args):
            reward = real(*args)
            return lambda params, batch: reward(p0, batch)

        monkeypatch.setattr(adversarial_step, "_make_policy_reward", captured)
        m = adversarial.make_adversarial(run.machine.static, run.machine.irl.adv)
        e = _epochs(jax.jit(m.step), run.epochs.s0, run.expert)
        assert float(e.carried[1]["reward"]) == float(e.initial[1]["reward"])
    assert _differs(e.s1.reward_params, e.s0.reward_params)  # the reward still learns
    assert _identical(e.carried, e.again)
    # what test_ppo_trains_on_the_carried_reward asserts is false here
    assert _identical(e.carried[0].ppo_state.params, e.initial[0].ppo_state.params)
