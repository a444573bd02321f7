"""The engine: many runs of a task on opened folders, serially, on a LocalCluster or on a Dask cluster
(docs/sweep.md). ``geoswarm sweep``, ``geoswarm figures`` and ``geoswarm map`` all run on it.

``workers=0`` (and no scheduler) calls the task in this process on the folder's library, loaded once: no
tar, no cache, no second compile. ``workers=N`` starts a LocalCluster of N processes on 127.0.0.1;
``scheduler`` connects to a running cluster. Then each folder travels once as bytes and every host builds
it once into its cache (:mod:`.buildcache`); a task takes the typed configs of several consecutive runs of
one folder (short runs are grouped), and two tasks per worker are in flight, so memory stays flat.
A run that fails with a :class:`GeoswarmError` is an :class:`Outcome` with the one-line error, not an
exception: the other runs go on.
"""

from __future__ import annotations

import logging
import os
import sys
import threading
import time
import uuid
import warnings
from collections.abc import Callable, Generator, Iterable, Iterator, Sequence, Sized
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Generic, TypeVar

from geoswarm.codegen.errors import GeoswarmError, InputError
from geoswarm.runtime import cluster, extras
from geoswarm.runtime.backends import Backend, load
from geoswarm.runtime.folder import Folder

from .buildcache import library, pack
from .scheduler import CONNECT_SECONDS, Address, connect, parse_scheduler

C = TypeVar("C")
R = TypeVar("R")
Task = Callable[[Backend, C], R]

TASK_SECONDS = 0.5
MAX_CHUNK = 16
# Set while the engine runs (a LocalCluster's scheduler and workers take it over; runtime/cluster.py says why).
CLUSTER_CONFIG = cluster.CLUSTER_CONFIG
DASHBOARD_ENV = "GEOSWARM_DASHBOARD"  # an address (":8787") turns a LocalCluster's dashboard on
# Dask's own variable for the level of its loggers: when the user sets it, the engine leaves the logs alone.
# Local workers: a LocalCluster of processes (the default), which starts in 1.2-2.8 s on a 2-core machine and
# so pays only for more work than CLUSTER_PAYS_S (at 2 workers, 1.6x serial needs serial >= start / (1 - 1/1.6)
# = 2.7 x start), or threads of this process (they share its loaded libraries and start at once).
KIND_ENV = "GEOSWARM_WORKERS_KIND"
KINDS = ("threads", "processes")
CLUSTER_START_S = 2.0
CLUSTER_PAYS_S = 8.0
LOG_ENV = "DASK_DISTRIBUTED__LOGGING__DISTRIBUTED"


@dataclass(frozen=True)
class Run(Generic[C]):
    """One run: the opened folder, the typed config its task takes (what travels to a worker), and ``tag``,
    whatever the caller wants back with the outcome (it stays in this process)."""

    folder: Folder
    config: C
    tag: Any = None


@dataclass(frozen=True)
class Outcome(Generic[R]):
    """What a run gave: its value (None when it failed), ``status`` ok or failed, the one-line error ('' when
    ok) and the wall time of the run."""

    value: R | None
    status: str
    error: str
    wall_s: float


def runs_of(folder: Folder, configs: Iterable[C]) -> Iterator[Run[C]]:
    """The runs of one folder, each tagged with its position."""
    for index, config in enumerate(configs):
        yield Run(folder, config, index)


def attempt(task: Task[C, R], lib: Callable[[], Backend], config: C) -> Outcome[R]:
    """Run ``task(lib(), config)``; a :class:`GeoswarmError` (also loading the library) is a failed outcome."""
    t0 = time.perf_counter()
    try:
        value: R | None = task(lib(), config)
        status, error = "ok", ""
    except GeoswarmError as exc:
        value, status, error = None, "failed", str(exc).splitlines()[0]
    return Outcome(value, status, error, time.perf_counter() - t0)


def run_chunk(task: Task[C, R], configs: list[C], blob: bytes, digest: str) -> list[Outcome[R]]:
    """Several runs of one folder as one task on a worker, on the host's cached build of the folder."""
    return [attempt(task, lambda: library(blob, digest), c) for c in configs]


def _serial(runs: Iterable[Run[C]], task: Task[C, R], libs: dict[Path, Backend]) -> Iterator[tuple[Run[C], Outcome[R]]]:
    def lib_of(folder: Folder) -> Callable[[], Backend]:
        def get() -> Backend:
            if folder.path not in libs:
                libs[folder.path] = load(folder)
            return libs[folder.path]

        return get

    for run in runs:
        yield run, attempt(task, lib_of(run.folder), run.config)


def _threaded(
    runs: Iterable[Run[C]], task: Task[C, R], libs: dict[Path, Backend], workers: int
) -> Generator[tuple[Run[C], Outcome[R]], None, None]:
    """The runs on ``workers`` threads of this process, on each folder's library loaded once and shared (the
    C library's calls go through ctypes, which lets go of the GIL, as NumPy's kernels do). Two runs per
    thread are in flight; each is yielded as it finishes."""
    from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait

    lock = threading.Lock()

    def lib_of(folder: Folder) -> Callable[[], Backend]:
        def get() -> Backend:
            with lock:  # one load per folder, whichever thread asks first
                if folder.path not in libs:
                    libs[folder.path] = load(folder)
                return libs[folder.path]

        return get

    todo = iter(runs)
    pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="geoswarm-run")
    pending: dict[Any, Run[C]] = {}

    def submit() -> None:
        run = next(todo, None)
        if run is not None:
            pending[pool.submit(attempt, task, lib_of(run.folder), run.config)] = run

    try:
        for _ in range(2 * workers):
            submit()
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                yield pending.pop(fut), fut.result()
                submit()
    finally:  # Ctrl-C or a caller that stops early: the queued runs are dropped, the running ones finish
        pool.shutdown(wait=True, cancel_futures=True)


class _Chunker:
    """How many runs go into the next task. Short runs are grouped so that a task is about ``TASK_SECONDS``
    of work: each task costs the scheduler, which on a LocalCluster shares this process and the cores
    with the workers; near the end, tasks shrink again so that every worker stays busy to the last run."""

    def __init__(self, workers: int) -> None:
        self.workers, self.runs, self.seconds = workers, 0, 0.0

    def observe(self, results: Sequence[Outcome[Any]]) -> None:
        self.runs += len(results)
        self.seconds += sum(r.wall_s for r in results)

    def size(self, left: int) -> int:
        if not self.runs:
            return 1  # nothing measured yet (the first runs also pay the build)
        by_time = int(TASK_SECONDS * self.runs / max(self.seconds, 1e-6))
        return max(1, min(MAX_CHUNK, by_time, left // (2 * self.workers)))


class _Peekable(Generic[C]):
    """An iterator of runs with a look at the next one (a task takes consecutive runs of one folder)."""

    def __init__(self, items: Iterable[Run[C]]) -> None:
        self._it = iter(items)
        self._next: Run[C] | None = None
        self._advance()

    def _advance(self) -> None:
        self._next = next(self._it, None)

    def __bool__(self) -> bool:
        return self._next is not None

    def peek(self) -> Run[C]:
        assert self._next is not None
        return self._next

    def pop(self) -> Run[C]:
        run = self.peek()
        self._advance()
        return run


def _distributed(
    runs: Iterable[Run[C]], count: int, task: Task[C, R], client: Any, workers: int
) -> Iterator[tuple[Run[C], Outcome[R]]]:
    """Keep two tasks per worker in flight (memory stays flat); yield each run as its task finishes. Each
    folder is packed and scattered to every worker the first time one of its runs is submitted."""
    dist: Any = extras.load("distributed")  # untyped: called through Any
    shipped: dict[Path, tuple[Any, str]] = {}
    todo = _Peekable(runs)
    pending: dict[Any, list[Run[C]]] = {}
    chunker = _Chunker(workers)
    token = uuid.uuid4().hex[:12]
    left, submitted = count, 0

    def submit() -> Any:
        nonlocal left, submitted
        n, folder = chunker.size(left), todo.peek().folder
        batch = [todo.pop()]
        while len(batch) < n and todo and todo.peek().folder.path == folder.path:
            batch.append(todo.pop())
        left -= len(batch)
        if folder.path not in shipped:
            shipped[folder.path] = (client.scatter(pack(folder.path), broadcast=True), folder.manifest.digest)
        blob, digest = shipped[folder.path]
        configs = [r.config for r in batch]
        fut = client.submit(run_chunk, task, configs, blob, digest, key=f"runs-{token}-{submitted}")
        submitted += len(batch)
        pending[fut] = batch
        return fut

    seq = dist.as_completed([submit() for _ in range(2 * workers) if todo])
    for fut in seq:
        batch, results = pending.pop(fut), fut.result()
        chunker.observe(results)
        yield from zip(batch, results, strict=True)
        if todo:
            seq.add(submit())


@contextmanager
def quiet_dask() -> Iterator[None]:
    """Dask's log lines and warnings off while the engine runs (also in the workers it starts, which read the
    level from the environment when they import distributed), unless the user set Dask's own level."""
    if os.environ.get(LOG_ENV):
        yield
        return
    os.environ[LOG_ENV] = "critical"
    extras.load("distributed")  # it sets its loggers' levels when first imported
    logger = logging.getLogger("distributed")
    level = logger.level
    logger.setLevel(logging.CRITICAL)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", module=r"(distributed|dask|tornado)(\.|$)")
            yield
    finally:
        del os.environ[LOG_ENV]
        logger.setLevel(level)


def worker_kind(kind: str | None = None) -> str:
    """What local workers are: ``kind`` if given, else ``$GEOSWARM_WORKERS_KIND``, else processes (threads
    gained nothing measurable on this project's runs, whose Python holds the GIL: docs/sweep.md). Anything but
    threads or processes is one InputError line."""
    chosen = kind or os.environ.get(KIND_ENV) or "processes"
    if chosen not in KINDS:
        raise InputError(f"{KIND_ENV} must be one of {', '.join(KINDS)} (got {chosen!r})", param="workers")
    return chosen


@contextmanager
def execute(
    runs: Iterable[Run[C]],
    task: Task[C, R],
    workers: int | None = 0,
    scheduler: str | None = None,
    count: int | None = None,
    libs: Sequence[Backend] = (),
    connect_timeout: float = CONNECT_SECONDS,
    kind: str | None = None,
) -> Iterator[Iterator[tuple[Run[C], Outcome[R]]]]:
    """``with execute(runs, task, workers) as done:`` yields (run, outcome) as runs finish, serially
    (``workers=0``), on N local workers (``workers=N``, capped at the usable cores; None: one per core), or on
    the cluster at ``scheduler`` (``tcp://host:port``, reached within ``connect_timeout`` seconds or refused
    in one line; ``auto``: the one ``geoswarm cluster start`` runs, else local workers). Local workers are a
    LocalCluster of processes (``kind``, :func:`worker_kind`), started only when the runs pay for it, or
    threads of this process: the first run is timed here, and when the rest would take less than
    ``CLUSTER_PAYS_S`` serially they run here too, with one note on stderr. A cluster started here is
    closed on the way out. ``runs`` may be lazy, with ``count`` how many it holds (a list: its length).
    ``task`` must be a module-level function (it travels to the workers by name). ``libs``: libraries the
    caller loaded already, which serial and threaded runs use instead of loading again."""
    if workers is not None and workers < 0:
        raise InputError(f"workers must be at least 0 (got {workers})", param="workers")
    if scheduler == cluster.AUTO:  # the running cluster of the scheduler file, else local workers
        scheduler = cluster.running_address()
        workers = None if scheduler is None and workers == 0 else workers
    address = parse_scheduler(scheduler) if scheduler is not None else None
    loaded = {lib.handle.path: lib for lib in libs}
    if address is None and workers == 0:
        yield _serial(runs, task, loaded)
        return
    total = len(runs) if count is None and isinstance(runs, Sized) else count
    if address is None and worker_kind(kind) == "threads":
        done = _threaded(runs, task, loaded, local_workers(workers))
    elif address is None:
        done = _local_cluster(runs, total, task, workers, loaded)
    else:  # connected here: an unreachable scheduler is refused before any run
        with _cluster(None, address, connect_timeout) as (client, n):
            yield _distributed(runs, total or 0, task, client, n)
        return
    try:
        yield done
    finally:
        done.close()  # the threads or a cluster started inside end here, also when the caller stops early


@contextmanager
def _cluster(workers: int | None, address: Address | None, timeout: float) -> Iterator[tuple[Any, int]]:
    """A client of the cluster at ``address`` (or of a new LocalCluster of ``workers`` processes) and its
    worker count, with Dask quiet and the engine's settings on; closed on the way out."""
    with quiet_dask():
        dask = extras.load("dask")
        extras.load("distributed")  # its defaults are loaded before the engine's settings go on top
        with dask.config.set(CLUSTER_CONFIG):
            client, cluster = _client(workers, address, timeout)
            try:
                yield client, len(client.scheduler_info()["workers"]) or 1
            finally:
                client.close()
                if cluster is not None:
                    cluster.close()


@contextmanager
def cluster_client(scheduler: str, timeout: float = CONNECT_SECONDS) -> Iterator[Any]:
    """A Dask client of the running cluster at ``scheduler`` (``tcp://host:port``), with Dask quiet and the
    engine's settings on, for work that is no run of a folder (the map's jet blocks); closed on the way out."""
    with _cluster(None, parse_scheduler(scheduler), timeout) as (client, _):
        yield client


def _local_cluster(
    runs: Iterable[Run[C]], total: int | None, task: Task[C, R], workers: int | None, libs: dict[Path, Backend]
) -> Generator[tuple[Run[C], Outcome[R]], None, None]:
    """The runs on a LocalCluster of processes once the first run, timed here, says the rest pays for its
    start; else every run stays here, with one note on stderr."""
    todo = iter(runs)
    first = next(todo, None)
    if first is None:
        return
    if first.folder.path not in libs:  # its load (a build) is not the run's cost
        with suppress(GeoswarmError):  # the run below then fails with the same error, as an outcome
            libs[first.folder.path] = load(first.folder)
    ran = next(_serial([first], task, libs))
    yield ran
    if total is not None and (total - 1) * ran[1].wall_s < CLUSTER_PAYS_S:
        print(_serial_note(total, ran[1].wall_s), file=sys.stderr)
        yield from _serial(todo, task, libs)
        return
    with _cluster(workers, None, CONNECT_SECONDS) as (client, n):
        yield from _distributed(todo, 0 if total is None else total - 1, task, client, n)


def _serial_note(total: int, one: float) -> str:
    return (
        f"geoswarm: {total} run(s) of about {one:.2g} s ({total * one:.1f} s in all) are too little work for a "
        f"local cluster (its start costs {CLUSTER_START_S:g} s or more); running them here, serially"
    )


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity where the system has one)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except AttributeError:  # no affinity on this platform (macOS)
        return os.cpu_count() or 1


def local_workers(workers: int | None) -> int:
    """How many LocalCluster processes ``workers`` starts: one per usable core when None, and never more than
    the cores (more processes than cores only share them, and ``--workers 100000`` would fork-bomb)."""
    cores = usable_cores()
    return cores if not workers else min(workers, cores)


def _client(workers: int | None, address: Address | None, timeout: float) -> tuple[Any, Any]:
    dist: Any = extras.load("distributed")  # untyped: called through Any
    if address is not None:
        return connect(address, timeout), None
    cluster = dist.LocalCluster(
        n_workers=local_workers(workers),
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=os.environ.get(DASHBOARD_ENV) or None,
    )
    return dist.Client(cluster), cluster
