"""``geoswarm bench verify`` and ``bench swarm``: the runtime against SciPy and NumPy."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from .core import Row, golden_copy, median_time, row

if TYPE_CHECKING:
    from geoswarm.codegen.geometry import Geometry

Array = npt.NDArray[np.float64]
Peer = tuple[str, float, Array | None, str]  # name, seconds, positions (when it computes them), note


def bench_verify(repeats: int = 3) -> list[Row]:
    """Wall time of a full ``verify`` (N = 1000) for each paper potential (target: under 10 s)."""
    from geoswarm.runtime.check import verify

    rows = []
    for name in ("elliptic", "hyperbolic", "sincos"):
        with golden_copy(name) as folder:
            verify(folder, points=10)  # builds the host libraries once, outside the timing
            ok = []
            t = median_time(lambda: ok.append(verify(folder, points=1000).pass_), repeats)
        rows.append(
            row(
                "verify",
                f"{name} verify --points 1000",
                t,
                "s",
                note=f"median of {repeats}, all checks {'pass' if all(ok) else 'FAIL'}",
            )
        )
    return rows


def _numpy_rk4(f: Callable[..., Sequence[Any]], S: Array, d: float, N: int, step: float) -> tuple[float, Array]:
    """Fixed-step RK4 over all rows at once with a lambdified RHS; returns (seconds, states at i·d)."""

    def vec(S: Array) -> Array:
        return np.stack([np.broadcast_to(np.asarray(c, float), S.shape[:1]) for c in f(S.T, [2.0])], 1)

    t0 = time.perf_counter()
    m = max(1, round(d / step))
    h = d / m
    out = [S]
    for _ in range(N):
        for _ in range(m):
            k1 = vec(S)
            k2 = vec(S + h / 2 * k1)
            k3 = vec(S + h / 2 * k2)
            k4 = vec(S + h * k3)
            S = S + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(S)
    return time.perf_counter() - t0, np.stack(out, 1)


def _swarm_peers(
    geom: Geometry,
    X0: Array,
    N0: Array,
    J0: Array,
    d: float,
    N: int,
    step: float,
    rng: np.random.Generator,
    sample: int = 500,
) -> list[Peer]:
    """The three peer implementations of the orthogonal family; returns (name, seconds, positions or None)."""
    import sympy as sp
    from scipy.integrate import solve_ivp

    from geoswarm.codegen.geometry import state_symbols

    syms = (*geom.coords, *state_symbols("v", 2))
    f = sp.lambdify((syms, geom.params), list(geom.geodesic_rhs), "numpy")
    rhs = lambda t, y: np.array(f(y, [2.0]), dtype=float)  # noqa: E731
    tol = {"method": "RK45", "rtol": 1e-9, "atol": 1e-12}
    pairs = [(j, i) for j in range(X0.shape[0]) for i in range(1, N + 1)]
    pick = rng.choice(len(pairs), size=min(sample, len(pairs)), replace=False)
    t0 = time.perf_counter()
    for q in pick:
        j, i = pairs[q]
        solve_ivp(rhs, (0, i * d), np.hstack([X0[j], N0[j]]), **tol)
    per_pair = (time.perf_counter() - t0) / len(pick) * len(pairs)
    t0 = time.perf_counter()
    ivp = np.array(
        [
            solve_ivp(rhs, (0, N * d), np.hstack([X0[j], N0[j]]), t_eval=np.arange(N + 1) * d, **tol).y.T
            for j in range(X0.shape[0])
        ]
    )
    per_geo = time.perf_counter() - t0
    fj = sp.lambdify(
        ((*syms, *state_symbols("J", 2), *state_symbols("Jd", 2)), geom.params), list(geom.jacobi_rhs), "numpy"
    )
    numpy_geo, pos = _numpy_rk4(f, np.hstack([X0, N0]), d, N, step)
    numpy_jac, _ = _numpy_rk4(fj, np.hstack([X0, N0, J0]), d, N, step)
    return [
        (
            "solve_ivp per (geodesic, follower) pair, lambdify RHS",
            per_pair,
            None,
            f"{len(pick)} of {len(pairs)} pairs timed, extrapolated",
        ),
        ("solve_ivp per orthogonal geodesic, lambdify RHS", per_geo, ivp, "101 solves, rtol 1e-9"),
        (
            "vectorised NumPy RK4 over all geodesics, Jacobi system (same work as ours)",
            numpy_jac,
            None,
            f"same step {step}, 8-state Jacobi system as geoswarm integrates",
        ),
        ("vectorised NumPy RK4 over all geodesics, positions only", numpy_geo, pos, f"same step {step}"),
    ]


def bench_swarm(repeats: int = 5, step: float = 0.02) -> list[Row]:
    """The paper case (sincos a = 2, N = 100, T = 10, t_s = 0.1, d = 0.1) end to end vs three peers."""

    from geoswarm.runtime.backends import load

    with golden_copy("sincos") as folder:
        lib = load(folder)
        return _bench_swarm(folder, lib, repeats, step) + _bench_large(folder, lib) + bench_simulate(folder)


def _bench_large(folder: Path, lib: Any, followers: int = 2000, T: float = 50.0) -> list[Row]:
    """A long run (10⁶ agent-steps): wall time against the time inside the C steppers (the work that cannot
    go), and the peak Python heap per agent-step (tracemalloc)."""
    import tracemalloc

    from geoswarm.runtime.swarm import SwarmConfig, run_swarm

    cfg = SwarmConfig(head=(0.0, 0.0, 1.0, 0.0), followers=followers, d=0.001, ts=0.1, T=T, params=[2.0])
    inside = [0.0]
    originals = {name: getattr(lib, name) for name in ("step", "march") if hasattr(lib, name)}

    def timed(fn: Callable[..., Any]) -> Callable[..., Any]:
        def call(*args: Any, **kw: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return fn(*args, **kw)
            finally:
                inside[0] += time.perf_counter() - t0

        return call

    for name, fn in originals.items():  # the lattice marches through march (C backend), the rest through step
        setattr(lib, name, timed(fn))
    try:
        t0 = time.perf_counter()
        run_swarm(lib, cfg)
        wall = time.perf_counter() - t0
    finally:
        for name, fn in originals.items():
            setattr(lib, name, fn)
    tracemalloc.start()
    run_swarm(lib, cfg)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    n = (cfg.steps + 1) * (followers + 1)
    case = f"sincos N={followers} T={T:g} ({n:.2g} agent-steps)"
    over = wall / inside[0]
    verdict = "met" if over <= 1.3 else f"missed: {over:.2g}x (the estimators are NumPy over the lattice)"
    heap = "met" if peak / n <= 120 else "missed"
    return [
        row(
            "swarm",
            case,
            wall,
            "s",
            "time inside the C steppers",
            inside[0],
            f"goal <= 1.3x the stepping: {verdict}",
            None,
        ),
        row("swarm", f"{case} peak heap", peak / n, "B/agent-step", note=f"tracemalloc; goal <= 120 B: {heap}"),
    ]


def _bench_swarm(folder: Path, lib: Any, repeats: int, step: float) -> list[Row]:
    import math

    from geoswarm.codegen import derive
    from geoswarm.runtime.swarm import PAD, SwarmConfig, build_lattice, run_swarm

    head = (0.0, 0.0, math.cos(math.pi / 18), math.sin(math.pi / 18))
    cfg = SwarmConfig(head=head, followers=100, d=0.1, ts=0.1, T=10.0, step=step, params=[2.0])
    ref = build_lattice(lib, SwarmConfig(**{**cfg.__dict__, "reference": True}))
    ours = median_time(lambda: run_swarm(lib, cfg), repeats)
    lat = build_lattice(lib, cfg)
    acc = float(np.max(np.abs(lat.x - ref.x)))
    geom = derive(lib.manifest.source())
    sl = slice(PAD, PAD + cfg.steps + 1)
    X0, N0, J0 = lat.x[sl, 0], lat.vel[sl, 0], np.hstack([lat.jac[sl, 0], lat.jac_d[sl, 0]])
    rows = [
        row(
            "swarm",
            "sincos a=2 N=100 T=10 ts=0.1 d=0.1 end to end",
            ours,
            "s",
            note=f"RK4 step {step}, max position error vs DOP853 reference {acc:.1e}",
        )
    ]
    for name, secs, pos, note in _swarm_peers(geom, X0, N0, J0, 0.1, 100, step, np.random.default_rng(0)):
        if pos is not None:
            note += f", max position error {float(np.max(np.abs(pos[..., :2] - ref.x[sl]))):.1e}"
        rows.append(row("swarm", "sincos paper case", ours, "s", name, secs, note))
    return rows


SIMULATE_CASE = (2000, 20.0)  # the bench's default: short; GEOSWARM_BENCH_SIMULATE=full runs issue 21's goal 3
SIMULATE_FULL = (10_000, 100.0)
_SIMULATE_CHILD = """
import json, resource, sys, time
from geoswarm.runtime.cli import main
c0 = time.process_time()
rc = main(sys.argv[1:])
ru = resource.getrusage(resource.RUSAGE_SELF)
print(json.dumps({"rc": rc, "cpu": ru.ru_utime + ru.ru_stime, "rss_kb": ru.ru_maxrss}), file=sys.stderr)
"""


def bench_simulate(folder: Path, case: tuple[int, float] | None = None) -> list[Row]:
    """``geoswarm simulate`` of issue 21's goal 3 (sincos a = 2, head at 10°, d = t_s = 0.1, default outputs:
    agents.npz, summary.json and the figure) in a fresh process: its wall time, with its CPU time and peak
    RSS in the note. ``case`` (followers, T): default SIMULATE_CASE, or SIMULATE_FULL (N = 10⁴, T = 100)
    when ``GEOSWARM_BENCH_SIMULATE=full``."""
    import json
    import os
    import subprocess
    import sys
    import tempfile

    full = os.environ.get("GEOSWARM_BENCH_SIMULATE", "").strip().lower() == "full"
    N, T = case or (SIMULATE_FULL if full else SIMULATE_CASE)
    head = "--head=0,0,cos(pi/18),sin(pi/18)"
    with tempfile.TemporaryDirectory() as tmp:
        argv = ["simulate", str(folder), "--param", "a=2", head, "--followers", str(N), "--d", "0.1", "--ts", "0.1"]
        argv += ["--T", f"{T:g}", "--out", str(Path(tmp) / "run"), "--json"]
        t0 = time.perf_counter()
        done = subprocess.run([sys.executable, "-c", _SIMULATE_CHILD, *argv], capture_output=True, text=True)
        wall = time.perf_counter() - t0
    usage = json.loads(done.stderr.strip().splitlines()[-1])
    n = (round(T / 0.1) + 1) * (N + 1)
    gb = usage["rss_kb"] * 1024 / 1e9
    goal = "goal at N=10^4, T=100: <= 15 s wall, <= 1.2 GB"
    note = f"CPU {usage['cpu']:.1f} s, peak RSS {gb:.2f} GB, {n:.2g} agent-steps, exit {usage['rc']}; {goal}"
    return [row("swarm", f"simulate sincos N={N} T={T:g} (default outputs, every core)", wall, "s", note=note)]
