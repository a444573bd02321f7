"""``geoswarm bench verify``, ``bench swarm`` and ``bench dmd``: the runtime against SciPy/NumPy and ``odmd``."""

from __future__ import annotations

import shutil
import statistics
import subprocess
import tempfile
import time
from collections.abc import Callable, Sequence
from importlib import resources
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
        return _bench_swarm(folder, lib, repeats, step) + _bench_large(folder, lib)


def _bench_large(folder: Path, lib: Any, followers: int = 2000, T: float = 50.0) -> list[Row]:
    """A long run (10⁶ agent-steps): wall time against the time inside the C steppers (the work that cannot
    go), and the peak Python heap per agent-step (tracemalloc)."""
    import tracemalloc

    from geoswarm.runtime.swarm import SwarmConfig, run_swarm

    cfg = SwarmConfig(head=(0.0, 0.0, 1.0, 0.0), followers=followers, d=0.001, ts=0.1, T=T, params=[2.0])
    inside = [0.0]
    step = lib.step

    def timed_step(*args: Any, **kw: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return step(*args, **kw)
        finally:
            inside[0] += time.perf_counter() - t0

    lib.step = timed_step
    try:
        t0 = time.perf_counter()
        run_swarm(lib, cfg)
        wall = time.perf_counter() - t0
    finally:
        lib.step = step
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
        row("swarm", case, wall, "s", "time inside the C steppers", inside[0], f"goal <= 1.3x the stepping: {verdict}"),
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


ODMD_TIMER = r"""
#include <stdio.h>
#include <time.h>
#include "sincos_odmd.h"
#define NN SINCOS_ODMD_N
#define PAIRS 256
static sincos_real X[NN * (NN + 1)], Y[NN * (NN + 1)], xs[PAIRS][NN], ys[PAIRS][NN];
int main(void)
{
    static sincos_odmd m;
    struct timespec t0, t1;
    double best = 1e30;
    unsigned long seed = 1UL;
    int i, j, rep, r;
    for (i = 0; i < NN * (NN + 1); ++i) {
        seed = seed * 1103515245UL + 12345UL;
        X[i] = (double)(seed >> 16 & 1023) / 512.0 - 1.0;
        seed = seed * 1103515245UL + 12345UL;
        Y[i] = (double)(seed >> 16 & 1023) / 512.0 - 1.0;
    }
    for (i = 0; i < PAIRS; ++i)
        for (j = 0; j < NN; ++j) {
            seed = seed * 1103515245UL + 12345UL;
            xs[i][j] = (double)(seed >> 16 & 1023) / 512.0 - 1.0;
            ys[i][j] = 0.9 * xs[i][j];
        }
    if (sincos_odmd_init(&m, X, Y, NN + 1, 1.0) != 0) return 1;
    for (rep = 0; rep < 15; ++rep) {
        int reps = NN > 100 ? 1 : NN > 10 ? 4 : 400;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        for (r = 0; r < reps; ++r)
            for (i = 0; i < PAIRS; ++i) sincos_odmd_update(&m, xs[i], ys[i]);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        {
            double ns = ((double)(t1.tv_sec - t0.tv_sec) * 1e9 + (double)(t1.tv_nsec - t0.tv_nsec)) / (reps * PAIRS);
            if (ns < best) best = ns;
        }
    }
    fprintf(stderr, "%g\n", m.A[0]);
    printf("%.3f\n", best);
    return 0;
}
"""


def _c_odmd_ns(folder: Path, n: int) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        src, exe = Path(tmp) / "t.c", Path(tmp) / "t"
        src.write_text(ODMD_TIMER)
        subprocess.run(
            [
                "cc",
                "-std=gnu99",
                "-O2",
                f"-DSINCOS_ODMD_N={n}",
                f"-I{folder}",
                str(src),
                str(folder / "sincos_odmd.c"),
                "-lm",
                "-o",
                str(exe),
            ],
            check=True,
            capture_output=True,
        )
        return float(subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout)


C_ODMD_MAX_N = 100  # 3·n² doubles of stack in NAME_odmd_init: 240 kB at 100, 24 MB at 1000


def _python_dmd_rows(n: int, updates: int, peer: Any, rng: np.random.Generator) -> tuple[list[Row], float]:
    """Rows of geoswarm's Python update at size n beside ``odmd`` (as installed: default BLAS threads) and
    beside itself without the one-thread rule; returns them and geoswarm's seconds per update."""
    from geoswarm.runtime.control import OnlineDMD
    from geoswarm.runtime.control.blas_threads import blas_switch
    from geoswarm.runtime.control.odmd import SINGLE_THREAD_N

    count = updates if n <= 100 else max(20, updates // 10)  # the peer takes ~20 ms an update at n = 1000
    X, Y = rng.standard_normal((n, count + n + 1)), rng.standard_normal((n, count + n + 1))
    cols = [(X[:, t].copy(), Y[:, t].copy()) for t in range(n + 1, X.shape[1])]
    ours = OnlineDMD(n).initialize(X[:, : n + 1], Y[:, : n + 1])
    raw = OnlineDMD(n).initialize(X[:, : n + 1], Y[:, : n + 1])
    theirs = None
    if peer is not None:
        theirs = peer.OnlineDMD(n, 1.0)
        theirs.initialize(X[:, : n + 1], Y[:, : n + 1])
    switch = blas_switch()

    def peer_one_thread() -> None:
        before = switch.single() if switch else ()
        try:
            [theirs.update(x, y) for x, y in cols]
        finally:
            if switch:
                switch.restore(before)

    # interleaved rounds, so a noisy stretch of the machine slows every variant alike
    times: dict[str, list[float]] = {"ours": [], "raw": [], "peer": [], "peer1": []}
    for _ in range(3):
        times["ours"].append(median_time(lambda: [ours.update(x, y) for x, y in cols], 1))
        if n >= SINGLE_THREAD_N:  # the update as it was: BLAS on OpenBLAS's default threads (no checks)
            times["raw"].append(median_time(lambda: [raw._update_blas(x, y) for x, y in cols], 1))
        if theirs is not None:
            times["peer"].append(median_time(lambda: [theirs.update(x, y) for x, y in cols], 1))
            times["peer1"].append(median_time(peer_one_thread, 1))
    ns = {k: statistics.median(v) / len(cols) * 1e9 for k, v in times.items() if v}
    case = f"Python update n={n}"
    rule = f"one BLAS thread from n = {SINGLE_THREAD_N}" + ("" if switch else " (no OpenBLAS found: not applied)")
    if theirs is None:
        rows = [row("dmd", case, ns["ours"], "ns/update", note="odmd not installed")]
    else:
        note = (
            f"same data, weighting 1, odmd as installed (default BLAS threads); odmd on one thread {ns['peer1']:.0f} ns"
        )
        rows = [row("dmd", case, ns["ours"], "ns/update", "odmd.OnlineDMD.update", ns["peer"], f"{note}; {rule}")]
    if "raw" in ns:
        rows.append(
            row(
                "dmd",
                case,
                ns["ours"],
                "ns/update",
                "geoswarm on OpenBLAS's default threads",
                ns["raw"],
                "the same update without the one-thread rule",
                ("one thread", "default threads"),
            )
        )
    return rows, ns["ours"] * 1e-9


def _c_dmd_row(folder: Path, n: int, py_s: float) -> Row:
    """The generated C update at size n beside geoswarm's Python one (n <= C_ODMD_MAX_N)."""
    case = f"C sincos_odmd_update n={n}"
    if n > C_ODMD_MAX_N:
        note = f"not run: odmd_init keeps 3·n² reals on the stack (no malloc), {24 * n * n / 1e6:.0f} MB"
        return row("dmd", case, None, "ns/update", note=note)
    c_ns = _c_odmd_ns(folder, n)
    goal = "met" if c_ns <= 11e3 else "missed (SSE2 throughput; -march=native halves it)"
    note = "C timing loop, -O2, best of 15" + (f"; goal <= 11 us: {goal}" if n == 100 else "")
    return row("dmd", case, c_ns, "ns/update", "geoswarm Python OnlineDMD", py_s * 1e9, note, ("C", "Python"))


def bench_dmd(updates: int = 2000, sizes: tuple[int, ...] = (2, 4, 50, 100, 200, 300, 1000)) -> list[Row]:
    """Online-DMD update time per step for each n: Python beside the odmd package (and beside itself on
    OpenBLAS's default threads), and the C update for n <= 100."""
    from geoswarm.runtime.build import build_m4

    folder = Path(str(resources.files("geoswarm.generated"))) / "sincos"
    try:
        import odmd as peer
    except ImportError:
        peer = None
    rows = []
    rng = np.random.default_rng(0)
    for n in sizes:
        py_rows, py_s = _python_dmd_rows(n, updates, peer, rng)
        rows += [*py_rows, _c_dmd_row(folder, n, py_s)]
    if shutil.which("arm-none-eabi-gcc"):
        for precision in ("float", "double"):
            with golden_copy("sincos") as dest:
                sz = build_m4(dest, precision).odmd_sizes or {}
            rows.append(
                row(
                    "dmd",
                    f"cortex-m4 {precision} sincos_odmd.o .text",
                    sz.get("text"),
                    "B",
                    note=f"data {sz.get('data')} B, bss {sz.get('bss')} B",
                )
            )
    return rows
