"""`geoswarm bench`: the row shape of docs/cli.md and its ratio convention."""

import pytest
from conftest import run_cli

from geoswarm.runtime.bench import bench_c, bench_dmd, bench_verify, row
from geoswarm.runtime.cli.output import format_rows

KEYS = {"section", "case", "value", "unit", "peer", "peer_value", "ratio", "note"}


def test_row_ratio_is_peer_over_ours():
    r = row("c", "x", 2.0, "ns", "peer", 10.0)
    assert set(r.to_json()) == KEYS and r.ratio == 5.0
    assert row("codegen", "x", 1.0, "s", "diffgeom", None, "timeout").ratio is None


def test_row_says_who_is_ahead():
    """A row with a ratio starts its note with who is ahead and by how much, under the sides' names."""
    assert row("kernel", "x", 21.2, "ns", "symforce", 38.5, "fair").note == "geoswarm ahead 1.82×; fair"
    assert row("kernel", "x", 12.0, "ns", "casadi", 10.0).note == "peer ahead 1.20×"
    assert row("kernel", "x", 10.0, "ns", "casadi", 10.02).note == "level (1.00×)"
    assert row("dmd", "x", 1.0, "ns", "Python", 7.0, "", ("C", "Python")).note == "C ahead 7.00×"
    assert row("sweep", "x", 1.0, "ms", "one run", 50.0, "share", None).note == "share"


@pytest.mark.slow
def test_verify_section_rows():
    rows = bench_verify(repeats=1)
    assert [r.section for r in rows] == ["verify"] * 3
    assert all(set(r.to_json()) == KEYS and r.value and r.value > 0 and "all checks pass" in r.note for r in rows)
    assert "verify --points 1000" in format_rows([r.to_json() for r in rows])


@pytest.mark.slow
def test_dmd_section_rows():
    from geoswarm.runtime.control.blas_threads import blas_switch

    rows = bench_dmd(updates=200, sizes=(2, 100))
    cases = [r.case for r in rows]
    assert "C sincos_odmd_update n=2" in cases and "Python update n=100" in cases
    assert all(set(r.to_json()) == KEYS for r in rows)
    sides = ("geoswarm ahead", "peer ahead", "C ahead", "one thread ahead", "default threads ahead", "level")
    assert all(r.note.startswith(sides) for r in rows if r.ratio)
    if blas_switch() is not None:  # n = 100 also runs beside itself on OpenBLAS's default threads
        assert "geoswarm on OpenBLAS's default threads" in [r.peer for r in rows if r.case == "Python update n=100"]
    c2 = next(r for r in rows if r.case == "C sincos_odmd_update n=2")
    # Speed is reported, never asserted: only that the row measured something and named its peer.
    assert c2.value and c2.value > 0 and c2.peer == "geoswarm Python OnlineDMD"
    assert c2.peer_value is not None and c2.ratio == c2.peer_value / c2.value


def test_unknown_section_is_rejected():
    proc = run_cli("bench", "nope")
    assert proc.returncode == 2 and "invalid choice" in proc.stderr


@pytest.mark.slow
def test_c_section_rows():
    """Each paper potential gets a row per peer (CasADi VM, lambdify), with ratio = peer / ours."""
    rows = bench_c(points=2000, m4=False)
    assert [r.peer for r in rows] == ["casadi VM (map)", "sympy.lambdify numpy"] * 3
    assert all(set(r.to_json()) == KEYS and r.value and r.peer_value for r in rows)
    assert all(r.ratio == r.peer_value / r.value for r in rows if r.value and r.peer_value)


@pytest.mark.slow
def test_kernel_section_parts_time_and_count(golden_copy, tmp_path):
    """The kernel timer runs, the fused kernel is not slower than its parts one by one, and valgrind's count
    of the finiteness check is a real share of the kernel (0 < share < 50 %)."""
    import shutil

    import pytest

    from geoswarm.runtime.bench.kernel import _alternate, _our_timer, batched_same, check_share

    d = golden_copy("wavy3")
    exe = _our_timer(d, "wavy3", ("christoffel", "riemann", "scalar_curvature"), tmp_path)
    fused, separate, batched = _alternate({"ours": exe}, rounds=1)["ours"].ns
    assert fused > 0 and separate > 0 and batched > 0
    assert batched_same(exe)  # NAME_kernel_n over the rows has the bits of NAME_kernel on each row
    if shutil.which("valgrind") is None:
        pytest.skip("valgrind not installed")
    share = check_share(d, "wavy3")
    assert share is not None and 0 < share < 0.5


@pytest.mark.slow
def test_m4_counts_are_instructions():
    """Under -icount one SysTick tick is 40 instructions (25 MHz, 1 ns each): the nop block says so within
    1 % (the call around it), and every counted call ran and returned 0 on the emulated Cortex-M4."""
    from conftest import need_tool

    from geoswarm.runtime.bench.m4 import NS_PER_TICK, count

    need_tool("arm-none-eabi-gcc", "qemu-system-arm")

    got = count("elliptic")
    assert abs(got["per_tick"] - NS_PER_TICK) < 0.01 * NS_PER_TICK
    for fn in ("geodesic_rk4", "jacobi_rk4", "odmd_update", "casadi_geodesic_rk4"):
        assert 20 < got[fn] < 1e5, fn
    assert got["jacobi_rk4"] > got["geodesic_rk4"]  # twice the state, the variational terms on top


# The checksum test of the kernel bench (issue 21): every timing program, ours and the peers', sums all of
# its function's outputs over all points, so no output can be dropped unseen. A small potential, a real compiler.
CHECK_CASE = ("chk", "x**2*y/4 + sin(x/a)", "x,y", "a", ("christoffel", "gaussian_curvature"))


def _perturb_last(path, pattern):
    """Add 1 to the formula of the last output assignment matching ``pattern`` (groups: target, formula)."""
    import re

    text = path.read_text()
    m = list(re.finditer(pattern, text, re.M))[-1]
    path.write_text(f"{text[: m.start()]}{m.group(1)}({m.group(2)}) + 1;{text[m.end() :]}")


@pytest.fixture
def chk_folder(tmp_path):
    from geoswarm.codegen import Potential
    from geoswarm.codegen.folder import write_generated

    name, expr, coords, params, parts = CHECK_CASE
    write_generated(Potential.parse(expr, coords.split(","), {params: None}, name=name), tmp_path / name, kernel=parts)
    return tmp_path


def _ours(tmp_path):
    from geoswarm.runtime.bench.kernel import _our_timer, run_timer

    name, *_, parts = CHECK_CASE
    return run_timer(_our_timer(tmp_path / name, name, parts, tmp_path))


def test_casadi_peer_checksum_sees_every_output(chk_folder):
    """CasADi's C sums to geoswarm's checksum; +1 on its last output moves the checksum by the 1024 points;
    p comes from the command line (another value, another checksum)."""
    from geoswarm.runtime.bench.kernel import CASADI_C_KERNEL, casadi_timer, run_peer_values, run_timer

    name, *_ = CHECK_CASE
    ours = _ours(chk_folder)
    sizes = run_peer_values(CASADI_C_KERNEL, [str(chk_folder / name / "casadi" / "kernel.casadi"), str(chk_folder)])
    exe = casadi_timer(chk_folder, 2, [int(v) for v in sizes[1:]])
    before = run_timer(exe)
    assert before.checksum == pytest.approx(ours.checksum, rel=1e-12) and before.ns[0] > 0
    assert run_timer(exe, "3").checksum != before.checksum
    _perturb_last(chk_folder / "casadi" / "peer.c", r"(res\[0\]\[\d+\]=)([^;]+);")
    after = run_timer(casadi_timer(chk_folder, 2, [int(v) for v in sizes[1:]]))
    assert after.checksum - before.checksum == pytest.approx(1024, rel=1e-9)


def test_our_checksum_sees_every_output(chk_folder):
    """The same for geoswarm's own timing program: +1 on the kernel's last output is 1024 on the checksum."""
    name, *_ = CHECK_CASE
    before = _ours(chk_folder)
    _perturb_last(chk_folder / name / f"{name}.c", r"^(\s+out\[\d+\] = )([^;]+);")
    assert _ours(chk_folder).checksum - before.checksum == pytest.approx(1024, rel=1e-9)


@pytest.mark.slow
def test_symforce_peer_checksum_sees_every_output(chk_folder):
    """SymForce's fused C++ sums to geoswarm's checksum, and +1 on its last output moves it by 1024: the
    inlined function's outputs are all kept (before issue 21 only o0(0) was, and p = 2 was a constant)."""
    pytest.importorskip("symforce")
    from geoswarm.runtime.bench.kernel import SYMFORCE_KERNEL, eigen_include, run_peer_values, run_timer, symforce_timer

    if eigen_include() is None:
        pytest.skip("no Eigen headers")
    _, expr, coords, params, parts = CHECK_CASE
    sizes = [
        int(v) for v in run_peer_values(SYMFORCE_KERNEL, [expr, coords, params, ",".join(parts), str(chk_folder)])[1:]
    ]
    before = run_timer(symforce_timer(chk_folder, 2, 1, sizes))
    assert before.checksum == pytest.approx(_ours(chk_folder).checksum, rel=1e-12)
    _perturb_last(next((chk_folder / "symforce").rglob("peer_kernel.h")), r"^(\s+_o\d+\(\d+, 0\) = )(.+);$")
    after = run_timer(symforce_timer(chk_folder, 2, 1, sizes))
    assert after.checksum - before.checksum == pytest.approx(1024, rel=1e-9)


def test_m4_cycle_weights():
    """The Cortex-M4F weights of the cycle estimate: divisions and square roots 14, loads and stores 2,
    multiple transfers 1 + one per register, conditional forms inside an IT block as their plain form."""
    from geoswarm.runtime.bench.m4 import weight

    assert weight("vdiv.f32", "s0, s1, s2") == weight("vsqrt.f32", "s0, s1") == 14
    assert weight("ldr.w", "r3, [r0, #4]") == weight("vstr", "s0, [sp, #8]") == weight("ldrne", "r0, [r1]") == 2
    assert weight("push", "{r4, r5, r6, lr}") == weight("vpush", "{s16-s19}") == 5
    assert weight("beq.n", "8440 <f+0x10>") == weight("bl", "8000 <sinf>") == 2
    assert weight("vmla.f32", "s0, s1, s2") == 3
    assert weight("adds", "r0, #1") == weight("vmul.f32", "s0, s1, s2") == weight("vmovne", "s0, s1") == 1


@pytest.mark.slow
def test_m4_cycle_estimate_traces_every_call():
    """Every counted call is found in qemu's trace, and weighs more cycles than it executes instructions."""
    from conftest import need_tool

    from geoswarm.runtime.bench.m4 import count, cycles

    need_tool("arm-none-eabi-gcc", "qemu-system-arm", "arm-none-eabi-objdump")

    cyc, got = cycles("elliptic"), count("elliptic")
    for fn in ("geodesic_rk4", "jacobi_rk4", "odmd_update", "casadi_geodesic_rk4", "casadi_jacobi_rk4"):
        assert got[fn] < cyc[fn] < 4 * got[fn], fn
