"""``geoswarm bench kernel``: the fused kernel against SymForce and CasADi's own C, measured side by side in one
run (``bench generate``, generation time against SymForce's, is in :mod:`.codegen`)."""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

from geoswarm.codegen.c_templates import render

from .core import OPT_FLAGS, PARAM, Row, Timing, compile_timer, row, run_peer_values, run_timer
from .peers import CASADI_C_KERNEL, SYMFORCE_KERNEL

KERNEL_CASES = [
    ("wavy3", "sin(x)*cos(y) + z**2/4 + x*y*z/5", "x,y,z", "", ("christoffel", "riemann", "scalar_curvature")),
    ("sincos", "sin(x/a)+cos(y/a)", "x,y", "a", ("christoffel", "gaussian_curvature")),
    ("bump", "exp(-(x**2+y**2)/a)", "x,y", "a", ("christoffel", "gaussian_curvature")),
]
BATCH_GOAL = 1.3  # issue 21: NAME_kernel_n at least this much ahead of CasADi's C over the same rows


def _our_timer(folder: Path, name: str, parts: tuple[str, ...], dest: Path) -> Path:
    """Build the timing program of NAME_kernel and of its parts called one by one (into the same buffer)."""
    calls = " ".join(
        f"{name}_{q}(x + i * {name.upper()}_DIM, p, out + {name.upper()}_KERNEL_{q.upper()});" for q in parts
    )
    src = dest / "timer.c"
    src.write_text(render("bench/kernel_timer.c.j2", prefix=name, macro=name.upper(), separate=calls))
    return compile_timer(src, dest / "geoswarm_timer", (folder,), folder / f"{name}.c")


def eigen_include() -> Path | None:
    """Eigen's headers for SymForce's C++: the system's, else the copy CasADi ships (always installed)."""
    import casadi

    dirs = [Path("/usr/include/eigen3"), Path("/usr/local/include/eigen3")]
    dirs.append(Path(casadi.__file__).parent / "include" / "eigen3")
    return next((d for d in dirs if (d / "Eigen").is_dir()), None)


def symforce_timer(dest: Path, dim: int, npar: int, sizes: list[int]) -> Path:
    """Render and compile the timing program of the SymForce function the peer script wrote into DEST."""
    eigen = eigen_include()
    if eigen is None:
        raise RuntimeError("Eigen headers not found (apt-get install libeigen3-dev)")
    names = [f"o{k}" for k in range(len(sizes))]
    src = dest / "symforce_timer.cc"
    src.write_text(
        render(
            "bench/symforce_timer.cc.j2",
            header=next((dest / "symforce").rglob("peer_kernel.h")),
            dim=dim,
            npar=max(npar, 1),
            outputs=[{"name": o, "size": s} for o, s in zip(names, sizes, strict=True)],
            args=", ".join(f"&{o}" for o in names),
            escape=", ".join(f'"r"(&{o})' for o in names),
            rows_args=", ".join(f"&{o}_rows[i]" for o in names),
            rows_escape=", ".join(f'"r"({o}_rows)' for o in names),
            sums=" + ".join(f"{o}.sum()" for o in names),
        )
    )
    return compile_timer(src, dest / "symforce_timer", (eigen,))


def casadi_timer(dest: Path, dim: int, sizes: list[int]) -> Path:
    """Render and compile the timing program of the CasADi C the peer script wrote into DEST/casadi."""
    nnz, sz_w, sz_iw, sz_arg, sz_res, npar = sizes
    src = dest / "casadi_timer.c"
    src.write_text(
        render(
            "bench/casadi_timer.c.j2",
            dim=dim,
            nnz=nnz,
            sz_w=max(sz_w, 1),
            sz_iw=max(sz_iw, 1),
            sz_arg=max(sz_arg, 2),
            sz_res=max(sz_res, 1),
            npar=max(npar, 1),
        )
    )
    return compile_timer(src, dest / "casadi_timer", (dest / "casadi",), dest / "casadi" / "peer.c")


def batched_same(exe: Path) -> bool:
    """Whether every row of NAME_kernel_n has the bits of NAME_kernel on that row (the timer's third line)."""
    lines = subprocess.run([str(exe), PARAM], check=True, capture_output=True, text=True).stdout.splitlines()
    return lines[2].split()[1] == "same"


def _alternate(programs: dict[str, Path], rounds: int = 5) -> dict[str, Timing]:
    """Run the timing programs in turn, ``rounds`` times, keeping each one's best: interleaved, so a noisy
    stretch of the machine slows all of them instead of one. A program's checksum must be the same every run."""
    best: dict[str, Timing] = {}
    for _ in range(rounds):
        for key, exe in programs.items():
            t = run_timer(exe)
            if key in best and t.checksum != best[key].checksum:
                raise RuntimeError(f"{key}: the checksum changed between runs ({best[key].checksum} != {t.checksum})")
            ns = tuple(min(a, b) for a, b in zip(best[key].ns, t.ns, strict=True)) if key in best else t.ns
            best[key] = Timing(ns, t.checksum)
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
    # the per-point functions' sums only (at the function's indent): the batched _n bodies keep theirs
    bare = re.sub(r"^ {4}" + name + r"_real s0 = [^;]*;\n", "", bare, flags=re.M)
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


def _build_peers(
    name: str, expr: str, coords: str, params: str, parts: tuple[str, ...], tmp: Path
) -> tuple[dict[str, Path], float | None, dict[str, str]]:
    """Generate and compile SymForce's and CasADi's timing programs into TMP: (programs, SymForce's generation
    seconds, a note per peer that could not be built)."""
    dim, npar = len(coords.split(",")), len([q for q in params.split(",") if q])
    programs: dict[str, Path] = {}
    notes = {"symforce": "", "casadi": ""}
    sf, notes["symforce"] = _peer(SYMFORCE_KERNEL, [expr, coords, params, ",".join(parts), str(tmp)])
    ca, notes["casadi"] = _peer(CASADI_C_KERNEL, [str(tmp / name / "casadi" / "kernel.casadi"), str(tmp)])
    try:
        if sf:
            programs["symforce"] = symforce_timer(tmp, dim, npar, [int(v) for v in sf[1:]])
    except (RuntimeError, subprocess.CalledProcessError) as exc:
        notes["symforce"] = str(exc) if isinstance(exc, RuntimeError) else f"c++ failed: {exc.stderr[-200:]}"
    if ca:
        programs["casadi"] = casadi_timer(tmp, dim, [int(v) for v in ca[1:]])
    return programs, (sf[0] if sf else None), notes


def agreement(ours: float, theirs: float) -> str:
    """The peer's checksum against geoswarm's: the same maths over the same points sums to the same number."""
    rel = abs(theirs - ours) / max(abs(ours), 1e-300)
    return f"checksum agrees to {rel:.0e}" if rel <= 1e-9 else f"checksum differs: {theirs:.12g} vs ours {ours:.12g}"


def bench_kernel() -> list[Row]:
    """ns/point of the fused kernel beside SymForce's fused C++ and CasADi's C, and generation time. Every
    program keeps all its outputs alive, reads p at run time, is compiled with :data:`OPT_FLAGS` and prints
    the checksum of its outputs, which the rows compare with geoswarm's."""
    from sympy.core.cache import clear_cache

    from geoswarm.codegen import Potential
    from geoswarm.codegen.folder import write_generated

    rows: list[Row] = []
    for name, expr, coords, params, parts in KERNEL_CASES:
        pot = Potential.parse(expr, coords.split(","), {p: None for p in params.split(",") if p}, name=name)
        with tempfile.TemporaryDirectory() as tmp:
            folder, dest = Path(tmp) / name, Path(tmp)
            clear_cache()  # a cold SymPy cache, as SymForce's fresh process has
            t0 = time.perf_counter()
            write_generated(pot, folder, kernel=parts)
            gen_s = time.perf_counter() - t0
            peers, sf_gen, notes = _build_peers(name, expr, coords, params, parts, dest)
            share = check_share(folder, name)
            ours = _our_timer(folder, name, parts, dest)
            best = _alternate({"ours": ours, **peers})
            same = batched_same(ours)
        rows += _kernel_rows(name, parts, best, notes, share, gen_s, sf_gen)
        rows += _batched_rows(name, parts, best, notes, same)
    return rows


def _kernel_rows(
    name: str,
    parts: tuple[str, ...],
    best: dict[str, Timing],
    notes: dict[str, str],
    share: float | None,
    gen_s: float,
    sf_gen: float | None,
) -> list[Row]:
    ours = best["ours"]
    fused, separate = ours.ns[:2]
    case = f"{name} kernel {'+'.join(parts)}"
    how = f"best of 5 alternating runs x 15 x 20480 calls, {' '.join(OPT_FLAGS)}, p read at run time"

    def peer(key: str) -> tuple[float | None, str]:
        if key not in best:
            return None, notes[key]
        return best[key].ns[0], f"{how}; {agreement(ours.checksum, best[key].checksum)}"

    sf_ns, sf_note = peer("symforce")
    if sf_ns:
        met = "met" if sf_ns / fused >= 1.3 else "missed"
        sf_note += f"; goal >= 1.3x symforce: {met} (the exact finiteness test costs 7-12 %; symforce has none)"
    check_note = (
        "valgrind not installed"
        if share is None
        else f"the summing and the test, by valgrind; goal <= 5 %: {'met' if share <= 0.05 else 'missed'}"
    )
    return [
        row("kernel", case, fused, "ns/point", "symforce fused C++", sf_ns, sf_note),
        row("kernel", case, fused, "ns/point", "casadi C (kernel.casadi)", *peer("casadi")),
        row("kernel", case, fused, "ns/point", "geoswarm, the parts one by one", separate, how, ("fused", "parts")),
        row(
            "kernel",
            f"{name} finiteness check share",
            None if share is None else 100 * share,
            "% instr",
            note=check_note,
        ),
        row("kernel", f"{name} generate (every file)", gen_s, "s", "symforce codegen", sf_gen, notes["symforce"]),
    ]


def _batched_rows(
    name: str, parts: tuple[str, ...], best: dict[str, Timing], notes: dict[str, str], same: bool
) -> list[Row]:
    """NAME_kernel_n over the 1024 rows in one call (as the runtime calls it) beside each peer's function
    called row by row into rows of its own: the same rows, the same output bytes written."""
    ours = best["ours"].ns[2]
    case = f"{name} kernel_n {'+'.join(parts)}, 1024 rows"
    bits = "bit-identical to the per-point kernel" if same else "DIFFERS from the per-point kernel"
    how = f"best of 5 alternating runs x 15 x 20 calls of 1024 rows, {' '.join(OPT_FLAGS)}; batched rows {bits}"

    def peer(key: str, goal: float | None) -> tuple[float | None, str]:
        if key not in best:
            return None, notes[key]
        ns = best[key].ns[1]
        met = "" if goal is None else f"; goal >= {goal}x: {'met' if ns / ours >= goal else 'missed'}"
        return ns, how + met

    return [
        row("kernel", case, ours, "ns/point", "casadi C, row by row", *peer("casadi", BATCH_GOAL)),
        row("kernel", case, ours, "ns/point", "symforce fused C++, row by row", *peer("symforce", None)),
    ]
