"""``geoswarm simulate``: one swarm run end to end, written to RUNDIR (docs/swarm.md, docs/cli.md).

RUNDIR is built in a temporary sibling and renamed into place, also when the
run fails midway: then ``summary.json`` has ``"status": "failed"`` and the
error next to what was computed.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from geoswarm.codegen.errors import InputError, NonFiniteError, SimulationError
from geoswarm.codegen.manifest import Manifest
from geoswarm.runtime.backends import Backend, load
from geoswarm.runtime.backends.source import potential_function
from geoswarm.runtime.rundir import check_run_target, write_run

from .config import PAD, SwarmConfig, run_record
from .estimators import ESTIMATORS, estimates, statistics
from .lattice import build_lattice, conjugate_points


def run_swarm(
    folder: str | Path, cfg: SwarmConfig, backend: str = "c", lib: Backend | None = None, allow_modified: bool = False
) -> dict[str, Any]:
    """Simulate and estimate; returns the summary (without writing) plus ``arrays`` for agents.npz.

    Raises :class:`SimulationError` naming agent and time when the run goes non-finite.
    """
    manifest = lib.manifest if lib is not None else Manifest.read(folder)
    if manifest.dim != 2:
        raise InputError(f"the swarm runs on surfaces (n = 2); {manifest.name} has n = {manifest.dim}")
    if not manifest.riemannian:
        raise InputError(
            f"the swarm needs a Riemannian surface; {manifest.name} has signature {tuple(manifest.signature)}"
        )
    cfg.validate()
    lib = lib or load(folder, backend, allow_modified=allow_modified)
    t0 = time.perf_counter()
    lat = build_lattice(lib, cfg)
    J = cfg.steps
    X = lat.x[PAD : PAD + J + 1]
    try:
        K = lib.call("gaussian_curvature", X.reshape(-1, 2), cfg.params).reshape(X.shape[:2])
    except NonFiniteError as exc:
        j, i = divmod(exc.row, X.shape[1])
        raise SimulationError(f"K is not finite at agent {i}, t = {j * cfg.ts:g}") from None
    F = potential_function(manifest, cfg.params, lib)
    kappa = estimates(lib, lat, cfg.ts, cfg.d, cfg.params, F)
    Jt = lat.J[PAD : PAD + J + 1]
    stats, masks = statistics(kappa, K, Jt)
    conj = conjugate_points(lib, cfg, lat)
    wall = time.perf_counter() - t0
    arrays = {"t": lat.t[PAD : PAD + J + 1], "x": X, "K": K, "J": Jt}
    arrays.update({f"kappa_{k}": np.where(masks[k], kappa[k], np.nan) for k in ESTIMATORS})
    return {
        "status": "ok",
        "estimators": stats,
        "conjugate": {"geodesics_with_zero": conj["geodesics_with_zero"], "min_s": conj["min_s"]},
        "roots": conj["roots"],
        "wall_s": wall,
        "arrays": arrays,
        "lattice": lat,
    }


def simulate(
    folder: str | Path,
    cfg: SwarmConfig,
    out: str | Path,
    backend: str = "c",
    plot: bool = True,
    force: bool = False,
    allow_modified: bool = False,
    compress: bool = True,
) -> dict[str, Any]:
    """Run and write ``out/summary.json``, ``out/agents.npz`` (``compress``ed or plain) and ``out/formation.png``
    (unless not ``plot``); returns the summary.

    Every parameter and the output folder are checked before the filesystem is
    touched; an existing ``out`` is replaced only with ``force``.
    """
    manifest = Manifest.read(folder)
    cfg.validate()
    check_run_target(out, force)
    summary: dict[str, Any] = {
        "status": "failed",
        "config": run_record(folder, cfg, backend, manifest),
        "estimators": {},
        "conjugate": None,
        "wall_s": None,
    }

    def body(tmp: Path) -> None:
        result = run_swarm(folder, cfg, backend, allow_modified=allow_modified)
        arrays = result.pop("arrays")
        for key in ("lattice", "roots", "status"):
            result.pop(key)
        summary.update(result)
        (np.savez_compressed if compress else np.savez)(tmp / "agents.npz", **arrays)
        if plot:
            from geoswarm.runtime.plots import formation_figure

            formation_figure(arrays, tmp / "formation.png", title=f"{manifest.name}: {summary['config']['potential']}")

    return write_run(out, summary, body, force)


def format_summary(summary: dict[str, Any]) -> str:
    """Estimator statistics as a table, then the conjugate-point line."""
    lines = [f"{'estimator':14} {'mean %':>9} {'median %':>9} {'p90 %':>9} {'max %':>9} {'kept':>6} {'lost@conj':>9}"]

    def fmt(v: float | None) -> str:
        return f"{v:9.3g}" if v is not None else f"{'-':>9}"

    for name, st in summary["estimators"].items():
        lines.append(
            f"{name:14} {fmt(st['mean_pct'])} {fmt(st['median_pct'])} {fmt(st['p90_pct'])} "
            f"{fmt(st['max_pct'])} {st['n_kept']:6d} {st['n_lost_conjugate']:9d}"
        )
    c = summary["conjugate"]
    lines.append(
        f"conjugate points: {c['geodesics_with_zero']} orthogonal geodesics with a zero of J"
        + (f", first at s = {c['min_s']:.4f}" if c["min_s"] is not None else "")
    )
    lines.append(f"wall time {summary['wall_s']:.3f} s")
    return "\n".join(lines)
