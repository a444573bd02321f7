"""``geoswarm simulate``: one swarm run end to end, written to RUNDIR (docs/swarm.md, docs/cli.md).

RUNDIR is built in a temporary sibling and renamed into place, also when the
run fails midway: then ``summary.json`` has ``"status": "failed"`` and the
error next to what was computed.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from geoswarm.codegen.errors import InputError, NonFiniteError, SimulationError
from geoswarm.codegen.manifest import Manifest
from geoswarm.runtime.backends import Backend, load
from geoswarm.runtime.backends.source import potential_function
from geoswarm.runtime.folder import Folder, open_folder
from geoswarm.runtime.progress import bar as progress_bar
from geoswarm.runtime.rundir import check_run_target, write_run

from .blas import one_blas_thread
from .config import PAD, SwarmConfig, run_record
from .errorbars import stencil_error_bars
from .estimators import (
    ESTIMATORS,
    WITH_ERROR_BAR,
    applicable,
    estimates,
    no_estimate_reason,
    position_noise,
    statistics,
)
from .guards import check_head_start
from .lattice import Brackets, build_lattice, conjugate_points, head
from .results import Conjugate, SimulateSummary, SwarmResult
from .rowfiles import RowStore, set_where, write_npz
from .sensed import jet_on_lattice, measured_points, narrow_reason

BLOCK_AGENT_STEPS = 2**16  # agent-steps per block of communication times: bounds a run's working memory


def _check_surface(manifest: Manifest) -> None:
    if manifest.dim != 2:
        raise InputError(f"the swarm runs on surfaces (n = 2); {manifest.name} has n = {manifest.dim}")
    if not manifest.riemannian:
        raise InputError(
            f"the swarm needs a Riemannian surface; {manifest.name} has signature {tuple(manifest.signature)}"
        )


def run_swarm(lib: Backend, cfg: SwarmConfig, mask: bool = True, jet: bool = False, threads: int = 1) -> SwarmResult:
    """Simulate and estimate on the loaded folder ``lib``; returns the statistics and the arrays of agents.npz.

    The orthogonal geodesics of different times are independent, so the lattice is built, estimated and
    dropped in blocks of communication times (each with the PAD times its stencils need on both sides):
    a run holds its outputs (x, K, J, the estimates and their error bars) and one block; ``jet`` then pools
    the measured points of the whole run when asked (``jet=True``, as ``simulate`` and a sweep's simulate
    cells do; swarm/sensed.py): otherwise, or on a folder without a potential, it is NaN, its statistics
    None (a map's passes, the benchmarks and the paper's Figs. 1–8 do not pay for it).
    With ``cfg.noise_pos`` the estimators see measured (noisy) positions, the exact K and J the true ones.
    ``mask=False`` leaves every estimate in ``arrays`` (a map selects its own points).
    Raises :class:`SimulationError` naming agent and time when the run goes non-finite, leaves the declared
    domain, reaches a point where g is no metric or loses unit speed (swarm/guards.py), and an
    :class:`InputError` naming ``head`` when the head starts there. ``reason`` in the result says why an
    estimator kept no point (status ``no_estimate``).
    ``threads`` blocks of communication times are stepped at once (the outputs do not depend on it).
    """
    cfg.validate()
    with one_blas_thread():
        return _run(lib, cfg, mask, jet, threads=threads)


@dataclass(frozen=True)
class _Outputs:
    """The run's arrays [j, agent, …] that the blocks of communication times fill, each its own rows."""

    X: np.ndarray
    K: np.ndarray
    J: np.ndarray
    kappa: dict[str, np.ndarray]
    errors: dict[str, np.ndarray]
    points: np.ndarray | None


def usable_cores() -> int:
    """The cores this process may run on (its affinity mask: a taskset or a container's cpuset), at least 1;
    ``GEOSWARM_THREADS`` overrides it. The thread count never changes a run's numbers (:func:`_lattice_blocks`)."""
    env = os.environ.get("GEOSWARM_THREADS", "").strip()
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            raise InputError(f"GEOSWARM_THREADS must be a whole number of threads (got {env!r})") from None
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # no affinity masks on this platform
        return max(1, os.cpu_count() or 1)


def _block(
    lib: Backend, cfg: SwarmConfig, heads: tuple[np.ndarray, np.ndarray], F: Any, out: _Outputs, b0: int, b1: int
) -> Brackets:
    """Build, estimate and drop the communication times b0 … b1 − 1 (with the PAD times their stencils need),
    writing their rows of ``out``; returns their brackets. A pure function of the rows: blocks run in any
    order, on any thread, with the same numbers."""
    N = cfg.followers
    lat = build_lattice(lib, cfg, heads, slice(b0, b1 + 2 * PAD))
    X = out.X[b0:b1]
    X[...], out.J[b0:b1] = lat.x[PAD:-PAD], lat.J[PAD:-PAD]
    try:
        out.K[b0:b1] = lib.call("gaussian_curvature", X.reshape(-1, 2), cfg.params).reshape(b1 - b0, N + 1)
    except NonFiniteError as exc:
        j, i = divmod(exc.row, N + 1)
        raise SimulationError(f"K is not finite at agent {i}, t = {(b0 + j) * cfg.ts:g}") from None
    noise = position_noise(lat.x.shape, b0, cfg.noise_pos, cfg.noise_seed, cfg.sigma_height) if cfg.noisy else None
    seen = replace(lat, x=lat.x + noise[..., :2]) if noise is not None else lat
    height = noise[..., 2] if noise is not None else None
    block_kappa = estimates(lib, seen, cfg.ts, cfg.d, cfg.params, F, height)
    for k, v in block_kappa.items():
        out.kappa[k][b0:b1] = v
    bars = stencil_error_bars(lib, seen, cfg.ts, cfg.d, cfg.params, block_kappa, cfg.noise_pos)
    for k, v in bars.items():
        out.errors[k][b0:b1] = v
    if out.points is not None and F is not None:
        inner = noise[PAD:-PAD] if noise is not None else None
        out.points[b0:b1] = measured_points(X, F, inner)
    return Brackets.of(lat, PAD, b1 - b0, offset=b0)


def _lattice_blocks(
    lib: Backend,
    cfg: SwarmConfig,
    heads: tuple[np.ndarray, np.ndarray],
    F: Any,
    out: _Outputs,
    threads: int,
    bar: Any,
) -> list[Brackets]:
    """Every block of communication times (BLOCK_AGENT_STEPS agent-steps each, whatever the thread count) on
    ``threads`` threads: the C steppers release the GIL, each block writes only its own rows, and the
    brackets are joined in the blocks' order, so the outputs are byte-identical for any thread count; the
    first failing block in time order raises, as it would alone. A run holds ``threads`` blocks at a time."""
    J, N = cfg.steps, cfg.followers
    block = max(32, BLOCK_AGENT_STEPS // (N + 1))
    spans = [(b0, min(J + 1, b0 + block)) for b0 in range(0, J + 1, block)]
    found = []
    workers = max(1, min(threads, len(spans)))
    pool = ThreadPoolExecutor(max_workers=workers) if workers > 1 else None
    try:
        run = pool.map if pool is not None else map
        for (b0, b1), br in zip(spans, run(lambda s: _block(lib, cfg, heads, F, out, *s), spans), strict=True):
            found.append(br)
            if bar is not None:
                bar.update((b1 - b0) * (N + 1))
    finally:
        if pool is not None:  # a failed block cancels the blocks not started yet
            pool.shutdown(wait=True, cancel_futures=True)
    return found


def _run(
    lib: Backend,
    cfg: SwarmConfig,
    mask: bool = True,
    jet: bool = True,
    bar: Any = None,
    threads: int = 1,
    store: RowStore | None = None,
) -> SwarmResult:
    """:func:`run_swarm` on a config that was validated already; ``bar`` (a :func:`~geoswarm.runtime.progress.bar`
    or None) counts the agent-steps of the lattice, then the jet's points; ``threads`` steps that many blocks
    of communication times at once (the numbers do not depend on it); ``store``: the estimates and their error
    bars go to its files as the blocks finish, not to memory (``arrays`` then holds them as RowFiles)."""
    manifest = lib.manifest
    _check_surface(manifest)
    t0 = time.perf_counter()
    heads = head(lib, cfg)
    J, N = cfg.steps, cfg.followers
    shape = (J + 1, N + 1)

    def alloc(name: str) -> Any:
        return store.array(name, shape) if store is not None else np.empty(shape)

    X = np.empty((J + 1, N + 1, 2))
    K, Jt = np.empty(shape), np.empty(shape)
    kappa = {k: alloc(f"kappa_{k}") for k in ESTIMATORS}
    errors = {k: alloc(f"E_{k}") for k in WITH_ERROR_BAR}
    F = potential_function(manifest, cfg.params, lib)
    jet = jet and F is not None
    points = np.empty((J + 1, N + 1, 3)) if jet else None
    out = _Outputs(X, K, Jt, kappa, errors, points)
    found = _lattice_blocks(lib, cfg, heads, F, out, threads, bar)
    t_sim = time.perf_counter() - t0
    if points is not None:
        if bar is not None:
            bar.set_postfix_str("jet estimate")
        jet_on_lattice(points, cfg, threads, out=(kappa["jet"], errors["jet"]))
        if bar is not None:
            bar.update(points.shape[0] * points.shape[1])
    elif store is None:
        kappa["jet"] = errors["jet"] = np.full(shape, np.nan)
    else:
        kappa["jet"][:] = errors["jet"][:] = np.nan
    # not evaluated: NaN, not "no estimate" (a lattice too narrow for any jet is one, with its reason)
    skipped = {"ambient": F is None, "jet": points is None}
    del points, out  # the measured points go before the statistics
    stats, masks = statistics(kappa, K, Jt, errors)
    computed = [k for k in ESTIMATORS if not skipped.get(k) and applicable(k, N)]
    narrow = narrow_reason(J + 1, N + 1)
    reason = no_estimate_reason(stats, kappa, K, Jt, computed, {"jet": narrow} if narrow else None)
    conj = conjugate_points(lib, cfg, Brackets.join(found))
    wall = time.perf_counter() - t0
    for k in ESTIMATORS if mask else ():  # in place: a masked copy of each would double the estimates' memory
        lost = ~masks.pop(k)
        set_where(kappa[k], lost, np.nan)
        if k in errors:
            set_where(errors[k], lost, np.nan)
    arrays: dict[str, Any] = {"t": heads[0][PAD : PAD + J + 1], "x": X, "K": K, "J": Jt}
    arrays.update({f"kappa_{k}": kappa[k] for k in ESTIMATORS})
    arrays.update({f"E_{k}": errors[k] for k in WITH_ERROR_BAR})
    conjugate = Conjugate(conj["geodesics_with_zero"], conj["min_s"])
    return SwarmResult(
        estimators=stats,
        conjugate=conjugate,
        roots=conj["roots"],
        wall_s=wall,
        arrays=arrays,
        sim_s=t_sim,
        reason=reason,
    )


def simulate(
    folder: str | Path | Folder,
    cfg: SwarmConfig,
    out: str | Path,
    backend: str = "c",
    plot: bool = True,
    force: bool = False,
    compress: bool = False,
    progress: bool = False,
    threads: int | None = None,
) -> SimulateSummary:
    """Run and write ``out/summary.json``, ``out/agents.npz`` (``compress``ed or plain) and ``out/formation.png``
    (unless not ``plot``); returns the summary. ``progress``: a bar on stderr over the lattice's agent-steps,
    then the jet estimate (runtime.progress: silent when stderr is no terminal). ``threads``: blocks of
    communication times stepped at once (None: :func:`usable_cores`); the outputs are byte-identical whatever
    it is. agents.npz is plain by default: zlib on 10⁷ agent-steps costs more than the run's stepping.

    ``folder`` is a handle of :func:`~geoswarm.runtime.folder.open_folder` (a path is opened here, refused
    when modified). Every parameter and the output folder are checked before the filesystem is
    touched; an existing ``out`` is replaced only with ``force``.
    """
    handle = open_folder(folder)
    manifest = handle.manifest
    cfg.validate()
    check_run_target(out, force)
    workers = usable_cores() if threads is None else threads  # a bad GEOSWARM_THREADS: before any file
    config = run_record(handle.path, cfg, backend, manifest)
    record = SimulateSummary(config).to_json()
    done: list[SwarmResult] = []
    lib = load(handle, backend)
    _check_surface(manifest)
    check_head_start(lib, cfg.head, cfg.params)  # a head that starts where no run can: before anything is written

    def body(tmp: Path) -> str:
        store = RowStore(tmp / ".rows")  # the estimates on disk while the run goes: a long run's memory
        try:
            with one_blas_thread(), progress_bar(0, "simulate", progress, unit="agent-step") as b:
                result = _run(lib, cfg, jet=True, bar=b, threads=workers, store=store)
            done.append(result)
            record.update({k: v for k, v in result.to_json().items() if k != "status"})
            write_npz(tmp / "agents.npz", result.arrays, compress)
        finally:
            store.close()
        if plot:
            from geoswarm.runtime.plots import formation_figure, run_title

            formation_figure(result.arrays, tmp / "formation.png", title=run_title(config))
        return result.status

    write_run(out, record, body, force)
    r = done[0] if done else None
    return SimulateSummary(
        config,
        estimators=r.estimators if r else {},
        conjugate=r.conjugate if r else None,
        wall_s=r.wall_s if r else None,
        status=record["status"],
        error=record.get("error"),
        reason=r.reason if r else None,
    )
