"""``geoswarm verify``: the generated code of a folder against paths that share nothing with its derivation.

Rows of ``verify --json`` (docs/cli.md); relative error as docs/conventions.md
(max|a − b| / max|b| over the whole sample). Tolerances and why:

- C double vs CasADi, CasADi vs SymPy: 1e-10 (two evaluations of one formula;
  they agree to ~1e-14, the margin absorbs ill-conditioned sample points);
  C float vs CasADi: 1e-4 (float epsilon 6e-8 times the condition of Riemann).
- fd_vs_generated: three nested Richardson central differences with h = 4e-3
  (numeric_geometry.STEP); truncation O(h⁴) and roundoff O(eps/h³) are both
  near 1e-9, so metric 1e-8, Christoffel 1e-7, curvature 1e-6.
- closed forms (Hess F by two nested differences): 1e-7.
- Gauss–Bonnet: the triangles' sides are RK4 geodesics (h = 1/800 of the
  side) and the area integral is Gauss–Legendre × Simpson; 1e-7 absolute.
- steppers vs solve_ivp (DOP853, rtol 1e-12): RK4 with h = 1e-3 has error
  O(h⁴) ≈ 1e-12; tolerance 1e-9. Speed conservation: 1e-10.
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
from geoswarm.codegen.potential import Metric, Potential
from geoswarm.runtime.backends import CLibrary
from geoswarm.runtime.backends.source import source_function
from geoswarm.runtime.progress import bar as progress_bar

from .finite_diff import graph_metric, numeric_geometry, richardson_grad, richardson_hessian
from .gauss_bonnet import gauss_bonnet_rows
from .rows import Row, check, skipped

SAMPLE_FNS = (
    "metric",
    "metric_inv",
    "christoffel",
    "riemann",
    "ricci",
    "scalar_curvature",
    "gaussian_curvature",
    "sectional_curvature",
    "geodesic_rhs",
    "jacobi_rhs",
    "geodesic_rk4",
    "jacobi_rk4",
)
STEP_H = 0.01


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
        self.lo, self.hi, self.n = lo, hi, n
        self.x = rng.uniform(lo, hi, (points, n))
        self.vel = rng.uniform(-1, 1, (points, 3 * n))
        u = rng.uniform(-1, 1, (points, n)) + np.eye(n)[0]
        v = rng.uniform(-1, 1, (points, n))
        v -= (np.sum(u * v, 1) / np.sum(u * u, 1))[:, None] * u
        self.u, self.v = u, v + 0.1 * np.eye(n)[1]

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


def _c_eval(lib: CLibrary, fn: str, X: np.ndarray, extra: Sequence[np.ndarray], p: list[float]) -> np.ndarray:
    if fn.endswith("_rk4"):
        return lib.step(fn, X, p, STEP_H, check=False)
    return lib.call(fn, X, p, *extra, check=False)


def _casadi_eval(
    funcs: dict[str, Any], fn: str, X: np.ndarray, extra: Sequence[np.ndarray], p: list[float]
) -> np.ndarray:
    f = funcs[fn].map(X.shape[0])
    pm = np.tile(np.asarray(p, float).reshape(-1, 1), (1, X.shape[0]))
    args = [X.T, pm] + ([np.full((1, X.shape[0]), STEP_H)] if fn.endswith("_rk4") else [e.T for e in extra])
    return np.array(f(*args)).T


def code_rows(folder: Path, manifest: Manifest, sample: Sample, p: list[float], funcs: dict[str, Any]) -> list[Row]:
    """Every C function, double and float builds, against its CasADi function on the same sample."""
    rows = []
    names = [fn for fn in SAMPLE_FNS if fn in manifest.functions]
    for precision, tol in (("double", 1e-10), ("float", 1e-4)):
        lib = CLibrary(folder, precision)
        for fn in names:
            X, extra = sample.inputs(fn)
            if precision == "float":
                X, extra = X.astype(np.float32).astype(float), [e.astype(np.float32).astype(float) for e in extra]
            want = _casadi_eval(funcs, fn, X, extra, p)
            rows.append(check(f"c_{precision}_vs_casadi", fn, _c_eval(lib, fn, X, extra, p), want, tol))
    return rows


def sympy_rows(geom: Geometry, sample: Sample, p: list[float], funcs: dict[str, Any]) -> list[Row]:
    """Every CasADi function against ``sympy.lambdify`` of the Geometry's expressions."""
    rows = []
    for spec in geom.functions():
        if spec.rhs:
            continue
        syms = [s for _, group in spec.inputs for s in group]
        f = sp.lambdify((*syms, *geom.params), list(spec.outputs), "numpy")
        X, extra = sample.inputs(spec.name)
        cols = [*X.T, *(c for e in extra for c in e.T), *p]
        want = np.stack([np.broadcast_to(np.asarray(v, float), (X.shape[0],)) for v in f(*cols)], axis=1)
        rows.append(check("casadi_vs_sympy", spec.name, _casadi_eval(funcs, spec.name, X, extra, p), want, 1e-10))
    return rows


def fd_rows(source: Potential | Metric, lib: CLibrary, X: np.ndarray, p: list[float]) -> list[Row]:
    """Metric to curvature from nested Richardson differences of F (or g) alone, against the C library."""
    ev = source_function(source, p)
    gfun = graph_metric(ev) if isinstance(source, Potential) else ev
    num = numeric_geometry(gfun, X)
    tols = {
        "metric": 1e-8,
        "christoffel": 1e-7,
        "riemann": 1e-6,
        "ricci": 1e-6,
        "scalar_curvature": 1e-6,
        "gaussian_curvature": 1e-6,
    }
    return [check("fd_vs_generated", q, lib.call(q, X, p, check=False), num[q], tols[q]) for q in num]


def closed_rows(source: Potential | Metric, lib: CLibrary, X: np.ndarray, p: list[float]) -> list[Row]:
    """K = det(Hess F)/W⁴ and the Gauss equation R_abcd = h_ac h_bd − h_ad h_bc, Hess F by differences."""
    if not isinstance(source, Potential):
        why = "closed forms hold for graphs of a potential; this folder is a general metric"
        return [skipped("closed_form_gaussian", "gaussian_curvature", why), skipped("gauss_equation", "riemann", why)]
    F = source_function(source, p)
    n = source.dim
    dF = richardson_grad(F, X)
    H = richardson_hessian(F, X)
    W2 = 1 + np.sum(dF**2, axis=1)
    rows = []
    if n == 2:
        K = np.linalg.det(H) / W2**2
        rows.append(
            check("closed_form_gaussian", "gaussian_curvature", lib.call("gaussian_curvature", X, p)[:, 0], K, 1e-7)
        )
    else:
        rows.append(skipped("closed_form_gaussian", "gaussian_curvature", "Gaussian curvature needs n = 2"))
    h = H / np.sqrt(W2)[:, None, None]
    gauss = np.einsum("xac,xbd->xabcd", h, h) - np.einsum("xad,xbc->xabcd", h, h)
    g = lib.call("metric", X, p).reshape(-1, n, n)
    R = lib.call("riemann", X, p).reshape(-1, n, n, n, n)
    rows.append(check("gauss_equation", "riemann_lower", np.einsum("xae,xebcd->xabcd", g, R), gauss, 1e-7))
    return rows


def stepper_rows(lib: CLibrary, funcs: dict[str, Any], sample: Sample, p: list[float], count: int = 12) -> list[Row]:
    """C steppers over one unit of arclength against DOP853 on the CasADi RHS, and speed conservation."""
    rows = []
    n = sample.n
    count = min(count, sample.x.shape[0])
    X = sample.x[:count]
    g = lib.call("metric", X, p).reshape(-1, n, n)
    v = sample.vel[:count, :n]
    v = v / np.sqrt(np.einsum("xi,xij,xj->x", v, g, v))[:, None]  # unit metric speed: one unit of arclength
    jac0 = np.hstack([X, v, sample.vel[:count, n:]])
    steps = 1000
    for fn, rhs, S0 in (("geodesic_rk4", "geodesic_rhs", jac0[:, : 2 * n]), ("jacobi_rk4", "jacobi_rhs", jac0)):
        got = lib.step(fn, S0, p, 1.0 / steps, steps=steps, check=False)
        f = funcs[rhs]
        want = np.array(
            [
                solve_ivp(
                    lambda t, s, f=f: np.array(f(s, p)).ravel(), (0, 1), s0, method="DOP853", rtol=1e-12, atol=1e-12
                ).y[:, -1]
                for s0 in S0
            ]
        )
        rows.append(check("steppers_vs_solve_ivp", fn, got, want, 1e-9))
        if fn == "geodesic_rk4":
            g1 = lib.call("metric", got[:, :n], p).reshape(-1, n, n)
            speed = np.sqrt(np.einsum("xi,xij,xj->x", got[:, n:], g1, got[:, n:]))
            rows.append(check("speed_conservation", "geodesic_rk4", speed, np.ones(count), 1e-10))
    return rows


def verify(
    folder: str | Path,
    points: int = 1000,
    seed: int = 0,
    box: float | None = None,
    params: dict[str, float] | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """Run every check of docs/cli.md (``verify``) on ``folder``; returns ``{"pass", "checks"}``.

    ``progress`` shows a bar over the five groups of checks on stderr.
    """
    folder = Path(folder)
    if points < 1:
        raise InputError(f"points must be at least 1 (got {points})", param="points")
    if box is not None and not box > 0:
        raise InputError(f"box must be positive (got {box})", param="box")
    manifest = Manifest.read(folder)
    p = manifest.param_values(params)
    source = manifest.source()
    sample = Sample(manifest, points, seed, box)
    funcs = load_casadi(folder)
    lib = CLibrary(folder, "double")
    fd_x = sample.x[: min(points, 200)]
    groups: list[tuple[str, Callable[[], list[Row]]]] = [
        ("C vs CasADi", lambda: code_rows(folder, manifest, sample, p, funcs)),
        ("CasADi vs SymPy", lambda: sympy_rows(derive(source), sample, p, funcs)),
        ("finite differences", lambda: fd_rows(source, lib, fd_x, p) + closed_rows(source, lib, fd_x, p)),
        (
            "Gauss-Bonnet",
            lambda: (
                gauss_bonnet_rows(lib, sample, p, seed)
                if manifest.dim == 2
                else [skipped("gauss_bonnet", "angle_excess", "Gauss-Bonnet for geodesic triangles needs n = 2")]
            ),
        ),
        ("steppers", lambda: stepper_rows(lib, funcs, sample, p)),
    ]
    rows: list[Row] = []
    with progress_bar(len(groups), "verify", progress, unit="group") as bar:
        for name, run in groups:
            bar.set_postfix_str(name)
            rows += run()
            bar.update()
    return {"pass": all(r["pass"] for r in rows if r["pass"] is not None), "checks": rows}


def format_table(result: dict[str, Any]) -> str:
    """The verify rows as a table for people, with a closing verdict line."""
    lines = [f"{'check':24} {'quantity':22} {'max_abs':>10} {'max_rel':>10} {'tol':>8}  result"]
    for r in result["checks"]:
        if r["pass"] is None:
            lines.append(f"{r['name']:24} {r['quantity']:22} {'':>10} {'':>10} {'':>8}  skipped: {r['skipped']}")
            continue
        lines.append(
            f"{r['name']:24} {r['quantity']:22} {r['max_abs']:10.2e} {r['max_rel']:10.2e} {r['tol']:8.0e}  "
            + ("pass" if r["pass"] else "FAIL")
        )
    failed = [f"{r['name']}/{r['quantity']}" for r in result["checks"] if r["pass"] is False]
    lines.append("all checks pass" if not failed else f"FAILED: {', '.join(failed)}")
    return "\n".join(lines)
