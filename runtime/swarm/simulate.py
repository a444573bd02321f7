"""``geoswarm simulate``: one swarm run end to end, written to RUNDIR (docs/swarm.md, docs/cli.md).

RUNDIR is built in a temporary sibling and renamed into place, also when the
run fails midway: then ``summary.json`` has ``"status": "failed"`` and the
error next to what was computed.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from geoswarm.codegen.errors import InputError, NonFiniteError, SimulationError
from geoswarm.codegen.manifest import Manifest
from geoswarm.runtime.backends import Backend, load
from geoswarm.runtime.backends.source import potential_function
from geoswarm.runtime.rundir import check_run_target, write_run

from .config import PAD, SwarmConfig, run_record
from .estimators import ESTIMATORS, estimates, position_noise, statistics
from .lattice import Brackets, build_lattice, conjugate_points, head

BLOCK_AGENT_STEPS = 2**16  # agent-steps per block of communication times: bounds a run's working memory


def _check_surface(manifest: Manifest) -> None:
    if manifest.dim != 2:
        raise InputError(f"the swarm runs on surfaces (n = 2); {manifest.name} has n = {manifest.dim}")
    if not manifest.riemannian:
        raise InputError(
            f"the swarm needs a Riemannian surface; {manifest.name} has signature {tuple(manifest.signature)}"
        )


def run_swarm(
    folder: str | Path,
    cfg: SwarmConfig,
    backend: str = "c",
    lib: Backend | None = None,
    allow_modified: bool = False,
    mask: bool = True,
) -> dict[str, Any]:
    """Simulate and estimate; returns the summary (without writing) plus ``arrays`` for agents.npz.

    The orthogonal geodesics of different times are independent, so the lattice is built, estimated and
    dropped in blocks of communication times (each with the PAD times its stencils need on both sides):
    a run holds its outputs (x, K, J and seven estimates, 88 B per agent-step) and one block.
    With ``cfg.noise_pos`` the estimators see measured (noisy) positions, the exact K and J the true ones.
    ``mask=False`` leaves every estimate in ``arrays`` (a map selects its own points).
    Raises :class:`SimulationError` naming agent and time when the run goes non-finite.
    """
    manifest = lib.manifest if lib is not None else Manifest.read(folder)
    _check_surface(manifest)
    cfg.validate()
    lib = lib or load(folder, backend, allow_modified=allow_modified)
    t0 = time.perf_counter()
    heads = head(lib, cfg)
    J, N = cfg.steps, cfg.followers
    X = np.empty((J + 1, N + 1, 2))
    K, Jt = np.empty((J + 1, N + 1)), np.empty((J + 1, N + 1))
    kappa = {k: np.empty((J + 1, N + 1)) for k in ESTIMATORS}
    F = potential_function(manifest, cfg.params, lib)
    block = max(32, BLOCK_AGENT_STEPS // (N + 1))
    found = []
    for b0 in range(0, J + 1, block):
        b1 = min(J + 1, b0 + block)
        lat = build_lattice(lib, cfg, heads, slice(b0, b1 + 2 * PAD))
        X[b0:b1], Jt[b0:b1] = lat.x[PAD:-PAD], lat.J[PAD:-PAD]
        try:
            K[b0:b1] = lib.call("gaussian_curvature", X[b0:b1].reshape(-1, 2), cfg.params).reshape(b1 - b0, N + 1)
        except NonFiniteError as exc:
            j, i = divmod(exc.row, N + 1)
            raise SimulationError(f"K is not finite at agent {i}, t = {(b0 + j) * cfg.ts:g}") from None
        noise = position_noise(lat.x.shape, b0, cfg.noise_pos, cfg.noise_seed) if cfg.noise_pos else None
        seen = replace(lat, x=lat.x + noise[..., :2]) if noise is not None else lat
        height = noise[..., 2] if noise is not None else None
        for k, v in estimates(lib, seen, cfg.ts, cfg.d, cfg.params, F, height).items():
            kappa[k][b0:b1] = v
        found.append(Brackets.of(lat, PAD, b1 - b0, offset=b0))
        del lat
    stats, masks = statistics(kappa, K, Jt)
    conj = conjugate_points(lib, cfg, Brackets.join(found))
    wall = time.perf_counter() - t0
    for k in ESTIMATORS if mask else ():  # in place: a masked copy of each would double the estimates' memory
        kappa[k][~masks.pop(k)] = np.nan
    arrays = {"t": heads[0][PAD : PAD + J + 1], "x": X, "K": K, "J": Jt}
    arrays.update({f"kappa_{k}": kappa[k] for k in ESTIMATORS})
    return {
        "status": "ok",
        "estimators": stats,
        "conjugate": {"geodesics_with_zero": conj["geodesics_with_zero"], "min_s": conj["min_s"]},
        "roots": conj["roots"],
        "wall_s": wall,
        "arrays": arrays,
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
        for key in ("roots", "status"):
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
