"""The map's ``jet``: K and its error bar at every grid cell straight from the pooled measured samples of every
pass (docs/maps.md), by the jet library (geoswarm.runtime.sensing) with the map's declared noise."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from geoswarm.runtime.sensing import JetEstimate, JetPlan, Progress, jet_curvature, plan

from .results import JetChoice

# A pass reads its height at the measured chart point (passes.py): chart noise slides a sample along the
# surface, the height's own noise moves it off. That is the library's "surface" model.
MODEL = "surface"


@dataclass(frozen=True)
class JetMap:
    """The jet on the grid: K and its error bar E [len(gy), len(gx)] (NaN where a cell's ball holds too few
    samples), and what it used (:class:`~.results.JetChoice`)."""

    K: np.ndarray
    E: np.ndarray
    choice: JetChoice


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


def jet_map(
    samples: list[np.ndarray],
    gx: np.ndarray,
    gy: np.ndarray,
    sigmas: tuple[float, float],
    radius: float | None = None,
    degree: int | None = None,
    progress: bool = False,
) -> JetMap:
    """K and E at every cell of ``gx × gy`` from every pass's measured ``samples`` pooled (a pure function of
    the samples: whatever pass a sample came from, it counts in every ball it falls in); ``progress``: a bar
    over the jet's fits (silent off a terminal, as every bar)."""
    pooled = pool(samples)
    shape = (len(gy), len(gx))
    if len(pooled) == 0:
        nan = np.full(shape, np.nan)
        return JetMap(nan, nan.copy(), JetChoice(float("nan"), 0, 0, MODEL, 0.0))
    from geoswarm.runtime.progress import bar  # tqdm only when a map is made

    t0 = time.process_time()
    with bar(100, "jet", progress, unit="%") as pb:

        def tick(done: int, total: int) -> None:
            pb.update(max(100 * done // max(total, 1) - pb.n, 0))

        est = jet_call(pooled, cells(gx, gy), sigmas[0], sigmas[1], radius, degree, tick)
    cpu = time.process_time() - t0
    covered = np.isfinite(est.K) & np.isfinite(est.E)  # a cell is covered only with its error bar
    K, E = np.where(covered, est.K, np.nan), np.where(covered, est.E, np.nan)
    choice = JetChoice(float(est.radius[0]), int(est.degree[0]), len(pooled), MODEL, cpu)
    return JetMap(K=K.reshape(shape), E=E.reshape(shape), choice=choice)
