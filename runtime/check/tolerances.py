"""How strict each verify row is: error floors, the float build's noise, and the source's own length scale.

A check compares a value with a reference; these functions say how close is
close enough, from the problem itself rather than from a fixed number, so that
correct code never fails and a wrong term still does (docs/verify.md).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from geoswarm.codegen.potential import Metric, Potential
from geoswarm.runtime.backends import Backend, CLibrary
from geoswarm.runtime.backends.source import source_function

from .finite_diff import richardson_grad, richardson_hessian
from .rows import rel

STEP_H = 0.01


def c_eval(lib: CLibrary, fn: str, X: np.ndarray, extra: Sequence[np.ndarray], p: list[float]) -> np.ndarray:
    """One C evaluation of ``fn`` on rows (a stepper takes one step of STEP_H), non-finite values kept."""
    if fn.endswith("_rk4"):
        return lib.step(fn, X, p, STEP_H, check=False)
    return lib.call(fn, X, p, *extra, check=False)


def floors(lib: CLibrary, X: np.ndarray, p: list[float]) -> dict[str, float]:
    """The size of the terms each curvature is a difference or sum of, at the sample: ``max|Γ|²`` for
    Riemann (∂Γ − ∂Γ + ΓΓ − ΓΓ), and ``max(max|R|, max|Γ|²)`` for its contractions (Ricci, scalar, K,
    sectional). Used as the floor of the relative error's denominator (rows.rel)."""
    gam2 = float(np.max(np.abs(lib.call("christoffel", X, p, check=False)))) ** 2
    riem = max(float(np.max(np.abs(lib.call("riemann", X, p, check=False)))), gam2)
    out = {"riemann": gam2, "riemann_lower": gam2}
    out.update(dict.fromkeys(("ricci", "scalar_curvature", "gaussian_curvature", "sectional_curvature"), riem))
    return out


FLOAT_TOL, FLOAT_GROWTH = 1e-4, 10.0
MAX_COORD = 1e6


def float_tol(flib: CLibrary, fn: str, X: np.ndarray, extra: list[np.ndarray], p: list[float], floor: float) -> float:
    """1e-4, or 10× the float build's own rounding noise, whichever is larger.

    The noise is the relative change of the float result when every input moves by one float ulp: where an
    expression cancels internally (the sectional curvature's g(u,u) g(v,v) − g(u,v)²), float cannot do better,
    and a real defect (a wrong term) is far above it.
    """
    rng = np.random.default_rng(7)

    def ulp(a: np.ndarray) -> np.ndarray:
        f = a.astype(np.float32)
        return np.where(
            rng.random(a.shape) < 0.5, np.nextafter(f, np.float32(np.inf)), np.nextafter(f, np.float32(-np.inf))
        ).astype(float)

    base = c_eval(flib, fn, X, extra, p)
    moved = c_eval(flib, fn, ulp(X), [ulp(e) for e in extra], p)
    ok = np.all(np.isfinite(base), axis=1) & np.all(np.isfinite(moved), axis=1)
    return max(FLOAT_TOL, FLOAT_GROWTH * rel(moved[ok], base[ok], floor)[1]) if ok.any() else FLOAT_TOL


FD_TOLS = {
    "metric": 1e-8,
    "christoffel": 1e-7,
    "riemann": 1e-6,
    "ricci": 1e-6,
    "scalar_curvature": 1e-6,
    "gaussian_curvature": 1e-6,
}
SPREAD_FACTOR = 10.0  # how many times its own two-step spread a finite-difference reference may be off


def length_scale(source: Potential | Metric, p: list[float], X: np.ndarray) -> float:
    """The source's own length: rms|∇F| / rms|Hess F| (rms|g| / rms|∂g| for a metric), clipped to [0.02, 1].

    Finite-difference steps, stepper steps and triangle sides are taken in this unit, so that
    sin(5x)cos(5y) is differenced as finely, relative to its wavelength, as sin(x/2) + cos(y/2).
    """
    ev = source_function(source, p)
    if isinstance(source, Potential):
        first, second = richardson_grad(ev, X, 1e-3), richardson_hessian(ev, X, 1e-3)
    else:
        first, second = ev(X), richardson_grad(ev, X, 1e-3)
    num, den = float(np.sqrt(np.mean(first**2))), float(np.sqrt(np.mean(second**2)))
    return float(np.clip(num / den, 0.02, 1.0)) if den > 0 and np.isfinite(num / den) else 1.0


CURVATURE_RADII = 2.0  # the flow's unit of length is at most this many curvature radii, 1/sqrt(max|R|) ...
CHRISTOFFEL_UNITS = 1.0  # ... and at most this many 1/max|Γ| (the chart turning rate of a unit-speed path)
PATH_UNITS = 10.0  # a stepper path runs at most this many units


def flow_unit(lib: Backend, X: np.ndarray, p: list[float], ell: float) -> float:
    """The geodesic flow's unit of length: ``ell``, or CURVATURE_RADII / sqrt(max|R^e_bcd|) or
    CHRISTOFFEL_UNITS / max|Γ^a_bc| on the sample when either is shorter.

    Nearby geodesics part like exp(s / radius), and a path turns in the chart at the rate |Γ|: where the
    surface bends on a shorter scale than F varies (the peaks of sin(20x)cos(20y): radius 1/400 against
    ell = 1/20; the crests of cos(20x): |Γ| = 300), a step, path or triangle in units of ell lets the flow
    multiply rounding by e^300, or a triangle's sides cross. The golden sources all have ell = 1 here.
    """
    unit = ell
    for fn, factor, power in (("riemann", CURVATURE_RADII, 0.5), ("christoffel", CHRISTOFFEL_UNITS, 1.0)):
        vals = lib.call(fn, X, p, check=False)
        big = float(np.max(np.abs(vals[np.all(np.isfinite(vals), axis=1)]), initial=0.0))
        if big > 0:
            unit = min(unit, factor / big**power)
    return unit


def spread_floor(a: dict[str, np.ndarray], b: dict[str, np.ndarray], tols: dict[str, float]) -> dict[str, float]:
    """Per quantity, the floor that lets a reference be off by SPREAD_FACTOR × |ref(h) − ref(1.25h)|: a
    reference is only as good as its own uncertainty (the curvature of a plane is FD noise around 0)."""
    return {q: SPREAD_FACTOR * float(np.max(np.abs(a[q] - b[q]))) / tols[q] for q in a}
