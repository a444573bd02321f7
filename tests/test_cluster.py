"""``geoswarm cluster``: a real LocalCluster on 127.0.0.1 kept running in a background process, found by a
sweep through its scheduler file (``--scheduler auto``), stopped; a stale file is ignored with a note."""

import json
import os

import pyarrow.dataset as ds
import pytest
from conftest import run_cli

from geoswarm.runtime import cluster
from geoswarm.runtime.sweep import sweep

SPEC = """
command = "simulate"
folder = "{folder}"
[grid]
a = [1.5, 2.5]
d = [0.1, 0.2]
[fixed]
head = [0, 0, "cos(pi/18)", "sin(pi/18)"]
followers = 12
ts = 0.1
T = 1
"""


def table(out):
    rows = ds.dataset(out / "results.parquet").to_table().drop(["wall_s"]).to_pylist()
    return sorted(rows, key=lambda r: r["key"])


@pytest.fixture
def file(tmp_path, monkeypatch):
    """A scheduler file of this test's own (the variable reaches the CLI's processes too)."""
    path = tmp_path / "state" / "scheduler.json"
    monkeypatch.setenv(cluster.FILE_ENV, str(path))
    return path


@pytest.mark.slow  # a LocalCluster in a background process
def test_a_started_cluster_runs_a_sweep_through_auto_and_stops(golden_copy, tmp_path, file):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC.format(folder=golden_copy("sincos")))
    started = run_cli("cluster", "start", "--workers", "1", "--json")
    assert started.returncode == 0, started.stderr
    state = json.loads(started.stdout)
    try:
        assert state["status"] == "running" and state["address"].startswith("tcp://127.0.0.1:")
        assert json.loads(file.read_text())["address"] == state["address"]
        again = run_cli("cluster", "start")
        assert again.returncode == 2 and "a cluster is running already" in again.stderr
        on = sweep(spec, tmp_path / "auto", scheduler="auto", progress=False)
        here = sweep(spec, tmp_path / "serial", workers=0, progress=False)
        assert on.runs == here.runs == 4 and table(tmp_path / "auto") == table(tmp_path / "serial")
    finally:
        stopped = run_cli("cluster", "stop", "--json")
    assert stopped.returncode == 0 and json.loads(stopped.stdout)["status"] == "stopped"
    assert not file.exists() and cluster.status().status == "none"
    with pytest.raises(ProcessLookupError):
        os.kill(state["pid"], 0)


def test_a_stale_file_is_ignored_with_a_note_and_local_workers_run(golden_copy, tmp_path, file, capsys):
    """A file whose process is gone (a pid no process has) and whose port nothing listens on."""
    file.parent.mkdir(parents=True)
    file.write_text(json.dumps({"address": "tcp://127.0.0.1:9", "pid": 2**22 + 12345, "workers": 2}))
    assert cluster.status().status == "stale"
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC.format(folder=golden_copy("sincos")))
    capsys.readouterr()
    on = sweep(spec, tmp_path / "auto", scheduler="auto", progress=False)
    assert on.runs == 4 and on.failed == 0
    err = capsys.readouterr().err
    assert "--scheduler auto" in err and "is gone; running on local workers" in err
    assert cluster.stop().status == "stale" and not file.exists()
    assert cluster.stop().status == "none"


def test_no_cluster_is_status_none_and_start_options_are_checked(file):
    status = run_cli("cluster", "status")
    assert status.returncode == 0 and status.stdout.startswith("cluster none; scheduler file ")
    refused = run_cli("cluster", "stop", "--workers", "2")
    assert refused.returncode == 2 and "--workers is for cluster start" in refused.stderr
    assert run_cli("cluster", "start", "--workers", "0").returncode == 2
    assert not file.exists()
