"""The toolkit's process-wide side effects, all of them, in this one module.

Importing ``envs`` (and so ``jaxirl``) runs this first, and it does two things:

1. **An XLA flag.** It appends ``--xla_cpu_enable_concurrency_optimized_scheduler=false``
   to ``XLA_FLAGS`` (unless the user set that flag), as a guard against an XLA:CPU
   deadlock described below. It only takes effect if JAX's backend has not started
   yet, so import ``envs`` or ``jaxirl`` before running JAX code (a warning says so
   otherwise).
2. **Quiet brax import.** ``brax.envs`` imports MuJoCo's MJX, which prints "Failed to
   import warp" to stdout when the optional warp backend is absent; the import is done
   here once with stdout redirected (``brax_envs``).

Nothing else in ``envs`` or ``jaxirl`` changes the process's state on import.

The deadlock:

With jaxlib 0.10 on this 2-core CPU, some vmapped programs compile and then never
finish: every XLA worker parks on a futex. We saw it with 2-4 seeds of CartPole PPO,
where gdb put both pool threads inside jaxlib's batched QR kernel (flax's orthogonal
initialiser under vmap; ``jaxirl.ppo.orthogonal`` now avoids QR). Turning off XLA:CPU's
concurrency-optimised scheduler also removed the hang in every case we reproduced, so
it stays on as a guard for the other batched linear algebra a sweep runs (the
triangular solves of the RBF features); see
tests/test_envs.py::test_vmapped_ppo_does_not_hang.
"""

from __future__ import annotations

import contextlib
import io
import os
import warnings

_NAME = "xla_cpu_enable_concurrency_optimized_scheduler"
FLAG = f"--{_NAME}=false"


def apply() -> None:
    flags = os.environ.get("XLA_FLAGS", "")
    if _NAME in flags:
        return
    os.environ["XLA_FLAGS"] = f"{flags} {FLAG}".strip()
    try:
        from jax._src import xla_bridge
    except ImportError:  # pragma: no cover
        return
    if xla_bridge.backends_are_initialized():
        warnings.warn(
            f"JAX's backend started before envs/jaxirl was imported, so {FLAG} (a "
            "workaround for an XLA:CPU hang) is not in effect; import jaxirl first or "
            "set XLA_FLAGS yourself.",
            stacklevel=3,
        )


def _import_brax_envs():
    """``brax.envs``, imported with its MJX message to stdout swallowed."""
    with contextlib.redirect_stdout(io.StringIO()):
        from brax import envs

    return envs


apply()
brax_envs = _import_brax_envs()
