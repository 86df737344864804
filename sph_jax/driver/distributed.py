"""Sweeps over several processes (``jax.distributed``): each process runs its share of members.

A sweep's members are independent simulations, so nothing needs to pass between them while
they run. Each process therefore runs ``run_sweep`` on its own share of the members
(``process_share``: contiguous blocks, in member order), on its own devices (``run_sweep``
still shards its share over them). Every process builds the same ``Scene`` and, with shares
of equal size, compiles the same program. The results meet once, at the end: ``allgather_json``
collects every process's member summaries in process order, and ``allreduce_sum`` sums
per-process gradients for a calibration over all members.

Why not one lock-step program over a global mesh of every process's devices: then every
chunk is a collective call. Each chunk would wait for the slowest process, the steady-state
and failure decisions of the host loop would have to be agreed at every chunk, and a lost
process would stop every other at its next chunk. Here a lost process costs only its own
members. The processes are started recoverable (``jax_enable_recoverability``), so JAX does
not end the survivors when a peer stops sending heartbeats; they finish their members, write
them, and at the gather ``multihost_utils.live_devices`` (a barrier over the live processes)
tells them who is missing: ``ProcessLost`` names the lost processes. A peer counts as lost
once its heartbeat is ``heartbeat_timeout_s`` late, so that bounds the wait. Not covered:
the coordinator (process 0) dying, which takes the coordination service with it (the others'
gathers then fail with ``ProcessLost`` too, or JAX ends them; untested here).

On CPU the collectives are gloo's (``jax_cpu_collectives_implementation``). A
localhost coordinator runs two processes on one machine, which the tests do.
"""

from __future__ import annotations

import atexit
import json
import os

import jax
import numpy as np

__all__ = ["initialize", "shutdown", "process_share", "allgather_json", "allreduce_sum", "barrier",
           "ProcessLost", "is_distributed", "process_index", "process_count"]


class ProcessLost(RuntimeError):
    """A collective with the other processes failed: one of them died or was killed."""


def initialize(coordinator_address: str | None = None, num_processes: int | None = None,
               process_id: int | None = None, *, heartbeat_timeout_s: int = 100,
               initialization_timeout_s: int = 300) -> None:
    """Start JAX's multi-process runtime, from the arguments or the launcher's environment.

    With no arguments, JAX reads a cluster launcher's variables (SLURM, Open MPI, ...; see
    ``jax.distributed.initialize``), or ``JAX_COORDINATOR_ADDRESS``, ``JAX_NUM_PROCESSES``
    and ``JAX_PROCESS_ID``. Call it before anything else in JAX has run. A second call does
    nothing.
    """
    if num_processes is not None and (int(num_processes) != num_processes or num_processes < 1):
        raise ValueError(f"num_processes must be an int >= 1, got num_processes={num_processes!r}")
    if process_id is not None and num_processes is not None and \
            not 0 <= process_id < num_processes:
        raise ValueError(f"process_id must be in [0, {num_processes}), got "
                         f"process_id={process_id!r}")
    if heartbeat_timeout_s <= 0:
        raise ValueError(f"heartbeat_timeout_s must be > 0, got {heartbeat_timeout_s!r}")
    if jax.distributed.is_initialized():
        return
    env = os.environ
    coordinator_address = coordinator_address or env.get("JAX_COORDINATOR_ADDRESS")
    if num_processes is None and "JAX_NUM_PROCESSES" in env:
        num_processes = int(env["JAX_NUM_PROCESSES"])
    if process_id is None and "JAX_PROCESS_ID" in env:
        process_id = int(env["JAX_PROCESS_ID"])
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    # a lost peer must not end the survivors: they finish and report it at the gather
    jax.config.update("jax_enable_recoverability", True)
    jax.distributed.initialize(coordinator_address, num_processes, process_id,
                               heartbeat_timeout_seconds=int(heartbeat_timeout_s),
                               initialization_timeout=int(initialization_timeout_s))
    atexit.register(shutdown)  # runs before JAX's own exit hook (registered earlier)


def shutdown() -> None:
    """Leave the multi-process runtime in order: every live process first meets the others,
    then process 0, which holds the coordination service, waits until the others have
    disconnected before it stops the service. (Recoverable processes have no shutdown
    barrier of their own: a process still disconnecting when the service stopped was
    aborted.) Called at exit; a second call does nothing."""
    if not jax.distributed.is_initialized():
        return
    from jax.experimental import multihost_utils

    try:
        if jax.process_count() > 1:
            with multihost_utils.live_devices(jax.devices()):
                pass  # a barrier over the live processes (a lost one is not waited for)
            if jax.process_index() == 0:
                with multihost_utils.live_devices(jax.devices()):
                    pass  # returns once every other process has disconnected
    except Exception:  # a peer lost at exit: nothing left to wait for
        pass
    jax.distributed.shutdown()


def is_distributed() -> bool:
    """True when this process is one of several (``initialize`` ran with more than one)."""
    return process_count() > 1


def process_index() -> int:
    """This process's index (0 in a single process)."""
    return jax.process_index() if jax.distributed.is_initialized() else 0


def process_count() -> int:
    """The number of processes (1 without ``initialize``)."""
    return jax.process_count() if jax.distributed.is_initialized() else 1


def barrier(name: str) -> None:
    """Wait until every process has reached ``barrier(name)`` (nothing in one process)."""
    if is_distributed():
        from jax.experimental import multihost_utils

        _with_live_peers(lambda: multihost_utils.sync_global_devices(name),
                         f"the barrier {name!r}")


def process_share(n_members: int, *, index: int | None = None,
                  count: int | None = None) -> np.ndarray:
    """The member indices process ``index`` of ``count`` runs: contiguous blocks in order,
    sizes differing by at most one (``np.array_split``). Defaults: this process, all."""
    index = process_index() if index is None else index
    count = process_count() if count is None else count
    if not 0 <= index < count:
        raise ValueError(f"index must be in [0, {count}), got index={index!r}")
    return np.array_split(np.arange(int(n_members)), count)[index]


def _lost(what: str, cause: str) -> ProcessLost:
    return ProcessLost(
        f"process {jax.process_index()} of {jax.process_count()}: {cause}, so {what} could "
        f"not be completed with them. This process's own members finished and were written; "
        f"the lost processes' members were not gathered.")


def _with_live_peers(collective, what: str):
    """``collective()`` once every live process has arrived; ``ProcessLost`` naming the lost
    ones instead (a collective with a dead peer would hang)."""
    from jax.experimental import multihost_utils

    everyone = jax.devices()
    try:
        with multihost_utils.live_devices(everyone) as live:  # a barrier over the live ones
            lost = sorted({d.process_index for d in everyone} - {d.process_index for d in live})
            if lost:
                raise _lost(what, f"process(es) {lost} died or were killed (no heartbeat)")
            return collective()
    except ProcessLost:
        raise
    except multihost_utils.ProcessFailureError as exc:  # a peer failed during the call
        lost = sorted({d.process_index for d in exc.failed_devices})
        raise _lost(what, f"process(es) {lost} died or were killed (no heartbeat)") from exc
    except Exception as exc:  # gloo: "Connection closed by peer"; coordination errors
        raise _lost(what, f"at least one other process died or was killed "
                          f"({type(exc).__name__}: {str(exc).splitlines()[0][:200]})") from exc


def _allgather(x: np.ndarray, what: str) -> np.ndarray:
    from jax.experimental import multihost_utils

    return np.asarray(_with_live_peers(lambda: multihost_utils.process_allgather(x),
                                       f"gathering {what}"))


def allgather_json(obj, *, what: str = "results") -> list:
    """Every process's ``obj`` (anything ``json`` writes), in process order, on every
    process. ``ProcessLost`` when another process has gone."""
    if not is_distributed():
        return [obj]
    data = np.frombuffer(json.dumps(obj).encode(), dtype=np.uint8)
    sizes = _allgather(np.array([data.size], np.int64), what).reshape(-1)
    padded = np.zeros(int(sizes.max()), np.uint8)
    padded[:data.size] = data
    rows = _allgather(padded, what)
    return [json.loads(bytes(rows[k, :int(s)]).decode()) for k, s in enumerate(sizes)]


def allreduce_sum(tree, *, what: str = "gradients"):
    """The sum over processes of a pytree of arrays (host values), on every process: e.g. each
    process's gradient of its own members' loss, summed to the gradient of the whole loss."""
    if not is_distributed():
        return tree
    return jax.tree_util.tree_map(lambda a: _allgather(np.asarray(a), what).sum(axis=0), tree)
