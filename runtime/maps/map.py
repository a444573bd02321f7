"""``geoswarm map``: many passes of the swarm over a region, pooled and reconstructed on a grid, against the
exact K of the generated code and the mesh angle defect of the same agent positions (docs/maps.md)."""

from __future__ import annotations

import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from geoswarm.codegen.errors import InputError, SimulationError
from geoswarm.codegen.manifest import Manifest
from geoswarm.runtime.rundir import check_run_target, write_run
from geoswarm.runtime.swarm import SwarmConfig

from .config import MapConfig
from .passes import run_pass
from .reconstruct import reconstruct_passes, scaled_error
from .region import crossing_time, plan_passes


def check_folder(manifest: Manifest) -> None:
    """Refuse a folder that is no graph surface F(x, y) (its mesh anchor is the surface (x, F(x)))."""
    if manifest.dim != 2 or not manifest.riemannian or manifest.expression is None:
        raise InputError(f"a curvature map needs a graph potential F(x, y); {manifest.name} is not one")


def plan(lib: Any, cfg: MapConfig) -> list[SwarmConfig]:
    """The passes as swarm runs, each checked as ``simulate`` would check it (docs/maps.md)."""
    metric = lambda X: lib.call("metric", X, cfg.params)  # noqa: E731
    heads = plan_passes(cfg.region, cfg.followers, cfg.d, cfg.passes, metric)
    T = cfg.T
    if T is None:
        T = cfg.ts * np.ceil((crossing_time(metric, cfg.region, [h for h, _ in heads]) + cfg.ts) / cfg.ts)
    runs = []
    for index, (head, side) in enumerate(heads):
        run = SwarmConfig(
            head=tuple(head),
            followers=cfg.followers,
            d=cfg.d,
            ts=cfg.ts,
            T=float(T),
            side=side,
            step=cfg.step,
            params=list(cfg.params),
            noise_pos=cfg.noise_pos,
            noise_seed=cfg.seed * 100_003 + index,
        )
        run.validate()
        runs.append(run)
    return runs


def run_passes(
    folder: Path,
    runs: list[SwarmConfig],
    methods: list[str],
    workers: int | None,
    scheduler: str | None,
    progress: bool,
) -> list[dict[str, Any]]:
    """Every pass on the sweep engine (serially, on local workers or a cluster); a failed pass fails the map."""
    from geoswarm.runtime.progress import bar
    from geoswarm.runtime.sweep import Cell, Spec, execute

    spec = Spec("map", (str(folder),), {}, {})
    cells = [Cell(i, str(folder), {**asdict(r), "methods": methods}, f"pass-{i}") for i, r in enumerate(runs)]
    results: dict[int, dict[str, Any]] = {}
    with (
        execute(spec, cells, workers, scheduler, task=run_pass) as done,
        bar(len(cells), "map", progress, "pass") as pb,
    ):
        for cell, row in done:
            if row["status"] != "ok":
                head = ", ".join(f"{v:g}" for v in cell.params["head"])
                raise SimulationError(f"pass {cell.index} (head {head}, {cell.params['side']}): {row['error']}")
            results[cell.index] = row
            pb.update()
    return [results[i] for i in range(len(cells))]


def per_pass(results: list[dict[str, Any]], name: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each pass's points and values of one method (an estimator, or ``mesh``)."""
    return [(r["x"], r[f"k_{name}"]) for r in results]


def assemble(lib: Any, cfg: MapConfig, results: list[dict[str, Any]], summary: dict[str, Any]) -> dict[str, Any]:
    """The grid: exact K from the generated code, each method's reconstruction, its errors into ``summary``."""
    gx, gy = cfg.region.grid(cfg.grid)
    X, Y = np.meshgrid(gx, gy)
    K = lib.call("gaussian_curvature", np.column_stack([X.ravel(), Y.ravel()]), cfg.params).reshape(X.shape)
    kmax = float(np.max(np.abs(K)))
    radius = 1.5 * max(cfg.d, cfg.ts)
    arrays: dict[str, Any] = {"x": gx, "y": gy, "K": K}
    for name in [*cfg.methods(), "mesh"]:
        parts = per_pass(results, name)
        arrays[f"K_{name}"] = reconstruct_passes(parts, gx, gy, radius, cfg.method)
        points = sum(int(np.isfinite(v).sum()) for _, v in parts)
        stats = {**scaled_error(arrays[f"K_{name}"], K, kmax), "points": points}
        if name == "mesh":
            summary["mesh"] = stats
        else:
            summary["estimators"][name] = stats
    arrays["covered"] = np.isfinite(arrays[f"K_{cfg.estimator}"])
    summary["coverage"] = summary["estimators"][cfg.estimator]["coverage"]
    summary["max_abs_K"] = kmax
    return arrays


def curvature_map(
    folder: str | Path,
    cfg: MapConfig,
    out: str | Path,
    workers: int | None = 0,
    scheduler: str | None = None,
    progress: bool = True,
    force: bool = False,
) -> dict[str, Any]:
    """Write ``out/map.npz``, ``out/map.png`` and ``out/summary.json`` (docs/maps.md); returns the summary.

    The scaled error of every method is ``100·|κ̂ − K| / max_region |K|`` over its covered cells (K changes
    sign, so an error relative to K is undefined at its zeros), K from the generated code on the same grid.
    """
    from geoswarm.runtime.backends import load

    folder = Path(folder)
    manifest = Manifest.read(folder)
    check_folder(manifest)
    cfg.validate()
    check_run_target(out, force)
    lib = load(folder)
    runs = plan(lib, cfg)
    record = {
        **asdict(cfg),
        "region": cfg.region.record(),
        "folder": folder.name,
        "passes": len(runs),
        "T": runs[0].T,
        "potential": manifest.expression,
    }
    summary: dict[str, Any] = {
        "status": "failed",
        "config": record,
        "coverage": None,
        "estimators": {},
        "mesh": None,
        "wall_s": None,
    }

    def body(tmp: Path) -> None:
        t0 = time.perf_counter()
        results = run_passes(folder, runs, cfg.methods(), workers, scheduler, progress)
        arrays = assemble(lib, cfg, results, summary)
        summary["wall_s"] = time.perf_counter() - t0
        np.savez_compressed(tmp / "map.npz", **arrays)
        from .plot import map_figure

        map_figure(arrays, cfg.estimator, tmp / "map.png", f"{manifest.name}: {manifest.expression}", summary)

    return write_run(out, summary, body, force)


def format_map(summary: dict[str, Any]) -> str:
    """The map's errors as a table (what ``geoswarm map`` prints)."""
    lines = [
        f"coverage {100 * summary['coverage']:.1f} % of {summary['config']['grid']}² cells, "
        f"{summary['config']['passes']} passes"
    ]
    lines.append(f"{'method':14} {'median %':>10} {'p90 %':>10} {'coverage':>9}  (scaled error |κ̂ − K| / max|K|)")
    rows = {**summary["estimators"], "mesh": summary["mesh"]}
    for name, st in rows.items():
        lines.append(
            f"{name:14} {st['median_scaled_pct']:10.4g} {st['p90_scaled_pct']:10.4g} {100 * st['coverage']:8.1f}%"
        )
    lines.append(f"wall time {summary['wall_s']:.2f} s")
    return "\n".join(lines)
