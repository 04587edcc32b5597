"""The pipeline on every registered environment, and on a user's own Env object."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.base import Env, State

import envs
from envs.episodes import run_episodes
from jaxirl import config, demos, irl, ppo, widths
from jaxirl.families import RBF
from jaxirl.pipeline import run_epochs, stack


def _tiny_machine(env):
    tiny = ppo.default_config(env, warm_start=True, num_envs=4, num_steps=16,
                              num_updates=1, num_minibatches=2)
    cfg = config.StaticConfig(env_name=env, ppo=tiny, rollout_envs=4, rollout_steps=20)
    return irl.make_irl(cfg, RBF)


def _random_policy(spec, seed=0):
    rng = np.random.default_rng(seed)
    return lambda obs: spec.random_actions(rng, len(obs))


@pytest.mark.parametrize("name", envs.env_names() + ("brax/inverted_pendulum",))
def test_each_environment_runs_a_tiny_irl_epoch(name):
    # Demonstrations from the env's scripted controller (random play where it has
    # none), one jitted IRL epoch: a finite gap and weights that moved.
    spec = envs.get_spec(name)
    policy = spec.scripted_policy or _random_policy(spec)
    eps = run_episodes(name, policy, 3, seed=0, max_steps=30)
    d = demos.from_episodes(eps, {"environment": name, "seed": 0})
    demos.validate(d, "test", env_name=name)
    x = demos.expert_states(d).astype(np.float32)
    m = _tiny_machine(name)
    state = m.init(jax.random.key(0), widths.init_rbf(x, 2, "learned", seed=0),
                   config.make_hparams(lr=1.0, learn_widths=True))
    new, metrics = jax.jit(m.step)(state, jnp.asarray(x))
    assert np.isfinite(float(metrics["gap"])) and float(metrics["gap"]) > 0
    assert not np.allclose(new.reward_params.weights, 0.0)


class _Drift(Env):
    """A user's own env, never registered: ``x <- x + 0.1 a``, reward ``-|x|``."""

    discrete_actions = True

    def reset(self, rng):
        x = jax.random.uniform(rng, (1,), jnp.float32, -1.0, 1.0)
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=x, obs=x, reward=zero, done=zero)

    def step(self, state, action):
        x = state.pipeline_state + 0.1 * (jnp.asarray(action, jnp.float32) - 1.0)
        return state.replace(pipeline_state=x, obs=x, reward=-jnp.abs(x[0]))

    observation_size = 1
    action_size = 3
    backend = "jax"


def test_a_bare_env_object_runs_the_epoch_loop():
    # No spec, no registry entry: a minimal spec is made for the object (once), the
    # episodes run in JAX, and the epoch loop trains it.
    env = _Drift()
    spec = envs.get_spec(env)
    assert envs.get_spec(env) is spec and spec.time_limit == 1000 and spec.gym_id is None
    eps = run_episodes(env, lambda o: (1 - np.sign(o[:, 0])).astype(np.int32), 4,
                       max_steps=25)
    assert [len(a) for a in eps.actions] == [25] * 4
    assert all(r.sum() > -25 * 1.0 for r in eps.rewards)
    d = demos.from_episodes(eps, {"environment": spec.name, "seed": 0})
    x = demos.expert_states(d).astype(np.float32)
    m = _tiny_machine(env)
    s = m.init(jax.random.key(0), widths.init_rbf(x, 2, "cluster", seed=0),
               config.make_hparams(lr=1.0))
    final, metrics = run_epochs(m.step, stack([s]), x, 2)
    assert metrics["gap"].shape == (2, 1) and np.all(np.isfinite(metrics["gap"]))
    assert int(final.epoch[0]) == 2


def test_cached_demonstrations_are_keyed_by_what_made_them(tmp_path):
    # The same environment and seed with another expert PPO config (or demonstrator)
    # is another cache file; the same config is the same file.
    import dataclasses

    from envs.pendulum import SPEC
    from jaxirl import pipeline
    from jaxirl.run_config import RunConfig

    other = dataclasses.replace(SPEC, expert_ppo={**SPEC.expert_ppo, "num_updates": 7})
    path = lambda spec, **kw: pipeline.demos_path(  # noqa: E731
        RunConfig(env=spec, cache_dir=str(tmp_path), **kw).resolved())
    assert path(SPEC) == path(SPEC)
    assert path(SPEC) != path(other)
    assert path(SPEC) != path(SPEC, demonstrator="scripted")
    assert path(SPEC).startswith(str(tmp_path / "experts" / "Pendulum-v1-seed0-25x200-"))


def test_machine_init_is_one_program_with_the_eager_numbers():
    # Machine.init: the policy's init compiled once for every family on the same
    # environment and PPO settings, the rest in one program a family; every leaf bit
    # for bit the eager init's (jit == eager).
    from jaxirl import pipeline
    from jaxirl.families import POLY

    static = _tiny_machine("CartPole-v1").cfg
    x = np.random.default_rng(0).normal(size=(50, 4)).astype(np.float32)
    hp = config.make_hparams(lr=1.0, learn_widths=True)
    key = jax.random.key(3)
    for family, params in ((RBF, widths.init_rbf(x, 2, "learned", seed=0)),
                           (POLY, widths.init_poly(x))):
        step = irl.make_irl(static, family)
        fast = pipeline.irl_init(step)(key, params, hp)
        eager = step.init(key, params, hp)
        for a, b in zip(jax.tree.leaves(fast), jax.tree.leaves(eager), strict=True):
            if jnp.issubdtype(a.dtype, jax.dtypes.prng_key):
                a, b = jax.random.key_data(a), jax.random.key_data(b)
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert (pipeline.machine._policy_init(static.env_name, static.ppo)
            is pipeline.machine._policy_init(static.env_name, static.ppo))



def test_fresh_policies_train_the_fresh_budget(demo_file, tmp_path):
    # --fresh-epochs sets the most epochs a fresh policy trains on a fixed reward
    # (the task's by default); with --patience 0 it trains them all
    import dataclasses

    from jaxirl import pipeline
    from jaxirl.methods.rbf import RBF_METHOD
    from jaxirl.run_config import RunConfig

    cfg = RunConfig(env="CartPole-v1", demos=demo_file, k=2, epochs=2, fresh_epochs=2,
                    patience=0, ppo_updates=1, rollout_envs=2,
                    out=str(tmp_path)).resolved()
    assert cfg.fresh_budget == 2
    data = pipeline.load_data(cfg)
    s = RBF_METHOD.setup(cfg, data)
    reward = pipeline.stack([s.state.reward_params])
    for fresh, epochs in ((2, 2), (3, 3)):
        c = dataclasses.replace(cfg, fresh_epochs=fresh)
        assert c.fresh_budget == epochs
        final = pipeline.train_fresh(s.machine, c, reward, [0], data.expert)
        assert int(final.epoch[0]) == epochs
