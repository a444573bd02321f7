"""``geoswarm verify``: the generated code of a folder against paths that share nothing with its derivation.

Rows of ``verify --json`` (docs/cli.md); relative error as docs/conventions.md,
``max|a − b| / max(max|b|, floor)`` with the floors of :mod:`.tolerances`.
Tolerances and why:

- C double vs CasADi, CasADi vs SymPy: 1e-10 (two evaluations of one formula;
  they agree to ~1e-14, the margin absorbs ill-conditioned sample points).
  C float vs CasADi: 1e-4, or 10× the float build's own rounding noise.
- fd_vs_generated: three nested Richardson central differences with
  h = 4e-3·ell (ell the source's length scale); truncation O((h/ell)⁴) and
  roundoff O(eps·(ell/h)³) are both near 1e-9, so metric 1e-8, Christoffel
  1e-7, curvature 1e-6; the reference may be off by 10× its own spread.
- closed forms (Hess F by two nested differences): 1e-7.
- Gauss–Bonnet: the triangles' sides (0.2·box·unit) are RK4 geodesics (h = 1/800
  of the side) and the area integral is Gauss–Legendre × Simpson; 1e-9 + 1e-6·scale absolute.
- steppers vs solve_ivp (DOP853, rtol 1e-12): RK4 with h = 1e-3·unit (the flow's
  unit, tolerances.flow_unit: ell, or shorter where the surface bends faster) has
  error O((h/unit)⁴) ≈ 1e-12; tolerance 1e-9. Speed conservation: 1e-10.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

from geoswarm.codegen.errors import InputError
from geoswarm.codegen.folder import load_casadi
from geoswarm.codegen.geometry import Geometry, derive
from geoswarm.codegen.manifest import Manifest
from geoswarm.codegen.names import POINT_QUANTITIES
from geoswarm.codegen.potential import Metric, Potential
from geoswarm.runtime.backends import CLibrary
from geoswarm.runtime.backends.source import source_function
from geoswarm.runtime.folder import Folder, open_folder
from geoswarm.runtime.progress import bar as progress_bar

from .finite_diff import STEP, graph_metric, numeric_geometry, richardson_grad, richardson_hessian
from .gauss_bonnet import gauss_bonnet_rows
from .rows import Row, VerifyResult, check, skipped
from .singular import move_away
from .tolerances import (
    FD_TOLS,
    MAX_COORD,
    PATH_UNITS,
    STEP_H,
    c_eval,
    float_tol,
    floors,
    flow_unit,
    length_scale,
    spread_floor,
)

# Every function of the API, in its order (the point quantities from the one list of them).
SAMPLE_FNS = (
    "potential",
    *POINT_QUANTITIES,
    "sectional_curvature",
    "geodesic_rhs",
    "jacobi_rhs",
    "geodesic_rk4",
    "jacobi_rk4",
    "kernel",
)


def _planes(rng: np.random.Generator, points: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit u and v at right angles (Euclidean), so the planes of the sectional-curvature check are not
    nearly degenerate: there κ(u, v) is ill-conditioned and would measure the sample, not the code."""
    u = rng.standard_normal((points, n))
    u /= np.linalg.norm(u, axis=1)[:, None]
    v = rng.standard_normal((points, n))
    v -= np.sum(u * v, 1)[:, None] * u
    norm = np.linalg.norm(v, axis=1)
    thin = norm < 0.1  # v drawn nearly along u: take the axis u is farthest from instead
    if thin.any():
        axis = np.eye(n)[np.argmin(np.abs(u[thin]), axis=1)]
        v[thin] = axis - np.sum(u[thin] * axis, 1)[:, None] * u[thin]
        norm[thin] = np.linalg.norm(v[thin], axis=1)
    return u, v / norm[:, None]


class Sample:
    """Seeded random inputs for every function of the C API, inside the manifest's domain or ``[-L, L]^n``."""

    def __init__(self, manifest: Manifest, points: int, seed: int, box: float | None) -> None:
        n = manifest.dim
        rng = np.random.default_rng(seed)
        if box is not None:
            lo, hi = np.full(n, -box), np.full(n, box)
        else:
            lo = np.array([manifest.domain[c][0] for c in manifest.coords])
            hi = np.array([manifest.domain[c][1] for c in manifest.coords])
        self.lo, self.hi, self.n, self.seed = lo, hi, n, seed
        self.x = rng.uniform(lo, hi, (points, n))
        self.vel = rng.uniform(-1, 1, (points, 3 * n))
        self.u, self.v = _planes(rng, points, n)

    def inputs(self, fn: str) -> tuple[np.ndarray, list[np.ndarray]]:
        """The input rows of ``fn`` (points, geodesic or Jacobi states) and its extra vector rows."""
        n = self.n
        if fn in ("geodesic_rhs", "geodesic_rk4"):
            return np.hstack([self.x, self.vel[:, :n]]), []
        if fn in ("jacobi_rhs", "jacobi_rk4"):
            return np.hstack([self.x, self.vel]), []
        if fn == "sectional_curvature":
            return self.x, [self.u, self.v]
        return self.x, []


def _casadi_eval(
    funcs: dict[str, Any], fn: str, X: np.ndarray, extra: Sequence[np.ndarray], p: list[float]
) -> np.ndarray:
    f = funcs[fn].map(X.shape[0])
    pm = np.tile(np.asarray(p, float).reshape(-1, 1), (1, X.shape[0]))
    args = [X.T, pm] + ([np.full((1, X.shape[0]), STEP_H)] if fn.endswith("_rk4") else [e.T for e in extra])
    return np.array(f(*args)).T


def code_rows(
    handle: Folder, manifest: Manifest, sample: Sample, p: list[float], funcs: dict[str, Any], floor: dict[str, float]
) -> list[Row]:
    """Every C function, double and float builds, against its CasADi function on the same sample."""
    rows = []
    names = [fn for fn in SAMPLE_FNS if fn in manifest.functions]
    dlib = CLibrary(handle, "double")  # the handle carries verify()'s trust decision
    for precision in ("double", "float"):
        lib = dlib if precision == "double" else CLibrary(handle, "float")
        for fn in names:
            X, extra = sample.inputs(fn)
            tol = 1e-10
            if precision == "float":
                X, extra = X.astype(np.float32).astype(float), [e.astype(np.float32).astype(float) for e in extra]
                tol = float_tol(lib, fn, X, extra, p, floor.get(fn, 0.0))
            want = _casadi_eval(funcs, fn, X, extra, p)
            got = c_eval(lib, fn, X, extra, p)
            rows.append(check(f"c_{precision}_vs_casadi", fn, got, want, tol, floor.get(fn, 0.0)))
    return rows + kernel_rows(dlib, manifest, sample, p)


def kernel_rows(lib: CLibrary, manifest: Manifest, sample: Sample, p: list[float]) -> list[Row]:
    """The fused kernel against its parts, each computed by its own C function on the same points: one CSE
    shared by all must not change a value (the same expressions, so equal to rounding)."""
    if not manifest.kernel:
        return [skipped("kernel_vs_parts", "kernel", "this folder predates the fused kernel")]
    got = lib.call("kernel", sample.x, p, check=False)
    want = np.hstack([lib.call(q, sample.x, p, check=False) for q in manifest.kernel])
    return [check("kernel_vs_parts", "kernel", got, want, 1e-13)]


def sympy_rows(
    geom: Geometry, sample: Sample, p: list[float], funcs: dict[str, Any], floor: dict[str, float]
) -> list[Row]:
    """Every CasADi function against ``sympy.lambdify`` of the Geometry's expressions."""
    rows = []
    for spec in geom.functions():
        if spec.rhs or spec.name not in funcs:
            continue
        syms = [s for _, group in spec.inputs for s in group]
        f = sp.lambdify((*syms, *geom.params), list(spec.outputs), "numpy")
        X, extra = sample.inputs(spec.name)
        cols = [*X.T, *(c for e in extra for c in e.T), *p]
        want = np.stack([np.broadcast_to(np.asarray(v, float), (X.shape[0],)) for v in f(*cols)], axis=1)
        got = _casadi_eval(funcs, spec.name, X, extra, p)
        rows.append(check("casadi_vs_sympy", spec.name, got, want, 1e-10, floor.get(spec.name, 0.0)))
    return rows


def fd_rows(source: Potential | Metric, lib: CLibrary, X: np.ndarray, p: list[float], ell: float) -> list[Row]:
    """Metric to curvature from nested Richardson differences of F (or g) alone, against the C library.

    Step ``4e-3·ell``; the reference's uncertainty is its spread against the step ``1.25·4e-3·ell``.
    """
    ev = source_function(source, p)
    num = {}
    for h in (STEP * ell, 1.25 * STEP * ell):
        gfun = graph_metric(ev, h) if isinstance(source, Potential) else ev
        num[h] = numeric_geometry(gfun, X, h)
    ref, other = num[STEP * ell], num[1.25 * STEP * ell]
    spread = spread_floor(ref, other, FD_TOLS)
    floor = floors(lib, X, p)
    return [
        check(
            "fd_vs_generated", q, lib.call(q, X, p, check=False), ref[q], FD_TOLS[q], max(floor.get(q, 0.0), spread[q])
        )
        for q in ref
    ]


def closed_rows(source: Potential | Metric, lib: CLibrary, X: np.ndarray, p: list[float], ell: float) -> list[Row]:
    """K = det(Hess F)/W⁴ and the Gauss equation R_abcd = h_ac h_bd − h_ad h_bc, Hess F by differences."""
    if not isinstance(source, Potential):
        why = "closed forms hold for graphs of a potential; this folder is a general metric"
        return [skipped("closed_form_gaussian", "gaussian_curvature", why), skipped("gauss_equation", "riemann", why)]
    F = source_function(source, p)
    n = source.dim
    forms = {}
    for h in (STEP * ell, 1.25 * STEP * ell):
        dF, H = richardson_grad(F, X, h), richardson_hessian(F, X, h)
        W2 = 1 + np.sum(dF**2, axis=1)
        hh = H / np.sqrt(W2)[:, None, None]
        forms[h] = {
            "gaussian_curvature": np.linalg.det(H) / W2**2 if n == 2 else np.zeros(len(X)),
            "riemann_lower": np.einsum("xac,xbd->xabcd", hh, hh) - np.einsum("xad,xbc->xabcd", hh, hh),
        }
    ref = forms[STEP * ell]
    spread = spread_floor(ref, forms[1.25 * STEP * ell], dict.fromkeys(ref, 1e-7))
    floor = floors(lib, X, p)
    rows = []
    if n == 2:
        got = lib.call("gaussian_curvature", X, p)[:, 0]
        rows.append(
            check(
                "closed_form_gaussian",
                "gaussian_curvature",
                got,
                ref["gaussian_curvature"],
                1e-7,
                max(floor["gaussian_curvature"], spread["gaussian_curvature"]),
            )
        )
    else:
        rows.append(skipped("closed_form_gaussian", "gaussian_curvature", "Gaussian curvature needs n = 2"))
    g = lib.call("metric", X, p).reshape(-1, n, n)
    R = lib.call("riemann", X, p).reshape(-1, n, n, n, n)
    rows.append(
        check(
            "gauss_equation",
            "riemann_lower",
            np.einsum("xae,xebcd->xabcd", g, R),
            ref["riemann_lower"],
            1e-7,
            max(floor["riemann_lower"], spread["riemann_lower"]),
        )
    )
    return rows


def stepper_rows(
    lib: CLibrary, funcs: dict[str, Any], sample: Sample, p: list[float], ell: float = 1.0, count: int = 12
) -> list[Row]:
    """C steppers against DOP853 on the CasADi RHS, and speed conservation.

    Paths start in the central half of the box and run ``L = min(1, box/5, PATH_UNITS·unit)`` of
    arclength, so a graph's path (chart speed ≤ metric speed) stays inside it; ``unit`` is
    :func:`.tolerances.flow_unit` (the length scale, or a few curvature radii where the surface bends
    faster), so a path never crosses so many radii that the flow's own divergence amplifies rounding
    beyond the tolerance (sin(20x)cos(20y): radius 1/400).
    """
    rows = []
    n = sample.n
    count = min(count, sample.x.shape[0])
    centre = (sample.lo + sample.hi) / 2
    X = centre + (sample.x[:count] - centre) / 2
    unit = flow_unit(lib, sample.x, p, ell)
    length = min(1.0, 0.2 * float(np.min(sample.hi - sample.lo)), PATH_UNITS * unit)
    g = lib.call("metric", X, p).reshape(-1, n, n)
    v = sample.vel[:count, :n]
    v = v / np.sqrt(np.abs(np.einsum("xi,xij,xj->x", v, g, v)))[:, None]  # unit |g(v, v)|
    jac0 = np.hstack([X, v, sample.vel[:count, n:]])
    # RK4 step 1e-3 of arclength in the unit (of a unit path: a path cut short by PATH_UNITS keeps its h)
    steps = int(np.ceil(1000 * min(1.0, PATH_UNITS * unit) / unit))
    for fn, rhs, S0 in (("geodesic_rk4", "geodesic_rhs", jac0[:, : 2 * n]), ("jacobi_rk4", "jacobi_rhs", jac0)):
        got = lib.step(fn, S0, p, length / steps, steps=steps, check=False)
        f = funcs[rhs]
        want = np.array(
            [
                solve_ivp(
                    lambda t, s, f=f: np.array(f(s, p)).ravel(),
                    (0, length),
                    s0,
                    method="DOP853",
                    rtol=1e-12,
                    atol=1e-12,
                ).y[:, -1]
                for s0 in S0
            ]
        )
        rows.append(check("steppers_vs_solve_ivp", fn, got, want, 1e-9))
        if fn == "geodesic_rk4":
            g1 = lib.call("metric", got[:, :n], p).reshape(-1, n, n)
            speed = np.sqrt(np.abs(np.einsum("xi,xij,xj->x", got[:, n:], g1, got[:, n:])))
            rows.append(check("speed_conservation", "geodesic_rk4", speed, np.ones(count), 1e-10))
    return rows


def _check_sample(lib: CLibrary, sample: Sample, p: list[float], box: float | None) -> None:
    """Refuse a sample where the generated code itself says the source is not defined (F not real, g singular or
    not of its signature, a parameter value that divides by zero): that is a bad box, domain or --param, not a
    failed check. Points near a metric's coordinate singularity are first redrawn (:mod:`.singular`)."""
    sample.x = move_away(lib, sample.x, sample.lo, sample.hi, p, sample.seed)
    got = lib.call("metric", sample.x, p, check=False)
    bad = ~np.all(np.isfinite(got), axis=1)
    if bad.any():
        first = ", ".join(f"{v:.4g}" for v in sample.x[int(np.argmax(bad))])
        where = f"--box {box:g}" if box is not None else "the manifest's domain"
        raise InputError(
            f"the metric is not defined at {int(bad.sum())} of {len(bad)} sample points of {where} "
            f"(first at x = ({first}), p = {p}): choose a box, domain or --param where F is real "
            "and g a metric"
        )


def verify(
    folder: str | Path | Folder,
    points: int = 1000,
    seed: int = 0,
    box: float | None = None,
    params: dict[str, float] | None = None,
    progress: bool = False,
    allow_modified: bool = False,
) -> VerifyResult:
    """Run every check of docs/cli.md (``verify``) on ``folder``; returns its rows (``to_json()``: the record).

    ``progress`` shows a bar over the five groups of checks on stderr. ``folder`` is a path (opened here,
    refused when modified unless ``allow_modified``) or a handle of :func:`~geoswarm.runtime.folder.open_folder`.
    """
    if points < 1:
        raise InputError(f"points must be at least 1 (got {points})", param="points")
    if box is not None and not 0 < box <= MAX_COORD:
        raise InputError(
            f"box must be in (0, {MAX_COORD:g}] (got {box:g}): beyond it a double has no precision "
            "left for the steps the checks take",
            param="box",
        )
    handle = open_folder(folder, allow_modified)  # once; the loads below then take the folder as checked
    folder, manifest = handle.path, handle.manifest
    p = manifest.param_values(params)
    source = manifest.source()
    sample = Sample(manifest, points, seed, box)
    funcs = load_casadi(folder, manifest=manifest)
    lib = CLibrary(handle, "double")
    _check_sample(lib, sample, p, box)
    floor = floors(lib, sample.x, p)
    ell = length_scale(source, p, sample.x[: min(points, 200)])
    fd_x = sample.x[: min(points, 200)]
    groups: list[tuple[str, Callable[[], list[Row]]]] = [
        ("C vs CasADi", lambda: code_rows(handle, manifest, sample, p, funcs, floor)),
        (
            "CasADi vs SymPy",
            lambda: sympy_rows(derive(source, kernel=manifest.kernel or None), sample, p, funcs, floor),
        ),
        ("finite differences", lambda: fd_rows(source, lib, fd_x, p, ell) + closed_rows(source, lib, fd_x, p, ell)),
        (
            "Gauss-Bonnet",
            lambda: (
                gauss_bonnet_rows(lib, sample, p, seed, ell)
                if manifest.dim == 2 and manifest.riemannian
                else [
                    skipped(
                        "gauss_bonnet",
                        "angle_excess",
                        "Gauss-Bonnet for geodesic triangles needs a Riemannian surface (n = 2)",
                    )
                ]
            ),
        ),
        ("steppers", lambda: stepper_rows(lib, funcs, sample, p, ell)),
    ]
    rows: list[Row] = []
    with progress_bar(len(groups), "verify", progress, unit="group") as bar:
        for name, run in groups:
            bar.set_postfix_str(name)
            rows += run()
            bar.update()
    return VerifyResult(tuple(rows))
