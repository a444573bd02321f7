"""``geoswarm bench sweep``: the engine's speed-up on 2 local workers, its overhead per run, and the
client's memory at 200 and 2000 runs (it must stay flat: one part and a bounded set of futures)."""

from __future__ import annotations

import math
import tempfile
import time
import tracemalloc
from pathlib import Path

from .core import Row, golden_copy, row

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


def bench_sweep(runs: int = 200) -> list[Row]:
    """Serial and 2-worker sweeps of ``runs`` paper-size simulate runs, side by side; then client memory."""
    import pyarrow.dataset as ds

    from geoswarm.runtime.sweep import sweep

    rows = []
    with golden_copy("sincos") as folder, tempfile.TemporaryDirectory() as tmp:
        spec = _spec(Path(tmp), folder, runs, 100, 10.0)
        t0 = time.perf_counter()
        sweep(spec, Path(tmp) / "serial", workers=0, progress=False)
        serial = time.perf_counter() - t0
        t0 = time.perf_counter()
        sweep(spec, Path(tmp) / "local", workers=2, progress=False)
        local = time.perf_counter() - t0
        runs_s = sum(ds.dataset(Path(tmp) / "serial" / "results.parquet").to_table().column("wall_s").to_pylist())
        overhead = (serial - runs_s) / runs
        rows.append(
            row(
                "sweep",
                f"{runs} paper-size runs, 2 local workers",
                local,
                "s",
                "serial",
                serial,
                f"speed-up = ratio; goal >= 1.7: {'met' if serial / local >= 1.7 else 'missed'}",
            )
        )
        rows.append(
            row(
                "sweep",
                "engine overhead per run (serial)",
                overhead * 1e3,
                "ms",
                "one run",
                runs_s / runs * 1e3,
                f"{100 * overhead / (runs_s / runs):.1f} % of a run; goal <= 10 %",
            )
        )
        for n in (200, 2000):
            spec = _spec(Path(tmp), folder, n, 10, 1.0)
            tracemalloc.start()
            sweep(spec, Path(tmp) / f"mem{n}", workers=2, progress=False)
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
            rows.append(
                row(
                    "sweep",
                    f"client peak heap, {n} small runs on 2 workers",
                    peak / 1e6,
                    "MB",
                    note="tracemalloc of the client; flat means independent of the run count",
                )
            )
    rows.append(
        row(
            "sweep",
            "extrapolated 1e5 paper-size runs, 2 local workers",
            local / runs * 1e5 / 3600,
            "h",
            note="from the row above; a cluster divides it by its workers",
        )
    )
    return rows
