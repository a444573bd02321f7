"""Pooled point estimates → a grid: the reconstruction, its coverage, and the scaled error against K."""

from __future__ import annotations

from typing import Any

import numpy as np

METHODS = ("cubic", "linear", "rbf")


def rbf_reconstruct(
    points: np.ndarray, values: np.ndarray, gx: np.ndarray, gy: np.ndarray, radius: float
) -> np.ndarray:
    """Values on the grid ``gx × gy`` (shape [len(gy), len(gx)]) from scattered ``(points, values)``: a
    smoothing thin-plate ``RBFInterpolator`` on the 64 nearest points (``rbf``, for noisy estimates). Cells
    farther than ``radius`` from every point are NaN."""
    from scipy.interpolate import RBFInterpolator
    from scipy.spatial import cKDTree

    X, Y = np.meshgrid(gx, gy)
    cells = np.column_stack([X.ravel(), Y.ravel()])
    out = np.full(len(cells), np.nan)
    if len(points) < 4:
        return out.reshape(X.shape)
    near = cKDTree(points).query(cells, distance_upper_bound=radius)[0] <= radius
    rbf = RBFInterpolator(points, values, neighbors=64, smoothing=len(points) * 1e-6, kernel="thin_plate_spline")
    out[near] = rbf(cells[near])
    return out.reshape(X.shape)


def lattice_reconstruct(
    x: np.ndarray, values: np.ndarray, gx: np.ndarray, gy: np.ndarray, method: str = "cubic"
) -> np.ndarray:
    """One pass's values [time, agent] on the grid, interpolated over the pass's own lattice triangles (those
    whose three vertices hold a value): matplotlib's ``CubicTriInterpolator`` (``cubic``) or
    ``LinearTriInterpolator`` (``linear``). Cells outside those triangles are NaN: that is the coverage."""
    from matplotlib.tri import CubicTriInterpolator, LinearTriInterpolator, Triangulation

    from .passes import grid_faces

    times, agents = values.shape
    faces = grid_faces(times, agents)
    flat = values.ravel()
    faces = faces[np.all(np.isfinite(flat[faces]), axis=1)]
    out = np.full((len(gy), len(gx)), np.nan)
    if len(faces) == 0:
        return out
    used = np.unique(faces)
    pts = x.reshape(-1, 2)
    renumber = np.full(len(flat), -1)
    renumber[used] = np.arange(len(used))
    tri = Triangulation(pts[used, 0], pts[used, 1], renumber[faces])
    z = flat[used]
    interp = CubicTriInterpolator(tri, z, kind="geom") if method == "cubic" else LinearTriInterpolator(tri, z)
    lo, hi = pts[used].min(axis=0), pts[used].max(axis=0)
    cx, cy = np.flatnonzero((gx >= lo[0]) & (gx <= hi[0])), np.flatnonzero((gy >= lo[1]) & (gy <= hi[1]))
    if cx.size and cy.size:
        X, Y = np.meshgrid(gx[cx], gy[cy])
        out[np.ix_(cy, cx)] = np.ma.filled(interp(X, Y).astype(float), np.nan)
    return out


def reconstruct_passes(
    passes: list[tuple[np.ndarray, np.ndarray]], gx: np.ndarray, gy: np.ndarray, radius: float, method: str = "cubic"
) -> np.ndarray:
    """The mean over passes of each pass's own reconstruction, where it covers a cell.

    A pass is a structured lattice (``cubic``/``linear``: :func:`lattice_reconstruct` over its own triangles);
    pooling the points of overlapping passes first would interleave two lattices into slivers, and the
    interpolation error there, not the estimators', would dominate the map. ``rbf`` fits each pass's
    scattered points with smoothing (:func:`rbf_reconstruct`), for noisy estimates."""
    total = np.zeros((len(gy), len(gx)))
    count = np.zeros((len(gy), len(gx)))
    for x, vals in passes:
        if method == "rbf":
            keep = np.isfinite(vals)
            part = rbf_reconstruct(x[keep], vals[keep], gx, gy, radius)
        else:
            part = lattice_reconstruct(x, vals, gx, gy, method)
        seen = np.isfinite(part)
        total[seen] += part[seen]
        count[seen] += 1
    with np.errstate(invalid="ignore"):
        out = np.where(count > 0, total / np.maximum(count, 1), np.nan)
    return _fill_gaps(out, passes, gx, gy, radius)


def _fill_gaps(
    out: np.ndarray, passes: list[tuple[np.ndarray, np.ndarray]], gx: np.ndarray, gy: np.ndarray, radius: float
) -> np.ndarray:
    """Cells that no pass's triangles hold but that lie within ``radius`` of an estimate (the strip of width
    2d along a head, whose own agent has no stencil, between its left and right runs): linear interpolation
    over the pooled points of every pass."""
    from scipy.interpolate import griddata
    from scipy.spatial import cKDTree

    pts = np.concatenate([x[np.isfinite(v)] for x, v in passes])
    vals = np.concatenate([v[np.isfinite(v)] for _, v in passes])
    X, Y = np.meshgrid(gx, gy)
    gap = ~np.isfinite(out)
    if len(pts) < 4 or not gap.any():
        return out
    cells = np.column_stack([X[gap], Y[gap]])
    near = cKDTree(pts).query(cells, distance_upper_bound=radius)[0] <= radius
    filled = np.full(len(cells), np.nan)
    if near.any():
        filled[near] = griddata(pts, vals, cells[near], method="linear")
    out = out.copy()
    out[gap] = filled
    return out


def scaled_error(estimate: np.ndarray, exact: np.ndarray, kmax: float, bar: np.ndarray | None = None) -> dict[str, Any]:
    """``100·|κ̂ − K| / max|K|`` over the covered cells: median, p90, and the coverage (covered / all cells).
    With an error bar ``bar`` (E per cell): its median on the same scale, ``100·E / max|K|``, and the
    calibration, the share of covered cells with |κ̂ − K| ≤ 2E (None without a bar)."""
    covered = np.isfinite(estimate)
    # K ≡ 0 (a plane): no scale, so no scaled error (None, not NaN soup); the map's status says why
    err = 100 * np.abs(estimate[covered] - exact[covered]) / kmax if kmax > 0 else np.empty(0)

    def stat(values: np.ndarray, q: float) -> float | None:
        return float(np.percentile(values, q)) if values.size else None

    out: dict[str, Any] = {
        "coverage": float(covered.mean()),
        "median_scaled_pct": stat(err, 50),
        "p90_scaled_pct": stat(err, 90),
    }
    if bar is not None:
        E = 100 * bar[covered] / kmax if kmax > 0 else np.empty(0)
        out["error_bar_median"] = stat(E, 50)
        out["calibration"] = float(np.mean(err <= 2 * E)) if err.size else None
    return out
