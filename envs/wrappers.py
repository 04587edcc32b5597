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

        batch_shape = state.done.shape
        base_reset = self.env.unwrapped.reset
        if batch_shape:
            keys = jax.random.split(reset_key, batch_shape[0])
            fresh = jax.vmap(base_reset)(keys)
        else:
            fresh = base_reset(reset_key)

        def where_done(x, y):
            done = state.done.reshape(batch_shape + (1,) * (x.ndim - len(batch_shape)))
            return jnp.where(done, x, y)

        pipeline_state = jax.tree.map(
            where_done, fresh.pipeline_state, state.pipeline_state
        )
        obs = jax.tree.map(where_done, fresh.obs, state.obs)
        state.info["reset_key"] = key
        state.info["final_obs"] = state.obs
        return state.replace(pipeline_state=pipeline_state, obs=obs)
