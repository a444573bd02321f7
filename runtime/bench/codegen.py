"""``geoswarm bench codegen``, ``bench generate`` and ``bench c``: derivation against sympy.diffgeom, generating
every file against SymForce, C against CasADi and lambdify."""

from __future__ import annotations

import math
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from geoswarm.codegen.c_templates import render

from .core import OPT_FLAGS, Row, compile_timer, golden_copy, median_time, row, run_peer, run_peer_values, run_timer
from .peers import SYMFORCE_KERNEL

CODEGEN_CASES = [
    ("elliptic", "(x**2+y**2)/a", "x,y", "a"),
    ("hyperbolic", "(x**2-y**2)/a", "x,y", "a"),
    ("sincos", "sin(x/a)+cos(y/a)", "x,y", "a"),
    ("wavy3", "sin(x)*cos(y) + z**2/4 + x*y*z/5", "x,y,z", ""),
]

# The peer: Γ, Riemann and scalar curvature through sympy.diffgeom, timed inside its own process.
DIFFGEOM_PEER = r"""
import sys, time
import sympy as sp
from sympy.diffgeom import (CoordSystem, Manifold, Patch, TensorProduct, metric_to_Christoffel_2nd,
                            metric_to_Ricci_components, metric_to_Riemann_components)
expr, coords, params = sys.argv[1], sys.argv[2].split(","), [p for p in sys.argv[3].split(",") if p]
syms = sp.symbols(coords, real=True)
ns = {c: s for c, s in zip(coords, syms)}
ns.update({p: sp.Symbol(p, real=True) for p in params})
t0 = time.perf_counter()
F = sp.parse_expr(expr, local_dict=ns)  # trusted: the benchmark's own fixed cases
n = len(syms)
M = Manifold("M", n); P = Patch("P", M); C = CoordSystem("C", P, syms)
dx = C.base_oneforms()
d1 = [sp.diff(F, s) for s in syms]
g = sp.Matrix(n, n, lambda i, j: sp.KroneckerDelta(i, j) + d1[i] * d1[j])
metric = sum(g[i, j] * TensorProduct(dx[i], dx[j]) for i in range(n) for j in range(n))
Gam = metric_to_Christoffel_2nd(metric)
Rie = metric_to_Riemann_components(metric)
Ric = metric_to_Ricci_components(metric)
ginv = g.inv()
S = sum(ginv[i, j] * Ric[i, j] for i in range(n) for j in range(n))
print(time.perf_counter() - t0)
"""


def bench_codegen(repeats: int = 5) -> list[Row]:
    """Median time of derive + CasADi emit per case, beside sympy.diffgeom for Γ, Riemann and scalar curvature."""
    from sympy.core.cache import clear_cache

    from geoswarm.codegen import Potential, derive
    from geoswarm.codegen.casadi_emit import build_functions

    rows = []
    for name, expr, coords, params in CODEGEN_CASES:
        pot = Potential.parse(expr, coords.split(","), {p: None for p in params.split(",") if p}, name=name)

        def job() -> None:
            clear_cache()  # cold SymPy cache each time, as in a fresh process
            build_functions(derive(pot))

        ours = median_time(job, repeats)
        peer = run_peer(DIFFGEOM_PEER, [expr, coords, params])
        rows.append(
            row(
                "codegen",
                f"{name}: {expr}",
                ours,
                "s",
                "sympy.diffgeom",
                peer,
                "timeout" if peer is None else "derive + CasADi emit vs diffgeom Γ, Riemann, scalar",
            )
        )
    return rows


def cyclic(n: int) -> str:
    """F = Σ sin(xᵢ/a)·cos(xᵢ₊₁/a) + xᵢ²/10 over a cycle of n coordinates: the generation-scaling case."""
    return " + ".join(f"sin(x{i}/a)*cos(x{(i + 1) % n}/a) + x{i}**2/10" for i in range(n))


GENERATE_SIZES = (2, 3, 4, 5, 6, 7, 8)
GOAL_N6_S = 0.8  # issue 21, goal 5: n = 6, every file, in at most this many seconds


def _generate_timed(n: int) -> tuple[float, dict[str, float]]:
    """Wall seconds to write every file of the cyclic folder of dimension n from a cold SymPy cache (as a fresh
    process has), and the seconds of each stage of :data:`geoswarm.codegen.folder.STAGES`."""
    from sympy.core.cache import clear_cache

    from geoswarm.codegen import Potential
    from geoswarm.codegen.folder import write_generated

    pot = Potential.parse(cyclic(n), [f"x{i}" for i in range(n)], {"a": None}, name=f"cyc{n}")
    stages: dict[str, float] = {}
    last: list[Any] = []

    def stage(name: str) -> None:
        now = time.perf_counter()
        if last:
            stages[last[0]] = now - last[1]
        last[:] = [name, now]

    with tempfile.TemporaryDirectory() as tmp:
        clear_cache()
        t0 = time.perf_counter()
        write_generated(pot, Path(tmp) / pot.name, progress=stage)
        total = time.perf_counter() - t0
    stages[last[0]] = t0 + total - last[1]
    return total, stages


def _symforce_generate(n: int) -> tuple[float | None, str]:
    """SymForce's seconds to generate its fused Γ + Riemann + scalar kernel of the same F, in its own process."""
    coords = ",".join(f"x{i}" for i in range(n))
    with tempfile.TemporaryDirectory() as tmp:
        args = [cyclic(n), coords, "a", "christoffel,riemann,scalar_curvature", tmp]
        try:
            values = run_peer_values(SYMFORCE_KERNEL, args, cap=300)
        except RuntimeError as exc:
            return None, str(exc)
    return (values[0], "") if values else (None, "timeout")


def bench_generate(sizes: tuple[int, ...] = GENERATE_SIZES) -> list[Row]:
    """Seconds to generate every file of the cyclic potential for each n, beside SymForce generating its fused
    Γ + Riemann + scalar kernel of the same F (each n side by side); each row's note splits our time into
    derive / CasADi / C (CSE, printing, the self-test's references) / manifest. Then the growth exponent from
    n = 3 to 6 and the verdicts of issue 21's goal 5: ahead of SymForce at every n, and n = 6 in
    :data:`GOAL_N6_S` seconds."""
    rows, ours, ahead = [], {}, {}
    short = {"deriving geometry": "derive", "building CasADi functions": "casadi", "printing C": "C"}
    for n in sizes:
        ours[n], stages = _generate_timed(n)
        peer, note = _symforce_generate(n)
        if peer is not None:
            ahead[n] = peer > ours[n]
        split = ", ".join(f"{short.get(k, 'manifest')} {v:.2f}" for k, v in stages.items())
        note = f"{note}; ours: {split} s" if note else f"ours: {split} s"
        rows.append(row("generate", f"cyclic n={n}", ours[n], "s", "symforce codegen (Γ+R+S kernel)", peer, note))
    if 3 in ours and 6 in ours:
        k = math.log(ours[6] / ours[3]) / math.log(2)
        note = f"time ~ n^k; goal k <= 2: {'met' if k <= 2 else 'missed'} (SymPy's CSE and tree building)"
        rows.append(row("generate", "growth exponent n=3..6", k, "", note=note))
    if ahead:
        behind = [str(n) for n, ok in ahead.items() if not ok]
        verdict = "met" if not behind else f"missed at n = {', '.join(behind)}"
        rows.append(row("generate", f"goal: ahead of symforce at n={min(ahead)}..{max(ahead)}", None, "", note=verdict))
    if 6 in ours:
        verdict = "met" if ours[6] <= GOAL_N6_S else f"missed by {ours[6] - GOAL_N6_S:.2g} s"
        rows.append(row("generate", f"goal: n=6 every file <= {GOAL_N6_S} s", ours[6], "s", note=verdict))
    return rows


def _c_ns_per_point(folder: Path, name: str) -> float:
    """The median ns/point of the folder's C christoffel + gaussian_curvature (its own translation unit)."""
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "timer.c"
        src.write_text(render("bench/c_timer.c.j2", prefix=name, macro=name.upper()))
        exe = compile_timer(src, Path(tmp) / "timer", (folder,), sources=(folder / f"{name}.c",))
        return run_timer(exe).ns[0]


def bench_c(points: int = 100_000, m4: bool = True) -> list[Row]:
    """ns per point of christoffel + gaussian_curvature: C loop vs CasADi VM (map) vs sympy.lambdify (NumPy);
    with ``m4``, also the Cortex-M4 ``.text`` sizes."""
    rows = []
    for name in ("elliptic", "hyperbolic", "sincos"):
        with golden_copy(name) as folder:  # everything that reads the folder stays inside the copy's lifetime
            rows += _c_rows(folder, name, points)
    return rows + (_m4_size_rows() if m4 else [])


def _c_rows(folder: Path, name: str, points: int) -> list[Row]:
    import sympy as sp

    from geoswarm.codegen import derive
    from geoswarm.codegen.folder import load_casadi
    from geoswarm.codegen.manifest import Manifest

    rng = np.random.default_rng(0)
    c_ns = _c_ns_per_point(folder, name)
    c_flags = " ".join(OPT_FLAGS)
    funcs = load_casadi(folder)
    X = rng.uniform(-2, 2, (2, points))
    P = np.full((1, points), 2.0)
    fG, fK = funcs["christoffel"].map(points), funcs["gaussian_curvature"].map(points)
    ca_s = median_time(lambda: (fG(X, P), fK(X, P)), 5)
    geom = derive(Manifest.read(folder).source())
    lam = sp.lambdify((*geom.coords, *geom.params), [*sp.flatten(geom.christoffel), geom.gaussian_curvature], "numpy")
    lam_s = median_time(lambda: lam(X[0], X[1], P[0]), 5)
    peers = [
        ("casadi VM (map)", ca_s, f"medians: of 5 calls over {points:g} points, and of 15 x 20480 C calls ({c_flags})"),
        ("sympy.lambdify numpy", lam_s, f"medians: of 5 calls vectorised over {points:g} points, and of the C loop"),
    ]
    return [
        row("c", f"{name} christoffel+gaussian_curvature", c_ns, "ns/point", peer, secs / points * 1e9, note)
        for peer, secs, note in peers
    ]


def _m4_size_rows() -> list[Row]:
    from geoswarm.runtime.build import build_m4

    rows = []
    if shutil.which("arm-none-eabi-gcc") is None:
        return [row("c", "cortex-m4 .text", None, "B", note="arm-none-eabi-gcc not installed")]
    for name in ("elliptic", "hyperbolic", "sincos", "wavy3"):
        for precision in ("float", "double"):
            with golden_copy(name) as folder:
                sizes = build_m4(folder, precision).sizes or {}
            rows.append(
                row(
                    "c",
                    f"{name} cortex-m4 {precision} {name}.o .text",
                    sizes["text"],
                    "B",
                    note=f"data {sizes['data']} B, bss {sizes['bss']} B",
                )
            )
    return rows
