"""Works around an XLA:CPU deadlock before JAX's CPU backend starts.

With jaxlib 0.10 on this 2-core CPU, some vmapped programs compile and then never
finish: every XLA worker parks on a futex. We saw it with 2-4 seeds of CartPole PPO,
where gdb put both pool threads inside jaxlib's batched QR kernel (flax's orthogonal
initialiser under vmap; ``jaxirl.ppo.orthogonal`` now avoids QR). Turning off XLA:CPU's
concurrency-optimised scheduler also removed the hang in every case we reproduced, so
it stays on as a guard for the other batched linear algebra a sweep runs (the
triangular solves of the RBF features); see
tests/test_envs.py::test_vmapped_ppo_does_not_hang. The
flag is appended to ``XLA_FLAGS`` unless the user set it; it only takes effect if the
backend has not started yet, so import ``envs`` or ``jaxirl`` before running JAX code.
"""

from __future__ import annotations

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


apply()
