"""The map's ``jet``: K and its error bar at every grid cell straight from the pooled measured samples of every
pass (docs/maps.md), by the jet library (geoswarm.runtime.sensing) with the map's declared noise.

The radius and degree are chosen once over every cell; then the library runs on fixed blocks of grid rows
(:func:`~.parallel.row_blocks`), here or on workers (:mod:`.parallel`): a cell's K depends on its block (the
library batches its balls), never on where the block ran, so the map is byte-identical on any workers."""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from geoswarm.runtime.sensing import JetEstimate, Progress, choose, jet_curvature
from geoswarm.runtime.sensing import jet as jetlib
from geoswarm.runtime.sensing.fit import EPS
from geoswarm.runtime.sensing.neighbours import Neighbours

from .parallel import row_blocks, run_blocks
from .results import JetChoice

# A pass reads its height at the measured chart point (passes.py): chart noise slides a sample along the
# surface, the height's own noise moves it off. That is the library's "surface" model.
MODEL = "surface"
JET_BLOCK = 4096  # cells per block of the jet: a 200² grid is 10 blocks, a map of <= 64² cells is one call


@dataclass(frozen=True)
class JetMap:
    """The jet on the grid: K and its error bar E [len(gy), len(gx)] (NaN where a cell's ball holds too few
    samples), what it used (:class:`~.results.JetChoice`), and the values of the calls run beside it."""

    K: np.ndarray
    E: np.ndarray
    choice: JetChoice
    beside: tuple[Any, ...] = ()


def pool(samples: list[np.ndarray]) -> np.ndarray:
    """Every pass's measured points [time, agent, 3] as one [M, 3] array, in pass order; points that are not
    finite (a height off the potential's domain) are dropped."""
    pts = np.concatenate([s.reshape(-1, 3) for s in samples]) if samples else np.zeros((0, 3))
    return pts[np.all(np.isfinite(pts), axis=1)]


def cells(gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
    """The grid's cell centres as [Q, 2] chart queries, row by row (y outer), as the map's arrays are laid."""
    X, Y = np.meshgrid(gx, gy)
    return np.column_stack([X.ravel(), Y.ravel()])


def jet_call(
    pooled: np.ndarray,
    at: np.ndarray,
    sigma_pos: float,
    sigma_height: float,
    radius: float | None = None,
    degree: int | None = None,
    progress: Progress | None = None,
    share: float | None = None,
) -> JetEstimate:
    """The library call the map makes, and nothing more: K of the surface fitted to ``pooled`` above each
    chart query ``at``, with the declared noise (``sigma_pos`` on x, y; ``sigma_height`` on the height);
    ``share``: the library's cell size for shared centre jets (None: its default)."""
    more = {} if share is None else {"share": share}
    return jet_curvature(
        pooled, at, sigma_pos, sigma_height, radius=radius, degree=degree, model=MODEL, progress=progress, **more
    )


@dataclass(frozen=True)
class JetPlan:
    """What every block of the map's jet is given: the radius, degree and share-cell size, chosen once over
    every cell (the library's choice probes all the queries), and the declared noise."""

    radius: float
    degree: int
    share: float
    sigmas: tuple[float, float]


def plan_jet(
    pooled: np.ndarray, at: np.ndarray, sigmas: tuple[float, float], radius: float | None, degree: int | None
) -> JetPlan:
    """The library's global step, taken once before the cells are split: its (R, D) choice on probes over
    every query ``at`` (:func:`~geoswarm.runtime.sensing.choose`) and the finer share cells it takes when the
    chosen jet's predicted bias is a visible part of its error, exactly as one :func:`jet_curvature` call
    makes them; a given ``radius`` or ``degree`` is kept."""
    share = float(inspect.signature(jet_curvature).parameters["share"].default)
    if radius is not None and degree is not None:
        return JetPlan(float(radius), int(degree), share, sigmas)
    floor = jetlib.ROUNDOFF * EPS * (1.0 + float(np.max(np.abs(pooled), initial=0.0)))
    c = choose(Neighbours(pooled, chart=True), at, (float(sigmas[0]), float(sigmas[1]), MODEL), floor, radius, degree)
    if not c.bias2 <= jetlib.SHARE_BIAS * c.var:
        share = share / 2
    return JetPlan(c.radius, c.degree, share, sigmas)


def jet_block(at: np.ndarray, shared: tuple[np.ndarray, JetPlan]) -> tuple[np.ndarray, np.ndarray]:
    """K and E of one block of cells ``at`` from the pooled samples and the plan (``shared``: what every
    block receives once), by the library call with the plan's radius, degree and share cells."""
    pooled, p = shared
    est = jet_call(pooled, at, p.sigmas[0], p.sigmas[1], p.radius, p.degree, share=p.share)
    return est.K, est.E


def jet_map(
    samples: list[np.ndarray],
    gx: np.ndarray,
    gy: np.ndarray,
    sigmas: tuple[float, float],
    radius: float | None = None,
    degree: int | None = None,
    progress: bool = False,
    workers: int | None = 0,
    scheduler: str | None = None,
    beside: Sequence[tuple[Callable[..., Any], tuple[Any, ...]]] = (),
) -> JetMap:
    """K and E at every cell of ``gx × gy`` from every pass's measured ``samples`` pooled (a pure function of
    the samples: whatever pass a sample came from, it counts in every ball it falls in), the cells in blocks
    of JET_BLOCK here or on workers (:func:`~.parallel.run_blocks`: ``workers``, ``scheduler``), the same
    bytes either way; ``beside``: other calls ``(fn, args)``, run in this process while the workers run the
    blocks (their values in ``JetMap.beside``); ``progress``: a bar over the blocks (silent off a terminal,
    as every bar)."""
    t0 = time.process_time()
    pooled = pool(samples)
    shape = (len(gy), len(gx))
    if len(pooled) == 0:
        nan = np.full(shape, np.nan)
        return JetMap(nan, nan.copy(), JetChoice(float("nan"), 0, 0, MODEL, 0.0), tuple(fn(*a) for fn, a in beside))
    from geoswarm.runtime.progress import bar  # tqdm only when a map is made

    at = cells(gx, gy)
    plan = plan_jet(pooled, at, sigmas, radius, degree)
    jobs = [at[a:b] for a, b in row_blocks(shape, JET_BLOCK)]
    others: list[Any] = []
    t_beside = 0.0

    def meanwhile() -> None:  # this process would only wait for the workers: it runs the other calls
        nonlocal t_beside
        t1 = time.process_time()
        others.extend(fn(*args) for fn, args in beside)
        t_beside = time.process_time() - t1

    shared: Any = (pooled, plan)
    with bar(len(jobs), "jet", progress, unit="block") as pb:
        done = run_blocks(
            jet_block, jobs, shared, workers, scheduler, "the map's jet", lambda d: pb.update(), meanwhile=meanwhile
        )
    cpu = time.process_time() - t0 - t_beside + sum(d.cpu_s for d in done if d.elsewhere)  # the workers' too
    K, E = (np.concatenate([d.value[i] for d in done]) for i in (0, 1))
    covered = np.isfinite(K) & np.isfinite(E)  # a cell is covered only with its error bar
    K, E = np.where(covered, K, np.nan), np.where(covered, E, np.nan)
    choice = JetChoice(plan.radius, plan.degree, len(pooled), MODEL, cpu)
    return JetMap(K=K.reshape(shape), E=E.reshape(shape), choice=choice, beside=tuple(others))
