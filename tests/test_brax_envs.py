"""brax's own environments by name, and the action clip every training env has."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs import brax_suite
from jaxirl import ppo


def test_brax_names_resolve_lazily_with_a_backend():
    spec = envs.get_spec("brax/inverted_pendulum@positional")
    assert envs.get_spec("brax/inverted_pendulum@positional") is spec
    assert spec.gym_id is None and spec.time_limit == 1000
    env = spec.make()
    assert env.backend == "positional" and not envs.is_discrete(env)
    assert envs.get_spec("brax/inverted_pendulum").make().backend == "positional"
    assert envs.get_spec("brax/inverted_double_pendulum").make().backend == (
        brax_suite.DEFAULT_BACKEND
    )


@pytest.mark.parametrize("name, ends", [
    ("brax/reacher", False), ("brax/halfcheetah@positional", False),
    ("brax/inverted_pendulum", True), ("brax/hopper", True),
])
def test_brax_specs_say_whether_episodes_end(name, ends):
    # reacher's and halfcheetah's steps never set done (brax/envs/<name>.py); a spec
    # that said otherwise would treat them as having absorbing states and leave the
    # outside weight off.
    assert envs.get_spec(name).terminates is ends


def test_seals_brax_hopper_keeps_x_and_plays_out_a_fall():
    # seals' terms: the observation has brax's hopper's coordinates and the x position
    # in front (12 = 11 + 1); a hopper that falls is not ended, and is paid the healthy
    # reward no more (its reward is its forward reward less the action's cost).
    spec = envs.get_spec("seals-brax/hopper")
    assert not spec.terminates and spec.time_limit == 1000
    env, plain = spec.make(), envs.get_spec("brax/hopper@positional").make()
    assert env.backend == "positional" and env.observation_size == 12
    assert plain.observation_size == 11
    state = env.reset(jax.random.key(0))
    np.testing.assert_allclose(state.obs[1:], plain.reset(jax.random.key(0)).obs,
                               atol=1e-6)
    step = jax.jit(env.step)
    for _ in range(20):  # full torque backwards tips the torso past 0.2 rad in 8 steps
        state = step(state, -jnp.ones(env.action_size))
    assert float(state.done) == 0.0
    m = state.metrics
    assert float(m["reward_healthy"]) == 0.0
    np.testing.assert_allclose(float(state.reward),
                               float(m["reward_forward"] + m["reward_ctrl"]), atol=1e-6)
    np.testing.assert_allclose(float(state.obs[0]), float(m["x_position"]), atol=1e-6)


@pytest.mark.parametrize("name, match", [
    ("brax/nope", "brax has no environment 'nope'.*inverted_pendulum"),
    ("brax/Pendulum-v1", "brax has no environment"),  # our port, not brax's own
    ("brax/ant@warp", "unknown brax backend 'warp'"),
    ("seals-brax/ant", "seals-brax has no environment 'ant'.*hopper, walker2d"),
])
def test_bad_brax_names_say_what_exists(name, match):
    with pytest.raises(ValueError, match=match):
        envs.get_spec(name)


def test_training_envs_clip_continuous_actions_to_the_bounds():
    # MountainCarContinuous charges 0.1 a^2 for the *unclipped* action; the training
    # env clips first, so an action of 5 costs what an action of 1 does.
    env = envs.make_training_env("MountainCarContinuous-v0", 2)
    s = env.reset(jax.random.key(0))
    big = env.step(s, jnp.full((2, 1), 5.0))
    one = env.step(s, jnp.full((2, 1), 1.0))
    np.testing.assert_allclose(big.reward, one.reward, rtol=1e-6)
    np.testing.assert_allclose(big.obs, one.obs, rtol=1e-6)
    bare = envs.make("MountainCarContinuous-v0")
    s1 = bare.reset(jax.random.key(0))
    assert float(bare.step(s1, jnp.array([5.0])).reward) < float(
        bare.step(s1, jnp.array([1.0])).reward) - 2.0


def test_policies_act_within_the_bounds():
    cfg = ppo.default_config("Pendulum-v1", init_log_std=3.0)
    init, _ = ppo.make_ppo("Pendulum-v1", cfg)
    state = init(jax.random.key(0))
    policy = ppo.make_policy("Pendulum-v1", cfg, deterministic=False)
    a = policy(state, jnp.zeros((256, 3)), jax.random.key(1))
    assert float(jnp.abs(a).max()) == pytest.approx(2.0)  # Pendulum's +-2 torque
