"""The persistent compilation cache: on by default, per host, really hit on reload."""

import json
import os
import subprocess
import sys

PROGRAM = (
    "import json, jax, jax.numpy as jnp\n"
    "import envs\n"
    "hits = []\n"
    "jax.monitoring.register_event_listener(\n"
    "    lambda e, **k: hits.append(e) if e == '/jax/compilation_cache/cache_hits' "
    "else None)\n"
    "f = jax.jit(lambda x: jnp.cumsum(jnp.sin(x) * 3.0 + x ** 2).sum())\n"
    "f(jnp.arange(37.0)).block_until_ready()\n"
    "print(json.dumps({'dir': jax.config.jax_compilation_cache_dir, "
    "'hits': len(hits), 'enabled': jax.config.jax_enable_compilation_cache}))\n"
)


def _run(cache, **env):
    e = dict(os.environ, JAXIRL_CACHE=str(cache), **env)
    e.pop("JAX_COMPILATION_CACHE_DIR", None)
    proc = subprocess.run([sys.executable, "-c", PROGRAM], capture_output=True,
                          text=True, env=e, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_second_process_hits_the_cache(tmp_path):
    first, second = _run(tmp_path), _run(tmp_path)
    assert first["dir"] == second["dir"]
    assert first["dir"].startswith(str(tmp_path / "xla")) and os.listdir(first["dir"])
    # One folder per host: its name is the hostname plus a hash of the CPU.
    assert os.path.basename(first["dir"]) == os.listdir(tmp_path / "xla")[0]
    assert first["hits"] == 0 and second["hits"] >= 1  # really reloaded, not recompiled


def test_the_cache_can_be_turned_off(tmp_path):
    out = _run(tmp_path, JAXIRL_COMPILE_CACHE="0")
    assert out["dir"] is None and not (tmp_path / "xla").exists()
