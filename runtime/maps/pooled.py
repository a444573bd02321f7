"""The map's ``jet``: K and its error bar at every grid cell straight from the pooled measured samples of every
pass (docs/maps.md), by the jet library (geoswarm.runtime.sensing) with the map's declared noise.

The radius and degree are chosen once over every cell; then the library runs on fixed blocks of grid rows
(:func:`~.parallel.row_blocks`), here or on workers (:mod:`.parallel`): a cell's K depends on its block (the
library batches its balls), never on where the block ran, so the map is byte-identical on any workers."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from geoswarm.runtime.sensing import JetEstimate, JetPlan, Progress, jet_curvature, plan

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


def jet_plan(
    pooled: np.ndarray,
    at: np.ndarray,
    sigma_pos: float,
    sigma_height: float,
    radius: float | None = None,
    degree: int | None = None,
) -> JetPlan:
    """The map's one global step: the jet's (R, D) and sharing, chosen once from the pooled samples and
    every cell ``at`` (sensing.plan), with the declared noise; after it each cell's K and E depend on the
    samples and that cell alone (:func:`jet_call`), so the cells may be split into chunks."""
    return plan(pooled, at, sigma_pos, sigma_height, radius=radius, degree=degree, model=MODEL)


def jet_call(
    pooled: np.ndarray,
    at: np.ndarray,
    sigma_pos: float,
    sigma_height: float,
    radius: float | None = None,
    degree: int | None = None,
    progress: Progress | None = None,
    chosen: JetPlan | None = None,
) -> JetEstimate:
    """The library call the map makes, and nothing more: K of the surface fitted to ``pooled`` above each
    chart query ``at``, with the declared noise (``sigma_pos`` on x, y; ``sigma_height`` on the height), at
    the (R, D) and sharing of ``chosen`` (:func:`jet_plan` on ``at`` when not given)."""
    p = chosen or jet_plan(pooled, at, sigma_pos, sigma_height, radius, degree)
    return jet_curvature(
        pooled,
        at,
        sigma_pos,
        sigma_height,
        p.radius,
        p.degree,
        model=MODEL,
        share=p.share,
        progress=progress,
    )


@dataclass(frozen=True)
class BlockPlan:
    """What every block of the map's jet is given: the jet's plan, made once over every cell
    (:func:`jet_plan`), and the declared noise (chart, height)."""

    chosen: JetPlan
    sigmas: tuple[float, float]


def plan_jet(
    pooled: np.ndarray, at: np.ndarray, sigmas: tuple[float, float], radius: float | None, degree: int | None
) -> BlockPlan:
    """The map's global step, taken once before the cells are split into blocks (:func:`jet_plan` on every
    query ``at``); a given ``radius`` or ``degree`` is kept."""
    return BlockPlan(jet_plan(pooled, at, sigmas[0], sigmas[1], radius, degree), (float(sigmas[0]), float(sigmas[1])))


def jet_block(at: np.ndarray, shared: tuple[np.ndarray, BlockPlan]) -> tuple[np.ndarray, np.ndarray]:
    """K and E of one block of cells ``at`` from the pooled samples and the plan (``shared``: what every
    block receives once), by the library call with the plan's radius, degree and share cells."""
    pooled, p = shared
    est = jet_call(pooled, at, p.sigmas[0], p.sigmas[1], chosen=p.chosen)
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
    planned = plan_jet(pooled, at, sigmas, radius, degree)
    jobs = [at[a:b] for a, b in row_blocks(shape, JET_BLOCK)]
    others: list[Any] = []
    t_beside = 0.0

    def meanwhile() -> None:  # this process would only wait for the workers: it runs the other calls
        nonlocal t_beside
        t1 = time.process_time()
        others.extend(fn(*args) for fn, args in beside)
        t_beside = time.process_time() - t1

    shared: Any = (pooled, planned)
    with bar(len(jobs), "jet", progress, unit="block") as pb:
        done = run_blocks(
            jet_block, jobs, shared, workers, scheduler, "the map's jet", lambda d: pb.update(), meanwhile=meanwhile
        )
    cpu = time.process_time() - t0 - t_beside + sum(d.cpu_s for d in done if d.elsewhere)  # the workers' too
    K, E = (np.concatenate([d.value[i] for d in done]) for i in (0, 1))
    covered = np.isfinite(K) & np.isfinite(E)  # a cell is covered only with its error bar
    K, E = np.where(covered, K, np.nan), np.where(covered, E, np.nan)
    choice = JetChoice(planned.chosen.radius, planned.chosen.degree, len(pooled), MODEL, cpu)
    return JetMap(K=K.reshape(shape), E=E.reshape(shape), choice=choice, beside=tuple(others))
