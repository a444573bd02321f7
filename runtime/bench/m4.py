# ruff: noqa: E501  (the counting program is C text inside a string)
"""``geoswarm bench m4``: instructions per call on an emulated Cortex-M4F, geoswarm's float C beside CasADi's.

qemu's ``-icount shift=0,sleep=off`` runs one instruction per nanosecond of
virtual time, and the board's SysTick counts that time at the 25 MHz core
clock, so one tick is 40 instructions: a count that does not depend on the
host's load. Each function runs ``REPS`` times between two SysTick reads,
less an empty loop; a block of 1000 ``nop``s calibrates the scale.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

from .core import Row, golden_copy, row

REPS = 500
NS_PER_TICK = 40  # 25 MHz SysTick, one instruction per ns under -icount shift=0
CASES = ("elliptic", "sincos")
# Counted with this program on the goldens of 15f9512 (before the unrolled steppers and the summed checks).
BEFORE = {
    "elliptic": {"geodesic_rk4": 492, "jacobi_rk4": 936, "odmd_update": 127},
    "sincos": {"geodesic_rk4": 1054, "jacobi_rk4": 1590, "odmd_update": 127},
}

COUNTER = r"""
#include <stdio.h>
#include "@p@.h"
#include "@p@_odmd.h"
#include "peer.h"
#define SYST_CSR (*(volatile unsigned long *)0xE000E010UL)
#define SYST_RVR (*(volatile unsigned long *)0xE000E014UL)
#define SYST_CVR (*(volatile unsigned long *)0xE000E018UL)
#define REPS @REPS@
static unsigned long long total = 0;
static unsigned long last = 0;
static unsigned long long ticks(void)
{
    unsigned long now = SYST_CVR;
    total += (last - now) & 0xFFFFFFUL;
    last = now;
    return total;
}
__attribute__((noinline)) static void nops1000(void) { __asm__ volatile(".rept 1000\n\tnop\n\t.endr"); }
int main(void)
{
    @p@_real st[@P@_JACOBI_STATE_LEN] = {0}, p[@P@_NPARAM + 1] = {2}, buf[@P@_JACOBI_STATE_LEN];
    static @p@_odmd m;
    @p@_real X[@P@_ODMD_N * 2 * @P@_ODMD_N], Y[@P@_ODMD_N * 2 * @P@_ODMD_N], x[@P@_ODMD_N], y[@P@_ODMD_N];
    const casadi_real *arg[8]; casadi_real *res[4]; casadi_real w[4096]; casadi_int iw[64];
    unsigned long long t0, base;
    int i, rc = 0;
    for (i = 0; i < @P@_DIM; ++i) { st[i] = 0.1f * (i + 1); st[@P@_DIM + i] = i == 0 ? 0.6f : 0.8f; }
    st[3 * @P@_DIM] = 0.3f;
    for (i = 0; i < @P@_ODMD_N * 2 * @P@_ODMD_N; ++i) { X[i] = (@p@_real)((i * 37) % 11) / 11; Y[i] = 0.9f * X[i]; }
    for (i = 0; i < @P@_ODMD_N; ++i) { x[i] = 0.3f + 0.1f * i; y[i] = 0.29f + 0.1f * i; }
    SYST_RVR = 0xFFFFFFUL; SYST_CVR = 0; SYST_CSR = 5; last = SYST_CVR;
    t0 = ticks(); for (i = 0; i < REPS; ++i) nops1000(); printf("calib %llu\n", ticks() - t0);
    t0 = ticks(); for (i = 0; i < REPS; ++i) __asm__ volatile(""); base = ticks() - t0;
    t0 = ticks(); for (i = 0; i < REPS; ++i) rc |= @p@_geodesic_rk4(st, p, 0.001f); printf("geodesic_rk4 %llu\n", ticks() - t0 - base);
    t0 = ticks(); for (i = 0; i < REPS; ++i) rc |= @p@_jacobi_rk4(st, p, 0.001f); printf("jacobi_rk4 %llu\n", ticks() - t0 - base);
    rc |= @p@_odmd_init(&m, X, Y, 2 * @P@_ODMD_N, 1);
    t0 = ticks(); for (i = 0; i < REPS; ++i) rc |= @p@_odmd_update(&m, x, y); printf("odmd_update %llu\n", ticks() - t0 - base);
    arg[1] = p; arg[2] = buf; buf[0] = 0.001f; res[0] = buf + 1;
    arg[0] = st;
    t0 = ticks(); for (i = 0; i < REPS; ++i) geodesic_rk4(arg, res, iw, w, 0); printf("casadi_geodesic_rk4 %llu\n", ticks() - t0 - base);
    t0 = ticks(); for (i = 0; i < REPS; ++i) jacobi_rk4(arg, res, iw, w, 0); printf("casadi_jacobi_rk4 %llu\n", ticks() - t0 - base);
    printf("rc %d\n", rc);
    return 0;
}
"""


def _casadi_peer(folder: Path, dest: Path) -> None:
    """CasADi's own C for the two saved steppers, in float, as ``peer.c`` and ``peer.h``."""
    import casadi as ca

    cg = ca.CodeGenerator("peer.c", {"with_header": True, "casadi_real": "float", "casadi_int": "int"})
    for fn in ("geodesic_rk4", "jacobi_rk4"):
        cg.add(ca.Function.load(str(folder / "casadi" / f"{fn}.casadi")))
    cg.generate(str(dest) + "/")


def count(name: str) -> dict[str, float]:
    """Instructions per call of the float steppers and the DMD update of golden ``name``, and CasADi's."""
    from geoswarm.runtime.build import M4_FLAGS, QEMU, _m4_startup

    flags = [*M4_FLAGS[:5], "-std=c99", f"-D{name.upper()}_REAL_FLOAT"]
    link = ["--specs=rdimon.specs", "-Wl,--gc-sections", "-Wl,--undefined=geoswarm_vectors"]
    link.append("-Wl,--section-start=.vectors=0x0")
    with golden_copy(name) as folder, tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        _casadi_peer(folder, d)
        src = COUNTER.replace("@p@", name).replace("@P@", name.upper()).replace("@REPS@", str(REPS))
        (d / "count.c").write_text(src)
        (d / "start.c").write_text(_m4_startup())
        objs = [str(d / f) for f in ("start.c", "count.c", "peer.c")]
        objs += [str(folder / f"{name}.c"), str(folder / f"{name}_odmd.c"), "-lm"]
        cmd = ["arm-none-eabi-gcc", *flags, f"-I{folder}", f"-I{d}", *link, *objs, "-o", str(d / "count.elf")]
        subprocess.run(cmd, check=True, capture_output=True)
        qemu = [*QEMU[:-1], "-icount", "shift=0,sleep=off", "-kernel", str(d / "count.elf")]
        out = subprocess.run(qemu, check=True, capture_output=True, text=True, timeout=120).stdout
    vals = {k: int(v) for k, v in (line.split() for line in out.splitlines() if line.strip())}
    if vals.pop("rc") != 0:
        raise RuntimeError(f"{name}: a counted call failed on the Cortex-M4")
    scale = REPS * 1000 / vals.pop("calib")  # instructions per tick, measured (≈ NS_PER_TICK)
    return {"per_tick": scale, **{k: v * scale / REPS for k, v in vals.items()}}


def bench_m4() -> list[Row]:
    """Rows of instructions per call (float build) beside CasADi's float C and the counts before this release."""
    if shutil.which("arm-none-eabi-gcc") is None or shutil.which("qemu-system-arm") is None:
        return [row("m4", "instructions per call", None, "instr", note="needs gcc-arm-none-eabi and qemu-system-arm")]
    rows = []
    for name in CASES:
        got = count(name)
        for fn in ("geodesic_rk4", "jacobi_rk4", "odmd_update"):
            before = BEFORE[name][fn]
            change = f"before {before} ({100 * (got[fn] - before) / before:+.0f} %)"
            rows.append(row("m4", f"{name} {fn} (float)", got[fn], "instr", "before this release", before, change))
            if f"casadi_{fn}" in got:
                rows.append(
                    row("m4", f"{name} {fn} (float)", got[fn], "instr", "casadi C (float)", got[f"casadi_{fn}"])
                )
    return rows
