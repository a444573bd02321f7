"""Gauss–Bonnet for geodesic triangles (n = 2): a global check of the geodesic stepper against K.

For a geodesic triangle, ``α + β + γ − π = ∫∫ K dA`` with ``dA = √det g dx dy``.
Sides are integrated with the generated RK4 stepper (the third side by
shooting with SciPy's ``root``); the area integral uses Green's theorem,
``∫∫ f dx dy = ∮ P dy`` with ``P(x, y) = ∫_{x_A}^{x} f(t, y) dt`` by
Gauss–Legendre, and Simpson's rule along the sides.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
from scipy.integrate import simpson
from scipy.optimize import root

from geoswarm.codegen.errors import NonFiniteError
from geoswarm.runtime.backends import Backend

from .rows import Row, row
from .singular import clear_vertex
from .tolerances import flow_unit

if TYPE_CHECKING:
    from .verify import Sample

Array = npt.NDArray[np.float64]
Side = tuple[Array, float, float]  # the states along a side, its time, and +1 or -1 for its direction
STEPS = 800
LEGENDRE = np.polynomial.legendre.leggauss(24)


def _path(lib: Backend, x0: Array, v0: Array, p: Sequence[float], T: float) -> Array:
    """States (STEPS+1, 4) of the geodesic from x0 with chart velocity v0 over time T."""
    s = np.hstack([x0, v0])[None, :]
    out = [s[0]]
    for _ in range(STEPS):
        s = lib.step("geodesic_rk4", s, p, T / STEPS)
        out.append(s[0])
    return np.array(out)


def _angle(lib: Backend, x: Array, a: Array, b: Array, p: Sequence[float]) -> float:
    g = lib.call("metric", x[None, :], p).reshape(2, 2)
    wedge = np.sqrt(np.linalg.det(g)) * abs(a[0] * b[1] - a[1] * b[0])
    return float(np.arctan2(wedge, a @ g @ b))


def _unit(lib: Backend, x: Array, v: Array, p: Sequence[float]) -> Array:
    g: Array = lib.call("metric", x[None, :], p).reshape(2, 2)
    return v / np.sqrt(v @ g @ v)


def _density(lib: Backend, pts: Array, p: Sequence[float]) -> Array:
    K: Array = lib.call("gaussian_curvature", pts, p)[:, 0]
    det: Array = np.linalg.det(lib.call("metric", pts, p).reshape(-1, 2, 2))
    return K * np.sqrt(det)


def _green(lib: Backend, sides: list[Side], x_ref: float, p: Sequence[float]) -> float:
    """∮ P dy over the closed boundary given as (states, T, sign) sides, counterclockwise-normalised."""
    nodes, weights = LEGENDRE
    total, signed_area = 0.0, 0.0
    for states, T, sign in sides:
        x, y, vy = states[:, 0], states[:, 1], states[:, 3]
        half = (x - x_ref) / 2
        ts = x_ref + half[:, None] * (nodes[None, :] + 1)
        f = _density(lib, np.column_stack([ts.ravel(), np.repeat(y, len(nodes))]), p).reshape(ts.shape)
        P = half * (f @ weights)
        t = np.linspace(0, T, len(x))
        total += sign * simpson(P * vy, x=t)
        signed_area += sign * simpson((x - x_ref) * vy, x=t)
    return total if signed_area > 0 else -total


def triangle(lib: Backend, A: Array, theta: float, psi: float, L: float, p: Sequence[float]) -> tuple[float, float]:
    """Angle excess and ∫∫K dA of the geodesic triangle with vertex A and sides of length L at angles θ, θ+ψ."""
    u = _unit(lib, A, np.array([np.cos(theta), np.sin(theta)]), p)
    w = _unit(lib, A, np.array([np.cos(theta + psi), np.sin(theta + psi)]), p)
    AB, AC = _path(lib, A, u, p, L), _path(lib, A, w, p, L)
    B, C = AB[-1, :2], AC[-1, :2]

    def miss(q: Array) -> Array:
        return lib.step("geodesic_rk4", np.hstack([B, q])[None, :], p, 1.0 / STEPS, steps=STEPS)[0, :2] - C

    sol = root(miss, C - B, method="hybr", tol=1e-14)
    BC = _path(lib, B, sol.x, p, 1.0)
    alpha = _angle(lib, A, u, w, p)
    beta = _angle(lib, B, -AB[-1, 2:], sol.x, p)
    gamma = _angle(lib, C, -BC[-1, 2:], -AC[-1, 2:], p)
    excess = alpha + beta + gamma - np.pi
    integral = _green(lib, [(AB, L, 1.0), (BC, 1.0, 1.0), (AC, L, -1.0)], float(A[0]), p)
    return excess, integral


def gauss_bonnet_rows(
    lib: Backend, sample: Sample, p: Sequence[float], seed: int, ell: float = 1.0, count: int = 3
) -> list[Row]:
    """One ``gauss_bonnet`` row over ``count`` seeded triangles inside the sampling box.

    Sides are ``0.2·box·unit`` (:func:`.tolerances.flow_unit`: the source's own length scale, or its
    curvature radius where that is shorter), so a triangle stays small against the wavelength and the
    bending of the surface and its third side is the short geodesic the shooting finds. For a metric, a
    vertex near a coordinate singularity is redrawn (:func:`.singular.clear_vertex`).
    """
    unit = flow_unit(lib, sample.x, list(p), ell)
    rng = np.random.default_rng(seed + 1)
    width = float(np.min(sample.hi - sample.lo))
    centre = (sample.lo + sample.hi) / 2
    got, want = [], []
    for _ in range(count):
        A = centre + rng.uniform(-0.25, 0.25, 2) * (sample.hi - sample.lo)
        A, side = clear_vertex(lib, A, 0.2 * width * unit, rng, centre, sample.hi - sample.lo, list(p))
        try:
            e, i = triangle(lib, A, rng.uniform(0, 2 * np.pi), rng.uniform(0.9, 1.7), side, p)
        except NonFiniteError:  # a side left the region where the code is defined: a failed check, not a crash
            e, i = float("nan"), 0.0
        got.append(e)
        want.append(i)
    diff = np.abs(np.array(got) - np.array(want))
    max_abs = float(np.max(diff))
    scale = float(np.max(np.abs(np.array(want))))
    tol = 1e-9 + 1e-6 * scale
    return [
        row(
            "gauss_bonnet",
            "angle_excess",
            max_abs,
            max_abs / scale if scale > 0 else max_abs,
            tol,
            bool(np.isfinite(max_abs) and max_abs <= tol),
        )
    ]
