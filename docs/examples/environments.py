"""Environments: brax-style ports, their specs and brax's training wrappers.

    python docs/examples/environments.py   # seconds on a CPU
"""

import jax
import jax.numpy as jnp

import envs

print(envs.env_names())  # the registered ports; brax/<name> and reach/d<d> on request

# The bare port: reset and step are pure (no time limit, no auto-reset, one env).
env = envs.make("Pendulum-v1")
state = env.reset(jax.random.key(0))  # a brax State: obs [3], reward, done, ...
state = jax.jit(env.step)(state, jnp.array([0.5]))
print("obs", state.obs, "reward", float(state.reward))

# brax's training wrappers: a time limit, 64 envs, auto-reset to a fresh random state.
batch = envs.make("Pendulum-v1", episode_length=200, batch_size=64, auto_reset=True)
state = batch.reset(jax.random.key(1))  # obs [64, 3]


def steps(state, key):  # one step of random torques in [-2, 2]
    action = jax.random.uniform(key, (64, 1), minval=-2.0, maxval=2.0)
    state = batch.step(state, action)
    return state, state.reward


state, rewards = jax.jit(lambda s, k: jax.lax.scan(steps, s, jax.random.split(k, 200)))(
    state, jax.random.key(2))
print("mean reward of 200 random steps x 64 envs:", float(rewards.mean()))

# Everything else the toolkit knows of an environment is its spec.
spec = envs.get_spec("seals/CartPole-v0")
print(spec.gym_id, spec.time_limit, spec.terminates, spec.observation_size)
print(envs.get_spec("reach/d8-r2").name, envs.get_spec("reach/d8-r2").time_limit)
