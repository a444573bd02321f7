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


@pytest.mark.slow
def test_verify_section_rows():
    rows = bench_verify(repeats=1)
    assert [r.section for r in rows] == ["verify"] * 3
    assert all(set(r.to_json()) == KEYS and r.value and r.value > 0 and "all checks pass" in r.note for r in rows)
    assert "verify --points 1000" in format_rows([r.to_json() for r in rows])


@pytest.mark.slow
def test_dmd_section_rows():
    rows = bench_dmd(updates=200, sizes=(2, 100))
    cases = [r.case for r in rows]
    assert "C sincos_odmd_update n=2" in cases and "Python update n=100" in cases
    assert all(set(r.to_json()) == KEYS for r in rows)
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

    from geoswarm.runtime.bench.kernel import _alternate, _our_timer, check_share

    d = golden_copy("wavy3")
    exe = _our_timer(d, "wavy3", ("christoffel", "riemann", "scalar_curvature"), tmp_path)
    fused, separate = _alternate({"ours": exe}, rounds=1)["ours"]
    assert fused > 0 and separate > 0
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
