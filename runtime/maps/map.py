"""``geoswarm map``: many passes of the swarm over a region, pooled and reconstructed on a grid, against the
exact K of the generated code and the mesh angle defect of the same agent positions (docs/maps.md)."""

from __future__ import annotations

import importlib
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from geoswarm.codegen.errors import GeoswarmError, InputError, NonFiniteError, SimulationError
from geoswarm.codegen.manifest import Manifest
from geoswarm.runtime.backends import Backend
from geoswarm.runtime.folder import Folder, open_folder
from geoswarm.runtime.rundir import check_run_target, write_run
from geoswarm.runtime.swarm import SwarmConfig
from geoswarm.runtime.swarm.estimators import MIN_FOLLOWERS, applicable

from .config import JET, MapConfig
from .parallel import run_blocks
from .passes import PassConfig, PassResult, run_pass
from .pooled import jet_map
from .reconstruct import reconstruct_passes, scaled_error
from .region import crossing_time, plan_passes
from .results import MapErrors, MapSummary, MethodError

RECONSTRUCT_IMPORTS = ("matplotlib.tri", "scipy.interpolate")  # what the reconstructions import when first run


def check_folder(manifest: Manifest) -> None:
    """Refuse a folder that is no graph surface F(x, y) (its mesh anchor is the surface (x, F(x)))."""
    if manifest.dim != 2 or not manifest.riemannian or manifest.expression is None:
        raise InputError(f"a curvature map needs a graph potential F(x, y); {manifest.name} is not one")


def plan(lib: Backend, cfg: MapConfig) -> list[SwarmConfig]:
    """The passes as swarm runs, each checked as ``simulate`` would check it (docs/maps.md)."""

    def metric(X: np.ndarray) -> np.ndarray:
        try:
            return lib.call("metric", X, cfg.params)
        except NonFiniteError as exc:  # the planner samples each pass's whole strip, beyond the region too
            x, y = (float(v) for v in X[exc.row])
            r = cfg.region
            raise InputError(
                f"region [{r.x0:g}, {r.x1:g}] × [{r.y0:g}, {r.y1:g}]: a pass's strip of {cfg.followers} followers "
                f"at d = {cfg.d:g} reaches ({x:.3g}, {y:.3g}), where g is not finite (F is not real there); choose "
                "a smaller region, fewer --followers or a smaller --d",
                param="region",
            ) from None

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
            noise_height=cfg.noise_height,
            noise_seed=cfg.seed * 100_003 + index,
        )
        run.validate()
        runs.append(run)
    return runs


def run_passes(
    lib: Backend,
    runs: list[SwarmConfig],
    methods: list[str],
    workers: int | None,
    scheduler: str | None,
    progress: bool,
) -> list[PassResult]:
    """Every pass here on ``lib``, on local workers (the forked pool the jet's blocks use next:
    :func:`~.parallel.run_blocks`, the loaded library inherited) or on the engine's cluster at ``scheduler``;
    a failed pass fails the map."""
    from geoswarm.runtime import cluster
    from geoswarm.runtime.engine import execute, runs_of
    from geoswarm.runtime.progress import bar

    address = cluster.running_address() if scheduler == cluster.AUTO else scheduler
    configs = [PassConfig(r, tuple(methods)) for r in runs]
    if address is None and (workers != 0 or scheduler == cluster.AUTO):  # auto without a cluster: local
        local = None if workers == 0 else workers
        _LIBS[lib.handle.path] = lib  # forked workers inherit it, loaded
        with bar(len(configs), "map", progress, "pass") as pb:
            done = run_blocks(pass_job, configs, lib.handle, local, None, "the map's passes", lambda d: pb.update())
        return [_passed(i, configs[i], d.value) for i, d in enumerate(done)]
    items = list(runs_of(lib.handle, configs))
    results: dict[int, PassResult] = {}
    with (
        execute(items, run_pass, workers, address, libs=[lib]) as done_runs,
        bar(len(items), "map", progress, "pass") as pb,
    ):
        for run, outcome in done_runs:
            results[run.tag] = _passed(run.tag, run.config, outcome.value, outcome.error)
            pb.update()
    return [results[i] for i in range(len(items))]


_LIBS: dict[Path, Backend] = {}  # the map's loaded library, per process (a forked worker inherits it)


def pass_job(pc: PassConfig, folder: Folder) -> PassResult | str:
    """One pass on a pool worker, on the library of ``folder`` (inherited, or loaded here once); a pass that
    fails is its one-line error, as the engine's outcome would be."""
    from geoswarm.runtime.backends import load

    try:
        if folder.path not in _LIBS:
            _LIBS[folder.path] = load(folder)
        return run_pass(_LIBS[folder.path], pc)
    except GeoswarmError as exc:
        return str(exc).splitlines()[0]


def _passed(tag: int, pc: PassConfig, value: PassResult | str | None, error: str = "") -> PassResult:
    if isinstance(value, PassResult):
        return value
    head = ", ".join(f"{v:g}" for v in pc.run.head)
    raise SimulationError(f"pass {tag} (head {head}, {pc.run.side}): {value if isinstance(value, str) else error}")


def per_pass(results: list[PassResult], name: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each pass's points and values of one method (an estimator, or ``mesh``)."""
    return [(r.x, r.k[name]) for r in results]


def assemble(
    lib: Backend,
    cfg: MapConfig,
    results: list[PassResult],
    progress: bool = False,
    workers: int | None = 0,
    scheduler: str | None = None,
) -> tuple[dict[str, np.ndarray], MapErrors]:
    """The grid: exact K from the generated code, each method's reconstruction (the arrays of map.npz), the
    jet's K and error bar from every pass's samples pooled (its blocks on ``workers`` or the cluster at
    ``scheduler``, as the passes), and each method's errors against K."""
    gx, gy = cfg.region.grid(cfg.grid)
    X, Y = np.meshgrid(gx, gy)
    K = lib.call("gaussian_curvature", np.column_stack([X.ravel(), Y.ravel()]), cfg.params).reshape(X.shape)
    kmax = float(np.max(np.abs(K)))
    radius = 1.5 * max(cfg.d, cfg.ts)
    arrays: dict[str, np.ndarray] = {"x": gx, "y": gy, "K": K}
    errors: dict[str, MethodError] = {}
    for module in RECONSTRUCT_IMPORTS:  # once here, before workers fork: not once in each of them
        importlib.import_module(module)
    names = [n for n in [*cfg.methods(), "mesh"] if n != JET]
    parts = {name: per_pass(results, name) for name in names}
    jet = jet_map(
        [r.samples for r in results],
        gx,
        gy,
        (cfg.noise_pos, cfg.sigma_height),
        cfg.jet_radius,
        cfg.jet_degree,
        progress=progress,
        workers=workers,
        scheduler=scheduler,
        beside=[(reconstruct_passes, (parts[n], gx, gy, radius, cfg.method)) for n in names],
    )
    grids = dict(zip(names, jet.beside, strict=True))  # each method's reconstruction, beside the jet's blocks
    for name in [*cfg.methods(), "mesh"]:
        if name == JET:
            arrays[f"K_{JET}"], arrays[f"E_{JET}"] = jet.K, jet.E
            stats = scaled_error(jet.K, K, kmax, jet.E)
            errors[name] = MethodError(**stats, points=jet.choice.samples)
            continue
        arrays[f"K_{name}"] = grids[name]
        points = sum(int(np.isfinite(v).sum()) for _, v in parts[name])
        errors[name] = MethodError(**scaled_error(arrays[f"K_{name}"], K, kmax), points=points)
    arrays["covered"] = np.isfinite(arrays[f"K_{cfg.estimator}"])
    mesh = errors.pop("mesh")
    return arrays, MapErrors(errors, mesh, errors[cfg.estimator].coverage, kmax, jet.choice)


def no_estimate_reason(cfg: MapConfig, arrays: dict[str, np.ndarray], errors: MapErrors) -> str | None:
    """Why the map has no estimate, in one line, or None: K ≡ 0 on the grid (a plane: no scaled error exists;
    the line gives the largest |κ̂| of the chosen estimator instead), or the chosen estimator covers no cell."""
    name = cfg.estimator
    if errors.max_abs_K == 0:
        values = np.abs(arrays[f"K_{name}"][np.isfinite(arrays[f"K_{name}"])])
        largest = f"{float(values.max()):.2g}" if values.size else "none (it covers no cell)"
        return (
            "K = 0 on every cell of the grid (a flat surface): the scaled error |κ̂ − K| / max|K| is undefined; "
            f"the largest |κ̂| of {name} is {largest}"
        )
    if errors.coverage == 0:
        if not applicable(name, cfg.followers):
            return f"{name} covers no cell: its stencil needs at least {MIN_FOLLOWERS[name]} followers (--followers)"
        return f"{name} covers no cell of the grid: no pass kept a point of it"
    return None


def curvature_map(
    folder: str | Path | Folder,
    cfg: MapConfig,
    out: str | Path,
    workers: int | None = 0,
    scheduler: str | None = None,
    progress: bool = True,
    force: bool = False,
) -> MapSummary:
    """Write ``out/map.npz``, ``out/map.png`` and ``out/summary.json`` (docs/maps.md); returns the summary.

    ``folder`` is a handle of :func:`~geoswarm.runtime.folder.open_folder` (a path is opened here, refused
    when modified). The scaled error of every method is ``100·|κ̂ − K| / max_region |K|`` over its covered
    cells (K changes sign, so an error relative to K is undefined at its zeros), K from the generated code
    on the same grid.
    """
    from geoswarm.runtime.backends import load

    handle = open_folder(folder)
    manifest = handle.manifest
    check_folder(manifest)
    cfg.validate()
    check_run_target(out, force)
    lib = load(handle)
    runs = plan(lib, cfg)
    config = {
        **asdict(cfg),
        "region": cfg.region.record(),
        "folder": handle.path.name,
        "passes": len(runs),
        "T": runs[0].T,
        "potential": manifest.expression,
    }
    record = MapSummary(config).to_json()
    done: list[MapSummary] = []

    def body(tmp: Path) -> str | None:
        t0 = time.perf_counter()
        results = run_passes(lib, runs, cfg.pass_methods(), workers, scheduler, progress)
        arrays, errors = assemble(lib, cfg, results, progress, workers, scheduler)
        reason = no_estimate_reason(cfg, arrays, errors)
        status = "no_estimate" if reason else "ok"
        done.append(MapSummary(config, errors, wall_s=time.perf_counter() - t0, status=status, reason=reason))
        record.update(done[0].to_json())
        saved: dict[str, Any] = arrays
        np.savez_compressed(tmp / "map.npz", **saved)
        from .plot import map_figure, map_title

        title = map_title(manifest.name, manifest.expression or "", cfg, list(manifest.runtime_params))
        with np.errstate(divide="ignore", invalid="ignore"):  # K ≡ 0: the error panels have no scale (reason)
            map_figure(arrays, cfg.estimator, tmp / "map.png", title, errors)
        return None if reason is None else status

    write_run(out, record, body, force)
    made = done[0] if done else MapSummary(config)
    return replace(made, status=record["status"], error=record.get("error"), reason=record.get("reason"))
