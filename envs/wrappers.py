"""The one wrapper brax lacks: auto-reset to a *fresh* random state.

brax's ``AutoResetWrapper`` restarts a finished environment from the state that
environment was first reset to, so a batch of B environments only ever starts from B
states. For the short classic-control episodes IRL trains on (Pendulum: 16-64 envs,
thousands of episodes) that starves the policy of start states. ``RandomAutoResetWrapper``
keeps brax's interface and place in the stack (outermost, over ``VmapWrapper`` and
``EpisodeWrapper``) but draws a new start state from the base environment's ``reset``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.base import State, Wrapper


def _single_key(rng: jax.Array) -> jax.Array:
    """One key from a key or a batch of keys (typed or raw uint32)."""
    if jax.dtypes.issubdtype(rng.dtype, jax.dtypes.prng_key):
        return rng.reshape(-1)[0]
    return rng.reshape(-1, rng.shape[-1])[0]


class RandomAutoResetWrapper(Wrapper):
    """Resets done environments to a fresh random state of the base environment.

    Drawing start states costs more than stepping these environments (threefry on the
    CPU), so they are drawn only when needed: none when no env is done, a sixteenth of
    the batch when few are (each done env takes its own draw, in order), the whole batch
    otherwise. Under an outer ``vmap`` the three branches all run, as ``select``.

    ``state.info`` gains ``reset_key`` (the key for the next resets) and ``final_obs``
    (the observation the step reached before any reset, for bootstrapping the value of
    truncated episodes). The step counter of ``EpisodeWrapper`` is cleared as brax's
    ``AutoResetWrapper`` clears it.
    """

    def reset(self, rng: jax.Array) -> State:
        state = self.env.reset(rng)
        state.info["reset_key"] = jax.random.fold_in(_single_key(rng), 0x5EED)
        state.info["final_obs"] = state.obs
        return state

    def step(self, state: State, action: jax.Array) -> State:
        if "steps" in state.info:
            steps = jnp.where(state.done, 0.0, state.info["steps"])
            state.info.update(steps=steps)
        # Our entries are per batch, not per env: keep them out of VmapWrapper's map.
        info = dict(state.info)
        key, reset_key = jax.random.split(info.pop("reset_key"))
        info.pop("final_obs")
        state = state.replace(done=jnp.zeros_like(state.done), info=info)
        state = self.env.step(state, action)

        fresh_obs, fresh_ps = self._fresh(state, reset_key)

        def where_done(x, y):
            done = state.done.reshape(state.done.shape + (1,) * (x.ndim - state.done.ndim))
            return jnp.where(done, x, y)

        pipeline_state = jax.tree.map(where_done, fresh_ps, state.pipeline_state)
        obs = jax.tree.map(where_done, fresh_obs, state.obs)
        state.info["reset_key"] = key
        state.info["final_obs"] = state.obs
        return state.replace(pipeline_state=pipeline_state, obs=obs)

    def _fresh(self, state: State, key: jax.Array):
        """``(obs, pipeline_state)`` of fresh start states, valid where ``state.done``."""
        base_reset = self.env.unwrapped.reset
        done = state.done > 0
        zeros = jax.tree.map(jnp.zeros_like, (state.obs, state.pipeline_state))

        def draw(n):
            def f(key):
                s = jax.vmap(base_reset)(jax.random.split(key, n))
                return s.obs, s.pipeline_state

            return f

        def none(_):
            return zeros

        if not done.shape:  # a single environment

            def one(key):
                s = base_reset(key)
                return s.obs, s.pipeline_state

            return jax.lax.cond(done, one, none, key)
        batch = done.shape[0]
        few = max(1, batch // 16)

        def some(key):
            rank = jnp.clip(jnp.cumsum(done) - 1, 0, few - 1)  # the k-th done env
            return jax.tree.map(lambda a: a[rank], draw(few)(key))

        n_done = jnp.sum(done)
        branch = jnp.where(n_done == 0, 0, jnp.where(n_done <= few, 1, 2))
        return jax.lax.switch(branch, [none, some, draw(batch)], key)


class ClipActionWrapper(Wrapper):
    """Clips continuous actions to ``[low, high]`` before the environment sees them
    (gymnasium's ``ClipAction``). Innermost, so the episode and auto-reset wrappers
    above it are unchanged; discrete actions pass through."""

    def __init__(self, env, low: float, high: float):
        super().__init__(env)
        self.low, self.high = float(low), float(high)

    def step(self, state: State, action: jax.Array) -> State:
        return self.env.step(state, jnp.clip(action, self.low, self.high))
