"""``geoswarm bench kernel`` and ``bench generate``: the fused kernel against SymForce and CasADi's own C,
and generation time against SymForce's, measured side by side in one run."""

from __future__ import annotations

import math
import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

from geoswarm.codegen.c_templates import render

from .core import Row, row, run_peer_values
from .peers import CASADI_C_KERNEL, SYMFORCE_KERNEL

KERNEL_CASES = [
    ("wavy3", "sin(x)*cos(y) + z**2/4 + x*y*z/5", "x,y,z", "", ("christoffel", "riemann", "scalar_curvature")),
    ("sincos", "sin(x/a)+cos(y/a)", "x,y", "a", ("christoffel", "gaussian_curvature")),
]


def _our_timer(folder: Path, name: str, parts: tuple[str, ...], dest: Path) -> Path:
    """Build the timing program of NAME_kernel and of its parts called one by one (into the same buffer)."""
    calls = " ".join(
        f"{name}_{q}(x + i * {name.upper()}_DIM, p, out + {name.upper()}_KERNEL_{q.upper()});" for q in parts
    )
    src, exe = dest / "timer.c", dest / "geoswarm_timer"
    src.write_text(render("bench/kernel_timer.c.j2", prefix=name, macro=name.upper(), separate=calls))
    # one translation unit, as SymForce's header-only C++ is: the call can inline into the loop
    cmd = ["cc", "-std=gnu99", "-O2", f"-I{folder}", "-include", str(folder / f"{name}.c"), str(src), "-lm"]
    subprocess.run([*cmd, "-o", str(exe)], check=True, capture_output=True)
    return exe


def _alternate(programs: dict[str, Path], rounds: int = 5) -> dict[str, list[float]]:
    """Run the timing programs in turn, ``rounds`` times, keeping each one's best: interleaved, so a noisy
    stretch of the machine slows all of them instead of one."""
    best: dict[str, list[float]] = {}
    for _ in range(rounds):
        for key, exe in programs.items():
            vals = [
                float(v) for v in subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.split()
            ]
            best[key] = [min(a, b) for a, b in zip(best.get(key, vals), vals, strict=True)]
    return best


def check_share(folder: Path, name: str) -> float | None:
    """Instructions of the finiteness check as a fraction of NAME_kernel's, by valgrind; None without it."""
    if shutil.which("valgrind") is None:
        return None
    counts = []
    code = (folder / f"{name}.c").read_text()
    # the baseline: a copy of the code without the partial sums (what the kernel would be with no check)
    bare = re.sub(r"^\s+s\d+ \+= out\[\d+\];\n", "", code, flags=re.M)
    bare = re.sub(r"^(\s+)\*sum = [^;]*;", r"\1*sum = 0;", bare, flags=re.M)
    bare = re.sub(r"^(\s+)" + name + r"_real s0 = [^;]*;\n", "", bare, flags=re.M)
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / f"{name}_bare.c").write_text(bare)
        kernel = f"{name}_kernel(x + i * {name.upper()}_DIM, p, out)"
        baseline = f"{name}_kernel_eval(x + i * {name.upper()}_DIM, p, out, &sum)"
        for which, source in ((kernel, folder / f"{name}.c"), (baseline, Path(tmp) / f"{name}_bare.c")):
            src, exe, log = Path(tmp) / "count.c", Path(tmp) / "count", Path(tmp) / "cg.out"
            src.write_text(render("bench/kernel_count.c.j2", prefix=name, macro=name.upper(), which=which))
            cmd = ["cc", "-std=gnu99", "-O2", "-Dstatic=", f"-I{folder}", str(src), str(source)]
            subprocess.run([*cmd, "-lm", "-o", str(exe)], check=True, capture_output=True)
            subprocess.run(
                ["valgrind", "--tool=callgrind", f"--callgrind-out-file={log}", str(exe)],
                check=False,
                capture_output=True,
            )
            text = subprocess.run(
                ["callgrind_annotate", "--inclusive=yes", str(log)], check=True, capture_output=True, text=True
            ).stdout
            fn = which.split("(")[0]
            hit = re.search(r"^\s*([\d,]+) .*\b" + re.escape(fn) + r"\b", text, re.M)
            if hit is None:
                return None
            counts.append(int(hit.group(1).replace(",", "")))
    return (counts[0] - counts[1]) / counts[0]


def _peer(code: str, args: list[str]) -> tuple[list[float] | None, str]:
    try:
        values = run_peer_values(code, args, cap=300)
    except RuntimeError as exc:
        return None, str(exc)
    return values, "" if values is not None else "timeout"


def bench_kernel() -> list[Row]:
    """ns/point of the fused kernel beside SymForce's fused C++ and CasADi's C, and generation time."""
    from geoswarm.codegen import Potential
    from geoswarm.codegen.folder import write_generated

    rows: list[Row] = []
    for name, expr, coords, params, parts in KERNEL_CASES:
        pot = Potential.parse(expr, coords.split(","), {p: None for p in params.split(",") if p}, name=name)
        with tempfile.TemporaryDirectory() as tmp:
            folder, dest = Path(tmp) / name, Path(tmp)
            t0 = time.perf_counter()
            write_generated(pot, folder, kernel=parts)
            gen_s = time.perf_counter() - t0
            programs = {"ours": _our_timer(folder, name, parts, dest)}
            share = check_share(folder, name)
            sf, sf_note = _peer(SYMFORCE_KERNEL, [expr, coords, params, ",".join(parts), tmp])
            kernel_casadi = str(folder / "casadi" / "kernel.casadi")
            ca_c, ca_note = _peer(CASADI_C_KERNEL, [kernel_casadi, str(pot.dim), "1", tmp])
            programs.update({k: dest / f"{k}_timer" for k, v in (("symforce", sf), ("casadi", ca_c)) if v})
            best = _alternate(programs)
        fused, separate = best["ours"]

        def peer(key: str) -> float | None:
            return best[key][0] if key in best else None

        case = f"{name} kernel {'+'.join(parts)}"
        note = "best of 5 alternating runs x 15 x 20480 calls"
        sf_ns = peer("symforce")
        goal = (
            f"{note}; goal >= 1.3x symforce: {'met' if sf_ns / fused >= 1.3 else 'missed'} "
            "(the exact finiteness test costs 7-12 %; symforce has none)"
            if sf_ns
            else ""
        )
        rows += [
            row("kernel", case, fused, "ns/point", "symforce fused C++", sf_ns, sf_note or goal),
            row("kernel", case, fused, "ns/point", "casadi C (kernel.casadi)", peer("casadi"), ca_note or note),
            row("kernel", case, fused, "ns/point", "geoswarm, the parts one by one", separate, note),
            row(
                "kernel",
                f"{name} finiteness check share",
                None if share is None else 100 * share,
                "% instr",
                note="valgrind not installed"
                if share is None
                else f"the summing and the test, by valgrind; goal <= 5 %: {'met' if share <= 0.05 else 'missed'}",
            ),
            row(
                "kernel",
                f"{name} generate (every file)",
                gen_s,
                "s",
                "symforce codegen",
                sf[0] if sf else None,
                sf_note,
            ),
        ]
    return rows


def cyclic(n: int) -> str:
    """F = Σ sin(xᵢ/a)·cos(xᵢ₊₁/a) + xᵢ²/10 over a cycle of n coordinates: the generation-scaling case."""
    return " + ".join(f"sin(x{i}/a)*cos(x{(i + 1) % n}/a) + x{i}**2/10" for i in range(n))


def bench_generate(sizes: tuple[int, ...] = (2, 3, 4, 5, 6)) -> list[Row]:
    """Seconds to generate every file of the cyclic potential for n = 2…6, beside SymForce generating its
    fused Γ + Riemann + scalar kernel of the same F; then the growth exponent from n = 3 to 6."""
    from sympy.core.cache import clear_cache

    from geoswarm.codegen import Potential
    from geoswarm.codegen.folder import write_generated

    rows, ours = [], {}
    for n in sizes:
        coords = [f"x{i}" for i in range(n)]
        pot = Potential.parse(cyclic(n), coords, {"a": None}, name=f"cyc{n}")
        with tempfile.TemporaryDirectory() as tmp:
            clear_cache()
            t0 = time.perf_counter()
            write_generated(pot, Path(tmp) / pot.name)
            ours[n] = time.perf_counter() - t0
        with tempfile.TemporaryDirectory() as tmp:
            args = [cyclic(n), ",".join(coords), "a", "christoffel,riemann,scalar_curvature", tmp]
            sf, note = _peer(SYMFORCE_KERNEL, args)
        rows.append(
            row(
                "generate",
                f"cyclic n={n}",
                ours[n],
                "s",
                "symforce codegen (Γ+R+S kernel)",
                sf[0] if sf else None,
                note,
            )
        )
    if 3 in ours and 6 in ours:
        k = math.log(ours[6] / ours[3]) / math.log(2)
        note = f"time ~ n^k; goal k <= 2: {'met' if k <= 2 else 'missed'} (SymPy's CSE and tree building)"
        rows.append(row("generate", "growth exponent n=3..6", k, "", note=note))
    if 6 in ours:
        verdict = "met" if ours[6] <= 1.5 else f"missed by {ours[6] - 1.5:.2g} s"
        rows.append(row("generate", "goal: n=6 every file <= 1.5 s", ours[6], "s", note=verdict))
    return rows
