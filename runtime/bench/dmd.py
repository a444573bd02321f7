"""``geoswarm bench dmd``: the online-DMD update in Python beside the ``odmd`` package (and beside itself on
OpenBLAS's default threads), and the generated C update."""

from __future__ import annotations

import shutil
import statistics
import subprocess
import tempfile
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from .core import Row, golden_copy, median_time, row

Array = npt.NDArray[np.float64]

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
    theirs: Any = None
    if peer is not None:
        theirs = peer.OnlineDMD(n, 1.0)
        theirs.initialize(X[:, : n + 1], Y[:, : n + 1])
    switch = blas_switch()

    def run(update: Callable[[Array, Array], object], one_thread: bool = False) -> Callable[[], None]:
        def job() -> None:
            before = switch.single() if switch and one_thread else ()
            try:
                for x, y in cols:
                    update(x, y)
            finally:
                if switch and one_thread:
                    switch.restore(before)

        return job

    jobs = {"ours": run(ours.update)}
    if n >= SINGLE_THREAD_N:  # the update as it was: BLAS on OpenBLAS's default threads (no checks)
        jobs["raw"] = run(raw._update_blas)
    if theirs is not None:
        jobs.update(peer=run(theirs.update), peer1=run(theirs.update, one_thread=True))
    # interleaved rounds, so a noisy stretch of the machine slows every variant alike
    times: dict[str, list[float]] = {k: [] for k in jobs}
    for _ in range(3):
        for k, job in jobs.items():
            times[k].append(median_time(job, 1))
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
