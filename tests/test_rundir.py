"""Run folders: strict JSON, written also when a run fails, and only geoswarm's own run folders replaced."""

import json
import math

import numpy as np
import pytest

from geoswarm.codegen.errors import InputError, SimulationError
from geoswarm.runtime.rundir import dumps, is_run_folder, json_safe, write_run


def test_json_is_strict():
    text = dumps({"a": float("nan"), "b": [1.0, float("inf")], "c": np.float64(2.5), "d": np.int64(3)})
    assert json.loads(text) == {"a": None, "b": [1.0, None], "c": 2.5, "d": 3}
    assert "NaN" not in text and "Infinity" not in text
    assert json_safe((math.nan,)) == [None]


def test_a_failed_run_still_lands_with_its_error(tmp_path):
    def body(tmp):
        (tmp / "part.txt").write_text("computed so far")
        raise SimulationError("agent 3 left the domain at t = 1.2")

    summary = write_run(tmp_path / "r", {"config": {}, "status": "failed"}, body)
    assert summary["status"] == "failed" and "agent 3" in summary["error"]
    saved = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert saved["error"] == summary["error"] and (tmp_path / "r" / "part.txt").is_file()
    assert is_run_folder(tmp_path / "r")


def test_a_bug_is_not_a_failed_run(tmp_path):
    write_run(tmp_path / "r", {"config": {}, "status": "failed"}, lambda tmp: None)
    before = (tmp_path / "r" / "summary.json").read_bytes()

    def body(tmp):
        raise ZeroDivisionError("a bug")

    with pytest.raises(ZeroDivisionError):
        write_run(tmp_path / "r", {"config": {}, "status": "failed"}, body, force=True)
    assert (tmp_path / "r" / "summary.json").read_bytes() == before


def test_a_foreign_summary_json_is_not_a_run(tmp_path):
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "summary.json").write_text('{"title": "my report"}')
    assert not is_run_folder(tmp_path / "x")
    with pytest.raises(InputError, match="already exists; pass --force"):
        write_run(tmp_path / "x", {"config": {}}, lambda tmp: None)
    with pytest.raises(InputError, match="not a geoswarm run folder"):
        write_run(tmp_path / "x", {"config": {}}, lambda tmp: None, force=True)
