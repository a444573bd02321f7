"""`geoswarm bench`: the row shape of DESIGN §6.5 and its ratio convention."""

import subprocess
import sys

from geoswarm.runtime.bench import bench_verify, format_rows, row

KEYS = {"section", "case", "value", "unit", "peer", "peer_value", "ratio", "note"}


def test_row_ratio_is_peer_over_ours():
    r = row("c", "x", 2.0, "ns", "peer", 10.0)
    assert set(r) == KEYS and r["ratio"] == 5.0
    assert row("codegen", "x", 1.0, "s", "diffgeom", None, "timeout")["ratio"] is None


def test_verify_section_rows():
    rows = bench_verify(repeats=1)
    assert [r["section"] for r in rows] == ["verify"] * 3
    assert all(set(r) == KEYS and r["value"] > 0 and "all checks pass" in r["note"] for r in rows)
    assert "verify --points 1000" in format_rows(rows)


def test_unimplemented_section_is_one_line():
    proc = subprocess.run([sys.executable, "-m", "geoswarm.runtime.cli", "bench", "dmd", "--json"],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "issue 6" in proc.stderr and "Traceback" not in proc.stderr
