"""``geoswarm bench map``: docs/maps.md's sincos map serially and on 2 local workers, end to end, side by
side (2 workers never slower, goal 1.6x), and its errors."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from .core import Row, golden_copy, row


def bench_map() -> list[Row]:
    """sincos, a = 2, x, y ∈ [−4, 4], 20 followers a side, d = t_s = 0.1, serially and on 2 local workers (of
    the default kind; any start and close inside the time); the goal is 30 s, and 1.6x serial. Then the
    metric4 and mesh medians and their ratio."""
    from geoswarm.runtime.maps import MapConfig, Region, curvature_map

    cfg = MapConfig(region=Region(-4, 4, -4, 4), followers=20, d=0.1, ts=0.1, params=[2.0])
    with golden_copy("sincos") as folder, tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        curvature_map(folder, cfg, Path(tmp) / "serial", workers=0, progress=False)
        serial = time.perf_counter() - t0
        t0 = time.perf_counter()
        s = curvature_map(folder, cfg, Path(tmp) / "map", workers=2, progress=False).to_json()
        wall = time.perf_counter() - t0
    est, mesh = s["estimators"]["metric4"]["median_scaled_pct"], s["mesh"]["median_scaled_pct"]
    return [
        row(
            "map",
            f"sincos map, {s['config']['passes']} passes, 2 local workers",
            wall,
            "s",
            note=f"goal <= 30 s: {'met' if wall <= 30 else 'missed'}; coverage {100 * s['coverage']:.1f} %",
        ),
        row(
            "map",
            "the same map, --workers 2 against serial",
            wall,
            "s",
            "serial",
            serial,
            f"speed-up = ratio; never < 1, goal >= 1.6: {'met' if serial >= 1.6 * wall else 'missed'}",
            ("2 workers", "serial"),
        ),
        row(
            "map",
            "median scaled error, metric4 vs the mesh angle defect",
            est,
            "%",
            "mesh",
            mesh,
            f"goal: metric4 <= 0.1 % and 10x below the mesh: {'met' if est <= 0.1 and 10 * est <= mesh else 'missed'}",
            ("metric4", "mesh"),
        ),
    ]
