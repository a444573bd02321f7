"""``geoswarm bench sweep``: the engine's speed-up on 2 local workers (threads and processes from a cold
start, a running cluster), a 64-cell sweep on 2 workers against serial (never slower, goal 1.6x), its
overhead per run, and the client's memory at 200, 2000 and 6000 runs (it must stay flat)."""

from __future__ import annotations

import math
import os
import tempfile
import time
import tracemalloc
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from geoswarm.runtime import extras

from .core import Row, golden_copy, row

MEMORY_RUNS = (200, 2000, 6000)
SPEC = """
command = "simulate"
folder = "{folder}"
[grid]
seed_a = {values}
[fixed]
head = [0, 0, {c}, {s}]
followers = {followers}
d = 0.1
ts = 0.1
T = {T}
"""


def _spec(tmp: Path, folder: Path, runs: int, followers: int, T: float) -> Path:
    # a runs-long grid of the runtime parameter a (distinct cells, the same work each)
    values = [round(2.0 + 1e-9 * i, 12) for i in range(runs)]
    text = SPEC.format(
        folder=folder, values=values, c=math.cos(math.pi / 18), s=math.sin(math.pi / 18), followers=followers, T=T
    ).replace("seed_a", "a")
    path = tmp / f"spec-{runs}-{followers}.toml"
    path.write_text(text)
    return path


@contextmanager
def _kind(kind: str, always: bool = False) -> Iterator[None]:
    """Local workers of ``kind`` (threads or processes) while timed; ``always``: a LocalCluster of processes
    starts whatever the work (the memory rows measure its client)."""
    from geoswarm.runtime import engine

    old, pays = os.environ.get(engine.KIND_ENV), engine.CLUSTER_PAYS_S
    os.environ[engine.KIND_ENV] = kind
    engine.CLUSTER_PAYS_S = 0.0 if always else pays
    try:
        yield
    finally:
        engine.CLUSTER_PAYS_S = pays
        if old is None:
            del os.environ[engine.KIND_ENV]
        else:
            os.environ[engine.KIND_ENV] = old


@contextmanager
def _cache(path: Path) -> Iterator[None]:
    """Point this process, and the workers it starts, at a fresh build cache (a cold start), then restore."""
    old = os.environ.get("GEOSWARM_CACHE")
    os.environ["GEOSWARM_CACHE"] = str(path)
    try:
        yield
    finally:
        if old is None:
            del os.environ["GEOSWARM_CACHE"]
        else:
            os.environ["GEOSWARM_CACHE"] = old


def _timed(spec: Path, out: Path, **kw: Any) -> float:
    from geoswarm.runtime.sweep import sweep

    t0 = time.perf_counter()
    sweep(spec, out, progress=False, **kw)
    return time.perf_counter() - t0


def _steady(spec: Path, warm: Path, out: Path) -> float:
    """The sweep on 2 local workers that are already up and have built the folder (a running cluster)."""
    dask = extras.load("dask")
    LocalCluster = extras.load("distributed").LocalCluster

    from geoswarm.runtime.engine import CLUSTER_CONFIG

    with (
        dask.config.set(CLUSTER_CONFIG),
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
        ) as cluster,
    ):
        _timed(warm, out / "warm-up", scheduler=cluster.scheduler_address)
        return _timed(spec, out / "steady", scheduler=cluster.scheduler_address)


def bench_sweep(runs: int = 200) -> list[Row]:
    """``runs`` paper-size simulate runs serially and on 2 local workers, side by side: from a cold start
    (fresh build caches, the cluster started and closed inside the time) and in steady state (a warm cache
    serially; a running cluster whose workers have built the folder); then the client's memory."""
    ds = extras.load("pyarrow.dataset")

    with golden_copy("sincos") as folder, tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        spec = _spec(t, folder, runs, 100, 10.0)
        with _cache(t / "cache-serial"):
            serial_cold = _timed(spec, t / "serial", workers=0)
            serial = _timed(spec, t / "serial-warm", workers=0)
        with _cache(t / "cache-threads"), _kind("threads"):
            threads_cold = _timed(spec, t / "threads", workers=2)
        with _cache(t / "cache-local"), _kind("processes"):
            local_cold = _timed(spec, t / "local", workers=2)
            steady = _steady(spec, _spec(t, folder, 4, 100, 10.0), t)
        small = _spec(t, folder, 64, 100, 10.0)
        with _cache(t / "cache-64"):
            cells = (_timed(small, t / "s64", workers=0), _timed(small, t / "w64", workers=2))
        runs_s = sum(ds.dataset(t / "serial-warm" / "results.parquet").to_table().column("wall_s").to_pylist())
        overhead = (serial - runs_s) / runs
        mem = {}
        for n in MEMORY_RUNS:
            small = _spec(t, folder, n, 10, 1.0)
            tracemalloc.start()
            with _kind("processes", always=True):
                _timed(small, t / f"mem{n}", workers=2)
            mem[n] = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
    rows = _rows(runs, serial_cold, local_cold, serial, steady, overhead, runs_s / runs, mem)
    return [*_cold_rows(runs, serial_cold, threads_cold, cells), *rows]


def _cold_rows(runs: int, serial_cold: float, threads_cold: float, cells: tuple[float, float]) -> list[Row]:
    """From a cold start: ``runs`` runs on 2 threads, and a 64-cell sweep on 2 workers (the default kind),
    each against serial; 2 workers must never be slower, and the goal is 1.6x."""

    def goal(ratio: float) -> str:
        return f"speed-up = ratio; never < 1, goal >= 1.6: {'met' if ratio >= 1.6 else 'missed'}"

    return [
        row(
            "sweep",
            f"{runs} paper-size runs, 2 local threads from a cold start",
            threads_cold,
            "s",
            "serial",
            serial_cold,
            goal(serial_cold / threads_cold),
            ("2 workers", "serial"),
        ),
        row(
            "sweep",
            "64-cell sweep, --workers 2 from a cold start",
            cells[1],
            "s",
            "serial",
            cells[0],
            goal(cells[0] / cells[1]),
            ("2 workers", "serial"),
        ),
    ]


def _rows(
    runs: int,
    serial_cold: float,
    local_cold: float,
    serial: float,
    steady: float,
    overhead: float,
    one: float,
    mem: dict[int, int],
) -> list[Row]:
    def goal(ratio: float) -> str:
        return f"speed-up = ratio; goal >= 1.7: {'met' if ratio >= 1.7 else 'missed'}"

    speed = [
        row(
            "sweep",
            f"{runs} paper-size runs, 2 running local workers",
            steady,
            "s",
            "serial",
            serial,
            goal(serial / steady),
            ("2 workers", "serial"),
        ),
        row(
            "sweep",
            f"{runs} paper-size runs, 2 local processes from a cold start",
            local_cold,
            "s",
            "serial",
            serial_cold,
            "cluster start, one build per host and close inside the time, and in the serial one its build",
            ("2 workers", "serial"),
        ),
        row(
            "sweep",
            "fixed cost of a local cluster from a cold start",
            local_cold - steady,
            "s",
            note="start + build + close; independent of the run count",
        ),
        row(
            "sweep",
            "engine overhead per run (serial)",
            overhead * 1e3,
            "ms",
            "one run",
            one * 1e3,
            f"{100 * overhead / one:.1f} % of a run; goal <= 10 %: {'met' if overhead <= 0.1 * one else 'missed'}",
            None,
        ),
        row(
            "sweep",
            "extrapolated 1e5 paper-size runs, 2 local workers",
            steady / runs * 1e5 / 3600,
            "h",
            note="from the running-cluster row; a cluster of W such workers divides it by W/2",
        ),
    ]
    return [*speed, *_memory_rows(mem)]


def _memory_rows(mem: dict[int, int]) -> list[Row]:
    """The client's peak heap per sweep size; flat means the largest is within 25 % of the smaller ones."""
    big, mid = MEMORY_RUNS[-1], MEMORY_RUNS[-2]
    flat = mem[big] <= 1.25 * max(mem[n] for n in MEMORY_RUNS[:-1])
    note = "tracemalloc of the client, which also hosts the LocalCluster's scheduler"
    rows = [
        row("sweep", f"client peak heap, {n} small runs on 2 workers", mem[n] / 1e6, "MB", note=note)
        for n in MEMORY_RUNS[:-1]
    ]
    verdict = f"flat (at most 25 % over the smaller sweeps): {'met' if flat else 'missed'}"
    big_case = f"client peak heap, {big} small runs on 2 workers"
    return [*rows, row("sweep", big_case, mem[big] / 1e6, "MB", f"{mid} runs", mem[mid] / 1e6, verdict, None)]
