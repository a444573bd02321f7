"""``geoswarm sweep``: the cells of a spec on Dask distributed (docs/sweep.md).

``workers=0`` runs the cells in this process through the same code path; ``workers=N`` starts a
LocalCluster of N processes on 127.0.0.1; ``scheduler`` connects to a running cluster. Rows arrive in
parts (``DIR/results.parquet/part-*.parquet``, each written atomically) as runs finish, so the client holds
at most one part, and a killed client or worker loses at most the runs in flight; ``resume`` runs only the
keys no part has yet.
"""

from __future__ import annotations

import json
import os
import time
import uuid
from collections.abc import Iterable, Iterator, Sized
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from geoswarm.codegen.errors import InputError
from geoswarm.codegen.manifest import Manifest

from .cell import Task, pack, run_cell, run_cells
from .spec import Cell, Spec

MARKER = "sweep.json"
TABLE = "results.parquet"
PART_ROWS = 64
PART_SECONDS = 5.0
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


def _result_columns(command: str) -> list[tuple[str, str]]:
    """The summary columns of a command, flattened, with their types (a failed run has them all null)."""
    if command == "simulate":
        from geoswarm.runtime.swarm import ESTIMATORS

        stats = [(s, "float64") for s in ("mean_pct", "median_pct", "p90_pct", "max_pct", "scaled_mean_pct")]
        stats += [("n_kept", "int64"), ("n_lost_conjugate", "int64")]
        cols = [(f"{e}_{s}", t) for e in ESTIMATORS for s, t in stats]
        return [*cols, ("conjugate_geodesics_with_zero", "int64"), ("conjugate_min_s", "float64")]
    from geoswarm.runtime.control import PREDICTORS
    from geoswarm.runtime.control.loop import FOLLOWER_FIELDS

    ints = {"nan_count"}
    return [(f"{p}_{f}", "int64" if f in ints else "float64") for p in PREDICTORS for f in FOLLOWER_FIELDS[2:]]


def _param_type(value: Any) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "int64"
    if isinstance(value, float):
        return "float64"
    return "string"  # text, and a head as JSON


def schema(spec: Spec, cell: Cell) -> Any:
    """One schema for every part (the cell's parameters, the summary, status): parts read as one table."""
    import pyarrow as pa

    types = {"float64": pa.float64(), "int64": pa.int64(), "string": pa.string(), "bool": pa.bool_()}
    fields = [("key", "string"), ("index", "int64"), ("folder", "string")]
    fields += [(k, _param_type(v)) for k, v in cell.params.items()]
    fields += [*_result_columns(spec.command), ("status", "string"), ("error", "string"), ("wall_s", "float64")]
    return pa.schema([(name, types[t]) for name, t in fields])


class Table:
    """The results table as a directory of Parquet parts, written atomically one part at a time."""

    def __init__(self, out: Path, spec: Spec, first: Cell) -> None:
        self.dir = out / TABLE
        self.rows: list[dict[str, Any]] = []
        self.parts = len(list(self.dir.glob("part-*.parquet"))) if self.dir.is_dir() else 0
        self.schema = schema(spec, first)
        self.flushed = time.monotonic()

    def done_keys(self) -> set[str]:
        """The keys already in the table (only that column is read: memory stays flat)."""
        import pyarrow.parquet as pq

        keys: set[str] = set()
        for part in sorted(self.dir.glob("part-*.parquet")):
            keys.update(pq.read_table(part, columns=["key"]).column("key").to_pylist())
        return keys

    def add(self, cell: Cell, result: dict[str, Any]) -> None:
        params = {k: json.dumps(v) if isinstance(v, list) else v for k, v in cell.params.items()}
        params = {k: float(v) if self.schema.field(k).type == "double" else v for k, v in params.items()}
        self.rows.append({"key": cell.key, "index": cell.index, "folder": Path(cell.folder).name, **params, **result})
        if len(self.rows) >= PART_ROWS or time.monotonic() - self.flushed > PART_SECONDS:
            self.flush()

    def flush(self) -> None:
        """Write the buffered rows as the next part (temporary name, then rename: a part is whole or absent)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        self.flushed = time.monotonic()
        if not self.rows:
            return
        self.dir.mkdir(parents=True, exist_ok=True)
        table = pa.Table.from_pylist(self.rows, schema=self.schema)
        name = f"part-{self.parts:06d}-{os.getpid()}.parquet"
        tmp = self.dir / f".{name}.tmp"
        pq.write_table(table, tmp)
        tmp.rename(self.dir / name)
        self.parts += 1
        self.rows = []


def _prepare(out: Path, spec: Spec, resume: bool) -> None:
    marker = out / MARKER
    if out.exists() and not marker.is_file():
        if any(out.iterdir()):
            raise InputError(f"{out} exists and is not a sweep folder; choose a new --out", param="out")
    elif marker.is_file() and not resume:
        raise InputError(f"{out} holds a sweep already: --resume continues it, or choose a new --out", param="out")
    out.mkdir(parents=True, exist_ok=True)
    record = {"command": spec.command, "folders": list(spec.folders), "grid": spec.grid, "fixed": spec.fixed}
    if marker.is_file() and json.loads(marker.read_text()) != record:
        raise InputError(f"{out} holds a different sweep; --resume needs the same spec", param="out")
    marker.write_text(json.dumps(record, indent=2))


def _blobs(spec: Spec) -> dict[str, tuple[bytes, str]]:
    out = {}
    for f in spec.folders:
        manifest = Manifest.read(f)
        manifest.check_files(f)
        out[f] = (pack(f), manifest.digest)
    return out


def _serial(
    cells: Iterable[Cell], command: str | Task, blobs: dict[str, tuple[bytes, str]]
) -> Iterator[tuple[Cell, Any]]:
    for cell in cells:
        blob, digest = blobs[cell.folder]
        yield cell, run_cell(command, cell.params, blob, digest)


class _Chunker:
    """How many cells go into the next task. Short runs are grouped so that a task is about ``TASK_SECONDS``
    of work: each task costs the scheduler, which on a LocalCluster shares this process and the cores
    with the workers; near the end, tasks shrink again so that every worker stays busy to the last run."""

    def __init__(self, workers: int) -> None:
        self.workers, self.runs, self.seconds = workers, 0, 0.0

    def observe(self, results: list[dict[str, Any]]) -> None:
        self.runs += len(results)
        self.seconds += sum(r["wall_s"] for r in results)

    def size(self, left: int) -> int:
        if not self.runs:
            return 1  # nothing measured yet (the first runs also pay the build)
        by_time = int(TASK_SECONDS * self.runs / max(self.seconds, 1e-6))
        return max(1, min(MAX_CHUNK, by_time, left // (2 * self.workers)))


def _distributed(
    cells: Iterable[Cell],
    count: int,
    command: str | Task,
    blobs: dict[str, tuple[bytes, str]],
    client: Any,
    workers: int,
) -> Iterator[tuple[Cell, Any]]:
    """Keep two tasks per worker in flight (memory stays flat); yield each cell as its task finishes."""
    from distributed import as_completed

    shipped = {f: (client.scatter(b, broadcast=True), d) for f, (b, d) in blobs.items()}
    todo = _Peekable(cells)
    pending: dict[Any, list[Cell]] = {}
    chunker = _Chunker(workers)
    token = uuid.uuid4().hex[:12]
    left = count

    def submit() -> Any:
        nonlocal left
        n, folder = chunker.size(left), todo.peek().folder
        batch = [todo.pop()]
        while len(batch) < n and todo and todo.peek().folder == folder:
            batch.append(todo.pop())
        left -= len(batch)
        blob, digest = shipped[folder]
        params = [c.params for c in batch]
        fut = client.submit(run_cells, command, params, blob, digest, key=f"cells-{token}-{batch[0].index}")
        pending[fut] = batch
        return fut

    seq = as_completed([submit() for _ in range(2 * workers) if todo])
    for fut in seq:
        batch, results = pending.pop(fut), fut.result()
        chunker.observe(results)
        yield from zip(batch, results, strict=True)
        if todo:
            seq.add(submit())


class _Peekable:
    """An iterator of cells with a look at the next one (a task takes consecutive cells of one folder)."""

    def __init__(self, items: Iterable[Cell]) -> None:
        self._it = iter(items)
        self._next: Cell | None = None
        self._advance()

    def _advance(self) -> None:
        self._next = next(self._it, None)

    def __bool__(self) -> bool:
        return self._next is not None

    def peek(self) -> Cell:
        assert self._next is not None
        return self._next

    def pop(self) -> Cell:
        cell = self.peek()
        self._advance()
        return cell


@contextmanager
def execute(
    spec: Spec,
    cells: Iterable[Cell],
    workers: int | None = None,
    scheduler: str | None = None,
    count: int | None = None,
    task: Task | None = None,
) -> Iterator[Iterator[tuple[Cell, dict[str, Any]]]]:
    """The engine itself: ``with execute(spec, cells, workers) as results:`` yields (cell, result row) as runs
    finish, serially (``workers=0``), on a LocalCluster, or on the cluster at ``scheduler``; the cluster is
    closed on the way out. ``cells`` may be lazy, with ``count`` how many it holds (a list: its length).
    ``task(lib, params)`` replaces the spec's command (a map's passes). ``sweep``, ``geoswarm figures`` and
    ``geoswarm map`` all run on it."""
    if workers is not None and workers < 0:
        raise InputError(f"workers must be at least 0 (got {workers})", param="workers")
    blobs = _blobs(spec)
    if scheduler is None and workers == 0:
        yield _serial(cells, task or spec.command, blobs)
        return
    import dask
    import distributed  # noqa: F401  (its defaults are loaded before the engine's settings go on top)

    with dask.config.set(CLUSTER_CONFIG):
        client, cluster = _client(workers, scheduler)
        try:
            n = len(client.scheduler_info()["workers"]) or 1
            total = len(cells) if count is None and isinstance(cells, Sized) else (count or 0)
            yield _distributed(cells, total, task or spec.command, blobs, client, n)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()


def sweep(
    spec_path: str | Path,
    out: str | Path,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Run the spec's cells and write ``out/results.parquet``; returns the sweep summary of docs/cli.md."""
    from geoswarm.runtime.progress import bar

    t0 = time.perf_counter()
    spec = Spec.read(spec_path)
    first = next(spec.cells())
    for _cell in spec.cells():  # every cell checked before anything runs (and before the out folder is made)
        pass
    if workers is not None and workers < 0:
        raise InputError(f"workers must be at least 0 (got {workers})", param="workers")
    out = Path(out)
    _prepare(out, spec, resume)
    table = Table(out, spec, first)
    done = table.done_keys() if resume else set()
    left = sum(1 for c in spec.cells() if c.key not in done) if done else spec.count()
    failed = 0
    try:
        if not left:  # a resumed sweep with nothing left: no cluster to start
            return _summary(0, 0, out, t0)
        todo = (c for c in spec.cells() if c.key not in done)
        with (
            execute(spec, todo, workers, scheduler, count=left) as results,
            bar(left, "sweep", progress, unit="run") as pb,
        ):
            for cell, result in results:
                failed += result["status"] != "ok"
                table.add(cell, result)
                pb.set_postfix_str(f"failed {failed}")
                pb.update()
    finally:
        table.flush()  # the runs that finished are kept, also on Ctrl-C
    return _summary(left, failed, out, t0)


def _summary(runs: int, failed: int, out: Path, t0: float) -> dict[str, Any]:
    """The ``sweep --json`` record."""
    return {
        "status": "ok",
        "runs": runs,
        "failed": failed,
        "table": str(out / TABLE),
        "wall_s": time.perf_counter() - t0,
    }


def _client(workers: int | None, scheduler: str | None) -> tuple[Any, Any]:
    from distributed import Client, LocalCluster

    if scheduler is not None:
        return Client(scheduler, timeout="20s"), None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None)
    return Client(cluster), cluster
