"""Checks of one environment's action, shared by the ports (at trace time)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

_BATCH_HINT = "batch with VmapWrapper/envs.make(batch_size=...)."


def discrete_action(name: str, action: jax.Array, n: int) -> jax.Array:
    """``action`` as an array after checking it is a scalar integer (of ``n`` choices).

    Raises:
      ValueError: for a non-scalar action; TypeError: for a non-integer one.
    """
    action = jnp.asarray(action)
    if action.shape != ():
        raise ValueError(
            f"{name} expects a scalar integer action (shape ()), got shape "
            f"{action.shape}; {_BATCH_HINT}"
        )
    if not jnp.issubdtype(action.dtype, jnp.integer):
        choices = ", ".join(str(i) for i in range(n))
        raise TypeError(
            f"{name} expects an integer action in {{{choices}}}, got dtype "
            f"{action.dtype}."
        )
    return action


def continuous_action(name: str, action: jax.Array, what: str, size: int = 1
                      ) -> jax.Array:
    """``action`` as an array after checking it is a float of shape ``(size,)``.

    Raises:
      ValueError: for another shape; TypeError: for a non-float action.
    """
    action = jnp.asarray(action)
    if action.shape != (size,):
        raise ValueError(
            f"{name} expects an action of shape ({size},) ({what}), got shape "
            f"{action.shape}; {_BATCH_HINT}"
        )
    if not jnp.issubdtype(action.dtype, jnp.floating):
        raise TypeError(f"{name} expects a float action, got dtype {action.dtype}.")
    return action
