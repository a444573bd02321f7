"""``geoswarm bench m4``: instructions per call on an emulated Cortex-M4F, geoswarm's float C beside CasADi's.

qemu's ``-icount shift=0,sleep=off`` runs one instruction per nanosecond of
virtual time, and the board's SysTick counts that time at the 25 MHz core
clock, so one tick is 40 instructions: a count that does not depend on the
host's load. Each function runs ``REPS`` times between two SysTick reads,
less an empty loop; a block of 1000 ``nop``s calibrates the scale (the
program: ``templates/c/bench/m4_count.c.j2``).
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

from geoswarm.codegen.c_templates import render

from ..toolchain import CORTEX_M4, compiler, qemu_command, startup_source
from .core import Row, golden_copy, row

REPS = 500
NS_PER_TICK = 40  # 25 MHz SysTick, one instruction per ns under -icount shift=0
CASES = ("elliptic", "sincos")
# Counted with this program on the goldens of 15f9512 (before the unrolled steppers and the summed checks).
BEFORE = {
    "elliptic": {"geodesic_rk4": 492, "jacobi_rk4": 936, "odmd_update": 127},
    "sincos": {"geodesic_rk4": 1054, "jacobi_rk4": 1590, "odmd_update": 127},
}


def _casadi_peer(folder: Path, dest: Path) -> None:
    """CasADi's own C for the two saved steppers, in float, as ``peer.c`` and ``peer.h``."""
    import casadi as ca

    cg = ca.CodeGenerator("peer.c", {"with_header": True, "casadi_real": "float", "casadi_int": "int"})
    for fn in ("geodesic_rk4", "jacobi_rk4"):
        cg.add(ca.Function.load(str(folder / "casadi" / f"{fn}.casadi")))
    cg.generate(str(dest) + "/")


def count(name: str) -> dict[str, float]:
    """Instructions per call of the float steppers and the DMD update of golden ``name``, and CasADi's."""
    m4 = CORTEX_M4
    # the library's flags without -ffunction-sections and the warnings: as the counts of BEFORE were made
    flags = [*m4.cpu_flags, *m4.opt_flags, *m4.std_flags, f"-D{name.upper()}_REAL_FLOAT"]
    with golden_copy(name) as folder, tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        _casadi_peer(folder, d)
        (d / "count.c").write_text(render("bench/m4_count.c.j2", prefix=name, macro=name.upper(), reps=REPS))
        (d / "start.c").write_text(startup_source(m4))
        objs = [str(d / f) for f in ("start.c", "count.c", "peer.c")]
        objs += [str(folder / f"{name}.c"), str(folder / f"{name}_odmd.c"), *m4.lib_flags]
        cmd = [compiler(m4), *flags, f"-I{folder}", f"-I{d}", *m4.link_flags, *objs, "-o", str(d / "count.elf")]
        subprocess.run(cmd, check=True, capture_output=True)
        qemu = qemu_command(m4, d / "count.elf", ("-icount", "shift=0,sleep=off"))
        out = subprocess.run(qemu, check=True, capture_output=True, text=True, timeout=120).stdout
    vals = {k: int(v) for k, v in (line.split() for line in out.splitlines() if line.strip())}
    if vals.pop("rc") != 0:
        raise RuntimeError(f"{name}: a counted call failed on the Cortex-M4")
    scale = REPS * 1000 / vals.pop("calib")  # instructions per tick, measured (≈ NS_PER_TICK)
    return {"per_tick": scale, **{k: v * scale / REPS for k, v in vals.items()}}


def bench_m4() -> list[Row]:
    """Rows of instructions per call (float build) beside CasADi's float C and the counts before this release."""
    if shutil.which(CORTEX_M4.cc) is None or shutil.which(CORTEX_M4.qemu or "") is None:
        return [row("m4", "instructions per call", None, "instr", note="needs gcc-arm-none-eabi and qemu-system-arm")]
    rows = []
    for name in CASES:
        got = count(name)
        for fn in ("geodesic_rk4", "jacobi_rk4", "odmd_update"):
            before = BEFORE[name][fn]
            change = f"before {before} ({100 * (got[fn] - before) / before:+.0f} %)"
            rows.append(
                row(
                    "m4",
                    f"{name} {fn} (float)",
                    got[fn],
                    "instr",
                    "before this release",
                    before,
                    change,
                    ("now", "before"),
                )
            )
            if f"casadi_{fn}" in got:
                rows.append(
                    row("m4", f"{name} {fn} (float)", got[fn], "instr", "casadi C (float)", got[f"casadi_{fn}"])
                )
    return rows
