"""``geoswarm bench m4``: instructions per call on an emulated Cortex-M4F, geoswarm's float C beside CasADi's.

qemu's ``-icount shift=0,sleep=off`` runs one instruction per nanosecond of
virtual time, and the board's SysTick counts that time at the 25 MHz core
clock, so one tick is 40 instructions: a count that does not depend on the
host's load. Each function runs ``REPS`` times between two SysTick reads,
less an empty loop; a block of 1000 ``nop``s calibrates the scale (the
program: ``templates/c/bench/m4_count.c.j2``).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from pathlib import Path

from geoswarm.codegen.c_printer import MATH_FUNCS
from geoswarm.codegen.c_templates import render

from ..toolchain import CORTEX_M4, compiler, qemu_command, startup_source
from .core import Row, golden_copy, row

REPS = 500
NS_PER_TICK = 40  # 25 MHz SysTick, one instruction per ns under -icount shift=0
CASES = ("elliptic", "sincos", "wavy3")
FUNCS = ("geodesic_rk4", "jacobi_rk4", "odmd_update")
# Counted with this program on the goldens of 15f9512 (before the unrolled steppers and the summed checks).
BEFORE = {
    "elliptic": {"geodesic_rk4": 492, "jacobi_rk4": 936, "odmd_update": 127},
    "sincos": {"geodesic_rk4": 1054, "jacobi_rk4": 1590, "odmd_update": 127},
}
# CasADi's best flags: its float C calls the double maths functions (sin, not sinf), so a header included
# before it maps them to the float ones, and -ffast-math lets gcc reassociate and contract its arithmetic
# (geoswarm's own C is built without it: the same flags as the library's).
PEER_FLOAT_H = "#include <math.h>\n" + "".join(f"#define {fn} {fn}f\n" for fn in MATH_FUNCS)
BEST_FLAGS = ("-ffast-math", "-include", "peer_float.h")
# Cortex-M4F cycles per executed instruction (ARM DDI 0439B, table 3-1; DDI 0439D, table 7-1): 1 unless listed.
CYCLES = {"vdiv": 14, "vsqrt": 14, "sdiv": 12, "udiv": 12, "ldrd": 3, "strd": 3}
CYCLES.update(dict.fromkeys(("vmla", "vmls", "vnmla", "vnmls", "vfma", "vfms", "vfnma", "vfnms"), 3))
CYCLES.update(dict.fromkeys(("ldr", "ldrb", "ldrh", "ldrsb", "ldrsh", "str", "strb", "strh", "vldr", "vstr"), 2))
CYCLES.update(dict.fromkeys(("b", "bl", "blx", "bx", "cbz", "cbnz"), 2))  # 1 + a refill of at least 1
MULTI = ("push", "pop", "ldm", "stm", "vpush", "vpop", "vldm", "vstm")  # 1 + one per register
CONDS = ("eq", "ne", "cs", "cc", "hs", "lo", "mi", "pl", "vs", "vc", "hi", "ls", "ge", "lt", "gt", "le", "al")


def _casadi_peer(folder: Path, dest: Path) -> None:
    """CasADi's own C for the two saved steppers, in float, as ``peer.c`` and ``peer.h`` (and the header of
    its best flags, ``peer_float.h``)."""
    import casadi as ca

    cg = ca.CodeGenerator("peer.c", {"with_header": True, "casadi_real": "float", "casadi_int": "int"})
    for fn in ("geodesic_rk4", "jacobi_rk4"):
        cg.add(ca.Function.load(str(folder / "casadi" / f"{fn}.casadi")))
    cg.generate(str(dest) + "/")
    (dest / "peer_float.h").write_text(PEER_FLOAT_H)


def _build(name: str, folder: Path, d: Path, reps: int, peer_flags: tuple[str, ...]) -> Path:
    """The counting program of golden ``name`` (in ``folder``) built in ``d``; CasADi's C with ``peer_flags``."""
    m4 = CORTEX_M4
    # the library's flags without -ffunction-sections and the warnings: as the counts of BEFORE were made
    flags = [*m4.cpu_flags, *m4.opt_flags, *m4.std_flags, f"-D{name.upper()}_REAL_FLOAT"]
    _casadi_peer(folder, d)
    (d / "count.c").write_text(render("bench/m4_count.c.j2", prefix=name, macro=name.upper(), reps=reps))
    (d / "start.c").write_text(startup_source(m4))
    cc = compiler(m4)
    subprocess.run([cc, *flags, *peer_flags, "-c", "peer.c", "-o", "peer.o"], cwd=d, check=True, capture_output=True)
    objs = [str(d / f) for f in ("start.c", "count.c", "peer.o")]
    objs += [str(folder / f"{name}.c"), str(folder / f"{name}_odmd.c"), *m4.lib_flags]
    cmd = [cc, *flags, f"-I{folder}", f"-I{d}", *m4.link_flags, *objs, "-o", str(d / "count.elf")]
    subprocess.run(cmd, check=True, capture_output=True)
    return d / "count.elf"


def count(name: str, peer_flags: tuple[str, ...] = ()) -> dict[str, float]:
    """Instructions per call of the float steppers and the DMD update of golden ``name``, and CasADi's
    (its C built with ``peer_flags`` besides the library's)."""
    with golden_copy(name) as folder, tempfile.TemporaryDirectory() as tmp:
        elf = _build(name, folder, Path(tmp), REPS, peer_flags)
        qemu = qemu_command(CORTEX_M4, elf, ("-icount", "shift=0,sleep=off"))
        out = subprocess.run(qemu, check=True, capture_output=True, text=True, timeout=120).stdout
    vals = {k: int(v) for k, v in (line.split() for line in out.splitlines() if line.strip())}
    if vals.pop("rc") != 0:
        raise RuntimeError(f"{name}: a counted call failed on the Cortex-M4")
    scale = REPS * 1000 / vals.pop("calib")  # instructions per tick, measured (≈ NS_PER_TICK)
    return {"per_tick": scale, **{k: v * scale / REPS for k, v in vals.items()}}


def weight(mnemonic: str, operands: str) -> int:
    """Cortex-M4F cycles of one executed instruction by its mnemonic (objdump's spelling): :data:`CYCLES`,
    1 + the registers moved for the multiple loads and stores, 1 for the rest."""
    m = mnemonic.lower().split(".")[0]
    if m not in CYCLES and m[-2:] in CONDS and len(m) > 2:  # a conditional form inside an IT block
        m = m[:-2]
    if m.startswith(MULTI):
        regs = re.search(r"\{(.*)\}", operands)
        n = 0
        for item in regs.group(1).split(",") if regs else []:
            ends = [int(re.sub(r"\D", "", e) or 0) for e in item.split("-")]
            n += ends[-1] - ends[0] + 1
        return 1 + n
    return CYCLES.get(m, 1)


def cycles(name: str, peer_flags: tuple[str, ...] = BEST_FLAGS) -> dict[str, int]:
    """Estimated Cortex-M4F cycles of one call of each counted function of golden ``name`` (CasADi's with
    ``peer_flags``): qemu traces every instruction the call executes, callees (sinf, …) included, and each
    is weighted by :func:`weight` from the program's disassembly."""
    objdump = shutil.which("arm-none-eabi-objdump")
    if objdump is None:
        return {}
    with golden_copy(name) as folder, tempfile.TemporaryDirectory() as tmp:
        elf = _build(name, folder, Path(tmp), 1, peer_flags)
        log = Path(tmp) / "trace.log"
        qemu = qemu_command(CORTEX_M4, elf, ("-singlestep", "-d", "exec,nochain", "-D", str(log)))
        subprocess.run(qemu, check=True, capture_output=True, timeout=300)
        dis = subprocess.run([objdump, "-d", "--no-show-raw-insn", str(elf)], check=True, capture_output=True)
        trace = log.read_text()
    cost = {}
    for line in dis.stdout.decode().splitlines():
        m = re.match(r"\s*([0-9a-f]+):\s+(\S+)\s*([^;@]*)", line)
        if m:
            cost[int(m.group(1), 16)] = weight(m.group(2), m.group(3))
    entries = {f"{name}_{fn}": fn for fn in FUNCS} | {fn: f"casadi_{fn}" for fn in ("geodesic_rk4", "jacobi_rk4")}
    got: dict[str, int] = {}
    current = None  # the counted call under way: from its entry until control is back in main
    for pc, sym in re.findall(r"\[[0-9a-f]+/([0-9a-f]+)/[0-9a-f]+/[0-9a-f]+\] (\S+)", trace):
        if sym == "main":
            current = None
        elif current is None and sym in entries:
            current = entries[sym]
        if current is not None:
            got[current] = got.get(current, 0) + cost[int(pc, 16)]
    return got


def bench_m4() -> list[Row]:
    """Rows of instructions per call (float build) beside CasADi's float C (as generated, and with its best
    flags) and the counts before this release, then the estimated cycles beside CasADi's."""
    if shutil.which(CORTEX_M4.cc) is None or shutil.which(CORTEX_M4.qemu or "") is None:
        return [row("m4", "instructions per call", None, "instr", note="needs gcc-arm-none-eabi and qemu-system-arm")]
    rows = []
    for name in CASES:
        got, best, cyc = count(name), count(name, BEST_FLAGS), cycles(name)
        for fn in FUNCS:
            case = f"{name} {fn} (float)"
            if fn in BEFORE.get(name, {}):
                before = BEFORE[name][fn]
                change = f"before {before} ({100 * (got[fn] - before) / before:+.0f} %)"
                rows.append(row("m4", case, got[fn], "instr", "before this release", before, change, ("now", "before")))
            if f"casadi_{fn}" in got:
                rows.append(row("m4", case, got[fn], "instr", "casadi C (float)", got[f"casadi_{fn}"]))
                rows.append(row("m4", case, got[fn], "instr", "casadi C (float, best flags)", best[f"casadi_{fn}"]))
            if fn in cyc:
                peer = "casadi C (float, best flags)" if f"casadi_{fn}" in cyc else None
                rows.append(row("m4", case, cyc[fn], "cycles (est.)", peer, cyc.get(f"casadi_{fn}")))
    return rows
