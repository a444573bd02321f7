"""``geoswarm bench``: medians measured side by side with the baselines an expert would use."""

from __future__ import annotations

from collections.abc import Callable

from .codegen import bench_c, bench_codegen, bench_generate
from .core import BenchResult, Row, row
from .dmd import bench_dmd
from .kernel import bench_kernel
from .m4 import bench_m4
from .maps import bench_map
from .metrics import bench_metrics
from .runtime import bench_swarm, bench_verify
from .sensing import bench_sensing
from .startup import bench_startup
from .sweep import bench_sweep

SECTIONS: dict[str, Callable[[], list[Row]]] = {
    "codegen": bench_codegen,
    "c": bench_c,
    "kernel": bench_kernel,
    "generate": bench_generate,
    "m4": bench_m4,
    "metrics": bench_metrics,
    "sweep": bench_sweep,
    "map": bench_map,
    "verify": bench_verify,
    "swarm": bench_swarm,
    "dmd": bench_dmd,
    "sensing": bench_sensing,
    "startup": bench_startup,
}

__all__ = [
    "SECTIONS",
    "BenchResult",
    "Row",
    "bench_c",
    "bench_codegen",
    "bench_dmd",
    "bench_generate",
    "bench_kernel",
    "bench_m4",
    "bench_map",
    "bench_metrics",
    "bench_sensing",
    "bench_startup",
    "bench_swarm",
    "bench_sweep",
    "bench_verify",
    "row",
    "run_bench",
]


def run_bench(section: str = "all", progress: bool = True) -> BenchResult:
    """Run one section (or all of them, in order) and return its rows."""
    from geoswarm.runtime.progress import bar

    names = list(SECTIONS) if section == "all" else [section]
    rows: list[Row] = []
    with bar(len(names), "bench", progress, unit="section") as pb:
        for name in names:
            pb.set_postfix_str(name)
            rows += SECTIONS[name]()
            pb.update()
    return BenchResult(tuple(rows))
