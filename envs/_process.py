"""The toolkit's process-wide side effects, all of them, in this one module.

Importing ``envs`` (and so ``jaxirl``) runs this first, and it does three things:

1. **An XLA flag.** It appends ``--xla_cpu_enable_concurrency_optimized_scheduler=false``
   to ``XLA_FLAGS`` (unless the user set that flag), as a guard against an XLA:CPU
   deadlock described below. It only takes effect if JAX's backend has not started
   yet, so import ``envs`` or ``jaxirl`` before running JAX code (a warning says so
   otherwise).
2. **Quiet brax import.** ``brax.envs`` imports MuJoCo's MJX, which prints "Failed to
   import warp" to stdout when the optional warp backend is absent; the import is done
   here once with stdout redirected (``brax_envs``). If it fails, the error names the
   installed brax and MuJoCo versions (``envs.deps``); in a command
   (``python -m jaxirl.X``) that is one ``error:`` line and exit status 2.

3. **A persistent compilation cache.** XLA compilation is most of a short run on a
   small CPU, so compiled programs are kept on disk and reused by later processes:
   ``jax_compilation_cache_dir`` is set to ``<cache>/xla/<host key>`` (``<cache>`` is
   ``$JAXIRL_CACHE`` or ``~/.cache/jaxirl``, where experts are cached too; the host key
   names this machine and hashes its CPU model and flags, so a shared home directory
   never feeds one CPU's code to another), every program cached whatever its compile
   time. ``JAXIRL_COMPILE_CACHE=0`` turns it off (as does the commands'
   ``--no-compile-cache``); a cache directory the user set for JAX is left alone.

Nothing else in ``envs`` or ``jaxirl`` changes the process's state on import.

The deadlock:

With jaxlib 0.10 on a 2-core CPU, some vmapped programs compile and then never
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
import hashlib
import io
import os
import platform
import sys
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


def cache_root() -> str:
    """The toolkit's cache folder: ``$JAXIRL_CACHE`` or ``~/.cache/jaxirl``."""
    return os.environ.get("JAXIRL_CACHE") or os.path.join(
        os.path.expanduser("~"), ".cache", "jaxirl"
    )


def _host_key() -> str:
    """``<hostname>-<hash of hostname, architecture, CPU model and flags>``."""
    cpu = []
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith(("model name", "flags")) and line not in cpu:
                    cpu.append(line)
                if len(cpu) == 2:
                    break
    except OSError:  # not Linux: the hostname and architecture still separate hosts
        pass
    node = platform.node() or "host"
    digest = hashlib.sha256("|".join([node, platform.machine(), *cpu]).encode())
    return f"{node}-{digest.hexdigest()[:12]}"


def compile_cache_dir() -> str:
    """Where this host's compiled programs are kept."""
    return os.path.join(cache_root(), "xla", _host_key())


_OFF = ("0", "false", "no", "off")


def enable_compile_cache() -> str | None:
    """Turns JAX's persistent compilation cache on (see the module docstring); returns
    its folder, or None when ``JAXIRL_COMPILE_CACHE=0`` says not to."""
    if os.environ.get("JAXIRL_COMPILE_CACHE", "1").lower() in _OFF:
        return None
    import jax

    if jax.config.jax_compilation_cache_dir:  # the user's own choice
        return jax.config.jax_compilation_cache_dir
    path = compile_cache_dir()
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    return path


def disable_compile_cache() -> None:
    """Turns the persistent compilation cache off here (``--no-compile-cache``)."""
    import jax

    jax.config.update("jax_enable_compilation_cache", False)


def _running_a_command() -> bool:
    """Whether this process is one of the commands (``python -m jaxirl.X``)."""
    argv = getattr(sys, "orig_argv", [])
    return "-m" in argv[:-1] and argv[argv.index("-m") + 1].startswith("jaxirl.")


def _import_brax_envs():
    """``brax.envs``, imported with its MJX message to stdout swallowed.

    Raises:
      envs.deps.DependencyError: brax (or the MuJoCo it imports) is missing or broken,
        naming the installed versions and the install command of the tested set. In
        one of the commands (``python -m jaxirl.X``), which import this before their
        ``main`` runs, the message is printed as one ``error:`` line and the process
        exits with status 2 instead.
    """
    from envs import deps

    try:
        with contextlib.redirect_stdout(io.StringIO()):
            from brax import envs
    except Exception as e:  # noqa: BLE001 - an upstream release the bounds let through
        err = deps.broken("importing brax", deps.BRAX_STACK, e)
        if _running_a_command():
            print(f"error: {err}", file=sys.stderr)
            raise SystemExit(2) from None
        raise err from e
    return envs


apply()
enable_compile_cache()
brax_envs = _import_brax_envs()
