"""Several processes (and hosts) through JAX's own multi-process runtime.

A sweep over N processes is the one-process sweep run by each of them (SPMD): every
process reads the same demonstrations and builds the same stacked configurations; the
configuration axis is sharded over the global mesh of all processes' devices
(``jaxirl.pipeline.loop._sharding``: ``jax.devices()`` lists them all once
``jax.distributed.initialize`` has run), so each process trains the configurations
its devices hold; host-side work on the rows (gymnasium episodes, reward agreement)
is done by the process that owns them, and the results are gathered everywhere.
Process 0 alone writes files. The numbers are those of one process.

Two modules, their public names re-exported here:

- ``launcher``: how a process joins a run (``--coordinator``, ``--distributed``,
  ``--local-processes``): ``add_arguments``, ``launch_from_args`` -> ``Launch``,
  ``initialize`` (before any JAX computation), ``launch_local``, ``lost_peer``,
  ``free_port``, ``strip_option``.
- ``collectives``: what the pipeline calls, each a no-op (or the plain JAX call) in a
  single process: ``put``, ``fetch``, ``owned_rows``, ``rows_on_host``,
  ``gather_rows``, ``gather_list``, ``allgather_bytes``, ``assert_same``,
  ``process_0_first``, ``is_main``.
"""

from jaxirl.distributed.collectives import (
    allgather_bytes,
    assert_same,
    fetch,
    gather_list,
    gather_rows,
    is_main,
    owned_rows,
    process_0_first,
    put,
    rows_on_host,
)
from jaxirl.distributed.launcher import (
    Launch,
    add_arguments,
    free_port,
    initialize,
    launch_from_args,
    launch_local,
    lost_peer,
    strip_option,
)

__all__ = [
    "Launch", "add_arguments", "allgather_bytes", "assert_same", "fetch", "free_port",
    "gather_list", "gather_rows", "initialize", "is_main", "launch_from_args",
    "launch_local", "lost_peer", "owned_rows", "process_0_first", "put", "rows_on_host",
    "strip_option",
]
