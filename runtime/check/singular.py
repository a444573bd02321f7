"""Sample points away from a metric's coordinate singularities (θ = 0 of a sphere chart, a horizon).

Such a set has measure zero, so a random sample never lands on it, but it does land near it, where g's
smallest eigenvalue changes by more than itself over a difference stencil: there a finite-difference
reference measures the singularity, not the code (S² on the default box [-2, 2]²: 7e-5 against 1e-6).
verify moves those points to fresh random ones. A graph's metric I + ∇F ∇Fᵀ ≥ I has no such points.
"""

from __future__ import annotations

import numpy as np

from geoswarm.runtime.backends import Backend

# A point is near a singularity when g's smallest |eigenvalue| halves or doubles within NEAR of the metric's
# own length scale rms|g| / rms|∂g| along a coordinate axis (S²: |θ| below about 0.3 for a length of 1).
NEAR = 0.1
FACTOR = 2.0
TRIES = 20  # fresh draws per moved point before it is kept where it is
MOVE_AT_MOST = 0.5  # when more of the sample is near, g is like that everywhere: nothing is moved


def _smallest(lib: Backend, X: np.ndarray, p: list[float]) -> np.ndarray:
    n = X.shape[1]
    g = lib.call("metric", X, p, check=False).reshape(-1, n, n)
    ok = np.all(np.isfinite(g.reshape(len(X), -1)), axis=1)
    out = np.zeros(len(X))
    out[ok] = np.min(np.abs(np.linalg.eigvalsh(g[ok])), axis=1)
    return out


def metric_length(lib: Backend, X: np.ndarray, p: list[float]) -> float:
    """rms|g| / rms|∂g| on the rows ``X`` (central differences of the C metric), at most 1."""
    h = 1e-4 * max(1.0, float(np.max(np.abs(X))))
    g = lib.call("metric", X, p, check=False)
    dg = [
        (lib.call("metric", X + h * e, p, check=False) - lib.call("metric", X - h * e, p, check=False)) / (2 * h)
        for e in np.eye(X.shape[1])
    ]
    num, den = float(np.sqrt(np.nanmean(g**2))), float(np.sqrt(np.nanmean(np.stack(dg) ** 2)))
    return min(1.0, num / den) if den > 0 and np.isfinite(num / den) else 1.0


def near_singular(lib: Backend, X: np.ndarray, p: list[float], reach: float) -> np.ndarray:
    """Per row: g's smallest |eigenvalue| changes by more than FACTOR (either way) within ``reach`` along an
    axis, or g is undefined or singular there: right next to a singular set it grows on both sides."""
    here = _smallest(lib, X, p)
    near = here <= 0
    for e in np.eye(X.shape[1]):
        for sign in (-1.0, 1.0):
            there = _smallest(lib, X + sign * reach * e, p)
            near |= (there * FACTOR < here) | (there > FACTOR * here)
    return near


def move_away(lib: Backend, x: np.ndarray, lo: np.ndarray, hi: np.ndarray, p: list[float], seed: int) -> np.ndarray:
    """``x`` with each row near a coordinate singularity of a metric redrawn (seeded) from the box until it is
    not; unchanged for a graph, or when more than MOVE_AT_MOST of the rows are near."""
    if lib.manifest.kind != "metric" or not len(x):
        return x
    reach = NEAR * metric_length(lib, x, p)
    near = near_singular(lib, x, p, reach)
    if not near.any() or near.mean() > MOVE_AT_MOST:
        return x
    rng = np.random.default_rng(seed + 7)
    x = x.copy()
    for _ in range(TRIES):
        idx = np.flatnonzero(near)
        if not len(idx):
            break
        x[idx] = rng.uniform(lo, hi, (len(idx), x.shape[1]))
        near[idx] = near_singular(lib, x[idx], p, reach)
    return x


def clear_vertex(
    lib: Backend,
    A: np.ndarray,
    side: float,
    rng: np.random.Generator,
    centre: np.ndarray,
    width: np.ndarray,
    p: list[float],
) -> tuple[np.ndarray, float]:
    """A Gauss–Bonnet vertex and side length whose triangle keeps clear of a metric's coordinate singularities:
    ``A`` redrawn from the central half of the box (the side halved every 5 draws) until g's smallest eigenvalue
    stays within FACTOR over the side; as given for a graph (its random stream untouched)."""
    if lib.manifest.kind != "metric":
        return A, side
    for attempt in range(TRIES):
        if not near_singular(lib, A[None, :], p, side)[0]:
            break
        if attempt % 5 == 4:
            side /= 2
        A = centre + rng.uniform(-0.25, 0.25, len(A)) * width
    return A, side
