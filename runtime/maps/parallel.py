"""Blocks of independent work on workers (docs/maps.md, "Speed"): the map's jet over fixed blocks of grid
rows, and any list of module-level jobs, in this process, on a pool of local processes (or threads), or on a
running Dask cluster. What a block computes depends on the block alone, never on where it ran: the output
is byte-identical whatever the workers.

Local workers are a pool of forked processes (:func:`_context`), not a LocalCluster (about 2 s to start):
the map's jet is a few seconds of work, which a LocalCluster's start would eat. The engine's rule holds:
the first block is timed here, and when the rest would take less than POOL_PAYS_S serially, it runs here
too, with one note on stderr.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from geoswarm.runtime.swarm import blas

# A forked pool of 2 starts in ~0.03 s, one from a fresh server in 0.5-2 s (it imports NumPy and SciPy) on
# this loaded 2-core machine; 1.6x at 2 workers needs a serial remainder of 2.7x the start (as
# engine.CLUSTER_PAYS_S), and a job's result travels back pickled, so the pool pays from about 1 s of work.
POOL_START_S = 0.3
POOL_PAYS_S = 1.0
# Workers only pay on cores that are free. Linux shares the CPU between sessions (autogroups), not processes:
# on cores already busy with other jobs, two workers get no more CPU than one process (measured: the map on 2
# workers 0.83x serial at load 4.6-7.6 on 2 cores). So when the 1-minute load, this process's own 1 aside, is
# at least the cores, local work stays here (noted).
BUSY_LOAD = 1.0  # load per usable core that counts as busy (math.inf: never)
_SHARED: dict[str, Any] = {}  # a pool process's copy of the shared data, sent once when it starts


@dataclass(frozen=True)
class Done:
    """One job's value, the CPU seconds it took where it ran and that process's id (a worker's CPU is not
    this process's: see :meth:`elsewhere`)."""

    value: Any
    cpu_s: float
    pid: int

    @property
    def elsewhere(self) -> bool:
        """Whether the job ran in another process (its CPU is not in this process's ``process_time``)."""
        return self.pid != os.getpid()


def _init(shared: Any) -> None:
    """A pool worker's start: the shared data, and one OpenBLAS thread for good, as Dask's workers have (N
    workers with a thread per core each spin on each other's cores: the figures on 2 workers took 1.6x the
    CPU of serial)."""
    _SHARED["data"] = shared
    blas.set_one_thread()


def _call(fn: Callable[[Any, Any], Any], job: Any, shared: Any = None) -> Done:
    """Run ``fn(job, shared)`` timed; in a pool process ``shared`` is the copy its initializer received."""
    data = _SHARED.get("data") if shared is None else shared
    t0 = time.process_time()
    value = fn(job, data)
    return Done(value, time.process_time() - t0, os.getpid())


def busy() -> str | None:
    """Why local workers would not pay now (the cores busy with other work), or None."""
    from geoswarm.runtime import engine

    if not hasattr(os, "getloadavg"):
        return None
    load, cores = os.getloadavg()[0], engine.usable_cores()
    if load - 1.0 >= BUSY_LOAD * cores:
        return f"the {cores} core(s) are busy (load {load:.1f}): workers would get no more CPU than this process"
    return None


def _serial_note(what: str, total: int, one: float) -> str:
    return (
        f"geoswarm: {what}: {total} block(s) of about {one:.2g} s ({total * one:.1f} s in all) are too little "
        f"work for local workers (their start costs {POOL_START_S:g} s or more); running them here, serially"
    )


@contextmanager
def _executor(workers: int | None, scheduler: str | None, shared: Any) -> Iterator[tuple[Executor, Any]]:
    """An executor of the jobs and what a job receives as ``shared``: a running cluster's (the data scattered
    to every worker once), a pool of threads (the data itself), or a forkserver pool of processes (each
    process receives the data once, through its initializer)."""
    from geoswarm.runtime import engine

    if scheduler is not None:
        with engine.cluster_client(scheduler) as client:
            yield client.get_executor(pure=False), client.scatter(shared, broadcast=True)
        return
    n = engine.local_workers(workers)
    pool: Executor
    if engine.worker_kind() == "threads":
        pool, send = ThreadPoolExecutor(max_workers=n, thread_name_prefix="geoswarm-block"), shared
    else:
        pool, send = ProcessPoolExecutor(n, mp_context=_context(), initializer=_init, initargs=(shared,)), None
    try:
        yield pool, send
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _context() -> Any:
    """Fork when this process runs one thread: the children start at once with the data and the imports
    already in memory (nothing pickled). With other threads (a Dask client's loop, a bar's monitor) a fork
    may copy a lock another thread holds, so the children fork from a fresh server instead (it imports the
    jet once; the main module must then be import-safe, as Dask's own processes need)."""
    if threading.active_count() == 1 and "fork" in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("fork")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload([__name__, "geoswarm.runtime.sensing"])
    return ctx


def run_blocks(
    fn: Callable[[Any, Any], Any],
    jobs: Sequence[Any],
    shared: Any = None,
    workers: int | None = 0,
    scheduler: str | None = None,
    what: str = "blocks",
    tick: Callable[[Done], None] | None = None,
    estimate_s: float | None = None,
    meanwhile: Callable[[], None] | None = None,
) -> list[Done]:
    """``fn(job, shared)`` for every job, in order of ``jobs`` whatever order they finished in: here
    (``workers=0`` and no scheduler), on local workers (``workers`` processes, or threads: the engine's
    :func:`~geoswarm.runtime.engine.worker_kind`; None: one per core) or on the cluster at ``scheduler``
    (``auto``: the running one, else local workers). Locally, the jobs stay here (one note on stderr) when
    the cores are busy with other work (:func:`busy`), or when they would take less than POOL_PAYS_S
    serially: by ``estimate_s`` (the serial seconds of them all) when the caller can predict it, else by the
    first job, timed here. ``fn`` must be module-level (it travels by name); ``tick(done)`` is called as each
    job finishes; ``meanwhile()``, when given, runs in this process while the workers work (after the jobs,
    when they run here)."""
    from geoswarm.runtime import cluster

    step = tick or (lambda done: None)
    idle = meanwhile or (lambda: None)
    if scheduler == cluster.AUTO:
        scheduler = cluster.running_address()
        workers = None if scheduler is None and workers == 0 else workers
    out: list[Done | None] = [None] * len(jobs)
    start = 0
    if scheduler is None:
        if workers == 0 or not jobs:
            here = [_serial(fn, job, shared, step) for job in jobs]
            idle()
            return here
        if estimate_s is None:
            t0 = time.perf_counter()
            out[0] = first = _serial(fn, jobs[0], shared, step)
            one, start = time.perf_counter() - t0, 1
            rest = (len(jobs) - 1) * one
        else:
            one, rest = estimate_s / len(jobs), estimate_s
        why = busy() if rest >= POOL_PAYS_S else None
        if rest < POOL_PAYS_S or why:
            note = f"geoswarm: {what}: {why}; running here, serially" if why else _serial_note(what, len(jobs), one)
            print(note, file=sys.stderr)
            done = [_serial(fn, job, shared, step) for job in jobs[start:]]
            idle()
            return [first, *done] if start else done
    with _executor(workers, scheduler, shared) as (pool, send), blas.one_blas_thread():
        futures: dict[Future[Done], int] = {pool.submit(_call, fn, jobs[i], send): i for i in range(start, len(jobs))}
        idle()
        for fut in as_completed(futures):
            out[futures[fut]] = got = fut.result()
            step(got)
    return [d for d in out if d is not None]


def _serial(fn: Callable[[Any, Any], Any], job: Any, shared: Any, step: Callable[[Done], None]) -> Done:
    done = _call(fn, job, shared)
    step(done)
    return done


def row_blocks(shape: tuple[int, int], cells: int) -> list[tuple[int, int]]:
    """The grid's cells (row by row, y outer) as fixed blocks of whole grid rows of about ``cells`` cells
    each, as (first, end) cell indices: a function of the grid's shape alone."""
    ny, nx = shape
    rows = max(1, cells // max(nx, 1))
    return [(r * nx, min(r + rows, ny) * nx) for r in range(0, ny, rows)]
