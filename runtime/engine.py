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

import importlib
import os
import time
import uuid
from collections.abc import Callable, Iterable, Iterator, Sequence, Sized
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Generic, TypeVar

from geoswarm.codegen.errors import GeoswarmError, InputError
from geoswarm.runtime.backends import Backend, load
from geoswarm.runtime.folder import Folder

from .buildcache import library, pack

C = TypeVar("C")
R = TypeVar("R")
Task = Callable[[Backend, C], R]

TASK_SECONDS = 0.5
MAX_CHUNK = 16
# Set while the engine runs (a LocalCluster's scheduler and workers take it over). The workers' statistical
# profiler samples every task's stack every 10 ms: a cost on short runs, and nothing a sweep reads. The
# scheduler of a LocalCluster lives in this process and keeps its last 1000 events per topic and messages
# per comm (one per task): 10 keep the client's heap flat from a few hundred runs on.
CLUSTER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.low-level-log-length": 10,
    "distributed.diagnostics.computations.max-history": 10,
}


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
    dist: Any = importlib.import_module("distributed")  # untyped: called through Any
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
def execute(
    runs: Iterable[Run[C]],
    task: Task[C, R],
    workers: int | None = 0,
    scheduler: str | None = None,
    count: int | None = None,
    libs: Sequence[Backend] = (),
) -> Iterator[Iterator[tuple[Run[C], Outcome[R]]]]:
    """``with execute(runs, task, workers) as done:`` yields (run, outcome) as runs finish, serially
    (``workers=0``), on a LocalCluster (``workers=N``, None: one per core), or on the cluster at
    ``scheduler``; the cluster is closed on the way out. ``runs`` may be lazy, with ``count`` how many it
    holds (a list: its length). ``task`` must be a module-level function (it travels to the workers by
    name). ``libs``: libraries the caller loaded already, which a serial run uses instead of loading its
    folder again."""
    if workers is not None and workers < 0:
        raise InputError(f"workers must be at least 0 (got {workers})", param="workers")
    if scheduler is None and workers == 0:
        yield _serial(runs, task, {lib.handle.path: lib for lib in libs})
        return
    import dask
    import distributed  # noqa: F401  (its defaults are loaded before the engine's settings go on top)

    with dask.config.set(CLUSTER_CONFIG):
        client, cluster = _client(workers, scheduler)
        try:
            n = len(client.scheduler_info()["workers"]) or 1
            total = len(runs) if count is None and isinstance(runs, Sized) else (count or 0)
            yield _distributed(runs, total, task, client, n)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()


def _client(workers: int | None, scheduler: str | None) -> tuple[Any, Any]:
    dist: Any = importlib.import_module("distributed")  # untyped: called through Any
    if scheduler is not None:
        return dist.Client(scheduler, timeout="20s"), None
    n = workers or os.cpu_count() or 1
    cluster = dist.LocalCluster(
        n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    )
    return dist.Client(cluster), cluster
