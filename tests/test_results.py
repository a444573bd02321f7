"""The typed results of verify, bench and build: frozen, and ``to_json()`` is the documented ``--json`` record."""

import dataclasses

import pytest

from geoswarm.runtime.bench import BenchResult, row
from geoswarm.runtime.build import BuildRecord, SelftestRecord
from geoswarm.runtime.check import VerifyResult, check, skipped
from geoswarm.runtime.cli.output import format_build, format_rows, format_table


def test_verify_record_keys_order_and_verdict():
    ran, skip = check("fd_vs_generated", "metric", [1.0, 2.0], [1.0, 2.0], 1e-8), skipped("gauss_bonnet", "k", "n")
    rec = VerifyResult((ran, skip)).to_json()
    assert list(rec) == ["pass", "checks"] and rec["pass"] is True
    assert list(rec["checks"][0]) == ["name", "quantity", "max_abs", "max_rel", "tol", "pass"]
    assert list(rec["checks"][1]) == ["name", "quantity", "max_abs", "max_rel", "tol", "pass", "skipped"]
    assert rec["checks"][1]["skipped"] == "n" and rec["checks"][1]["pass"] is None
    bad = check("c_double_vs_casadi", "metric", [1.1], [1.0], 1e-10)
    result = VerifyResult((ran, bad, skip))
    assert result.pass_ is False and result.failed() == [bad]
    assert format_table(result.to_json()).splitlines()[-1] == "FAILED: c_double_vs_casadi/metric"
    with pytest.raises(dataclasses.FrozenInstanceError):
        ran.tol = 1.0


def test_bench_record_is_rows_in_order():
    rows = (row("c", "x", 2.0, "ns", "peer", 10.0), row("m4", "y", None, "B", note="no gcc"))
    rec = BenchResult(rows).to_json()
    assert list(rec) == ["rows"] and list(rec["rows"][0]) == [
        "section",
        "case",
        "value",
        "unit",
        "peer",
        "peer_value",
        "ratio",
        "note",
    ]
    assert rec["rows"][0]["ratio"] == 5.0 and rec["rows"][1]["ratio"] is None
    assert format_rows(rec["rows"]).splitlines()[2].split() == ["m4", "y", "-", "B", "-", "-", "-", "no", "gcc"]


def test_build_record_optional_keys():
    host = BuildRecord("host", "double", ("a", "b"), None, cached=False, selftest=SelftestRecord(3, 0, "3 passed"))
    assert list(host.to_json()) == ["target", "precision", "artifacts", "sizes", "cached", "selftest"]
    assert host.to_json()["selftest"] == {"passed": 3, "failed": 0, "output": "3 passed"}
    sizes = {"text": 10, "data": 0, "bss": 0}
    m4 = BuildRecord("cortex-m4", "float", ("o",), sizes, odmd_sizes=sizes, selftest=SelftestRecord(1, 1, "", 1))
    failed = dataclasses.replace(m4, error="self-test failed: 1 failed")
    assert list(failed.to_json()) == ["target", "precision", "artifacts", "sizes", "odmd_sizes", "selftest", "error"]
    assert failed.to_json()["selftest"]["exit_code"] == 1
    assert format_build(m4.to_json()).splitlines() == [
        "built cortex-m4 float:",
        "  o",
        "  size of the library object: text 10 B, data 0 B, bss 0 B",
        "  self-test: 1 passed, 1 failed",
    ]
