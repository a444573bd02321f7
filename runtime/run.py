"""``geoswarm simulate``: one swarm run end to end, written to RUNDIR as DESIGN §6.5 says.

RUNDIR is built in a temporary sibling and renamed into place, also when the
run fails midway: then ``summary.json`` has ``"status": "failed"`` and the
error next to what was computed.
"""

from __future__ import annotations

import json
import shutil
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from geoswarm.codegen.folder import read_manifest, source_from_manifest
from geoswarm.codegen.potential import InputError, Potential

from .backend import load
from .clib import NonFiniteError
from .estimate import ESTIMATORS, estimates, statistics
from .numeric_geometry import numeric_F
from .swarm import PAD, SimulationError, SwarmConfig, build_lattice, conjugate_points
from .verify import param_values


_F_CACHE: dict = {}


def _ambient_F(folder: Path, manifest: dict, params: tuple):
    """F as a NumPy evaluator for the ambient estimator (None for a general metric), cached per folder and p."""
    key = (str(folder.resolve()), json.dumps(manifest, sort_keys=True), params)
    if key not in _F_CACHE:
        source = source_from_manifest(manifest)
        _F_CACHE[key] = numeric_F(source, list(params)) if isinstance(source, Potential) else None
    return _F_CACHE[key]


def run_swarm(folder, cfg: SwarmConfig, backend: str = "c", lib=None) -> dict:
    """Simulate and estimate; returns the summary (without writing) plus ``arrays`` for agents.npz.

    Raises :class:`SimulationError` naming agent and time when the run goes non-finite.
    """
    manifest = read_manifest(folder)
    if manifest["dim"] != 2:
        raise InputError(f"the swarm runs on surfaces (n = 2); {manifest['name']} has n = {manifest['dim']}")
    lib = lib or load(folder, backend)
    t0 = time.perf_counter()
    lat = build_lattice(lib, cfg)
    J = cfg.steps
    X = lat.x[PAD:PAD + J + 1]
    try:
        K = lib.call("gaussian_curvature", X.reshape(-1, 2), cfg.params).reshape(X.shape[:2])
    except NonFiniteError as exc:
        j, i = divmod(exc.row, X.shape[1])
        raise SimulationError(f"K is not finite at agent {i}, t = {j * cfg.ts:g}") from None
    F = _ambient_F(Path(folder), manifest, tuple(cfg.params))
    kappa = estimates(lib, lat, cfg.ts, cfg.d, cfg.params, F)
    Jt = lat.J[PAD:PAD + J + 1]
    stats, masks = statistics(kappa, K, Jt)
    conj = conjugate_points(lib, cfg, lat)
    wall = time.perf_counter() - t0
    arrays = {"t": lat.t[PAD:PAD + J + 1], "x": X, "K": K, "J": Jt}
    arrays.update({f"kappa_{k}": np.where(masks[k], kappa[k], np.nan) for k in ESTIMATORS})
    return {"status": "ok", "estimators": stats,
            "conjugate": {"geodesics_with_zero": conj["geodesics_with_zero"], "min_s": conj["min_s"]},
            "roots": conj["roots"], "wall_s": wall, "arrays": arrays, "lattice": lat}


def config_record(folder, cfg: SwarmConfig, backend: str, manifest: dict) -> dict:
    rec = asdict(cfg)
    rec.update({"folder": Path(folder).name, "potential": manifest.get("expression") or manifest.get("metric"),
                "backend": backend, "param_names": [k for k, v in manifest["params"].items() if v is None]})
    return rec


def atomic_run(out, summary: dict, body) -> dict:
    """Build RUNDIR in a temporary sibling and rename it into place, also when ``body(tmp)`` fails midway.

    ``body`` fills ``summary`` (and files in ``tmp``); a user-level error sets
    ``"status": "failed"`` and ``"error"`` next to what was computed.
    """
    out = Path(out)
    if out.exists() and not (out / "summary.json").is_file():
        raise InputError(f"{out} exists and is not a geoswarm run (no summary.json); not replacing it")
    if not out.parent.is_dir():
        raise InputError(f"cannot write {out}: folder {out.parent} does not exist")
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        body(tmp)
        summary["status"] = "ok"
    except (SimulationError, InputError, NonFiniteError, ValueError) as exc:
        summary["status"], summary["error"] = "failed", str(exc)
    finally:
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2, default=float) + "\n")
        if out.exists():
            shutil.rmtree(out)
        tmp.rename(out)
    return summary


def simulate(folder, cfg: SwarmConfig, out, backend: str = "c", plot: bool = True) -> dict:
    """Run and write ``out/summary.json``, ``out/agents.npz`` and ``out/formation.png``; returns the summary."""
    manifest = read_manifest(folder)
    summary = {"status": "failed", "config": config_record(folder, cfg, backend, manifest), "estimators": {},
               "conjugate": None, "wall_s": None}

    def body(tmp: Path) -> None:
        cfg.validate()
        result = run_swarm(folder, cfg, backend)
        arrays = result.pop("arrays")
        for key in ("lattice", "roots", "status"):
            result.pop(key)
        summary.update(result)
        np.savez_compressed(tmp / "agents.npz", **arrays)
        if plot:
            from .plots import formation_figure
            formation_figure(arrays, tmp / "formation.png", title=f"{manifest['name']}: {summary['config']['potential']}")
    return atomic_run(out, summary, body)


def config_from_args(args, manifest: dict) -> SwarmConfig:
    """SwarmConfig from CLI arguments; head components and parameters go through the whitelist parser."""
    from geoswarm.codegen.parser import parse_number

    head = [float(parse_number(v)) for v in args.head.split(",")]
    given = {}
    for item in args.param or []:
        name, _, value = item.partition("=")
        if not value:
            raise InputError(f"--param {item!r}: expected NAME=VALUE")
        given[name.strip()] = float(parse_number(value))
    return SwarmConfig(head=tuple(head), followers=args.followers, d=float(parse_number(args.d)),
                       ts=float(parse_number(args.ts)), T=float(parse_number(args.T)), side=args.side,
                       step=float(parse_number(args.step)), reference=args.reference,
                       params=param_values(manifest, given))


def format_summary(summary: dict) -> str:
    """Estimator statistics as a table, then the conjugate-point line."""
    lines = [f"{'estimator':14} {'mean %':>9} {'median %':>9} {'p90 %':>9} {'max %':>9} {'kept':>6} {'lost@conj':>9}"]
    fmt = lambda v: f"{v:9.3g}" if v is not None else f"{'-':>9}"  # noqa: E731
    for name, st in summary["estimators"].items():
        lines.append(f"{name:14} {fmt(st['mean_pct'])} {fmt(st['median_pct'])} {fmt(st['p90_pct'])} "
                     f"{fmt(st['max_pct'])} {st['n_kept']:6d} {st['n_lost_conjugate']:9d}")
    c = summary["conjugate"]
    lines.append(f"conjugate points: {c['geodesics_with_zero']} orthogonal geodesics with a zero of J"
                 + (f", first at s = {c['min_s']:.4f}" if c["min_s"] is not None else ""))
    lines.append(f"wall time {summary['wall_s']:.3f} s")
    return "\n".join(lines)
