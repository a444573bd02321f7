"""geoswarm sweep: real Dask workers on 127.0.0.1, the Parquet table, resume, failures and spec errors."""

import json
import os
import signal
import subprocess
import sys
import time

import pyarrow.dataset as ds
import pytest
from conftest import run_cli

from geoswarm.codegen import Potential
from geoswarm.codegen.folder import write_generated
from geoswarm.codegen.manifest import Manifest
from geoswarm.runtime.buildcache import library, pack
from geoswarm.runtime.sweep import Spec, SpecError, sweep

pytestmark = pytest.mark.slow  # each test here takes over a second; `make test-fast` leaves them out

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
    """The table's rows by key, without the one measured column (wall_s)."""
    rows = ds.dataset(out / "results.parquet").to_table().drop(["wall_s"]).to_pylist()
    return sorted(rows, key=lambda r: r["key"])


def spec_file(tmp_path, text, name="spec.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_serial_and_two_local_workers_give_the_same_table(golden_copy, tmp_path):
    spec = spec_file(tmp_path, SPEC.format(folder=golden_copy("sincos")))
    serial = sweep(spec, tmp_path / "serial", workers=0, progress=False)
    local = sweep(spec, tmp_path / "local", workers=2, progress=False)
    assert serial.runs == local.runs == 4 and serial.failed == 0
    rows = table(tmp_path / "serial")
    assert rows == table(tmp_path / "local")
    assert {(r["a"], r["d"]) for r in rows} == {(1.5, 0.1), (1.5, 0.2), (2.5, 0.1), (2.5, 0.2)}
    assert all(r["status"] == "ok" and r["metric_median_pct"] > 0 for r in rows)
    assert json.loads(rows[0]["head"])[2] == pytest.approx(0.984807753012208)


def test_a_failing_cell_is_a_row_and_the_sweep_succeeds(tmp_path):
    """A cap of radius 2: the followers of 40 · 0.1 reach its rim at s = π and leave the real domain."""
    folder = tmp_path / "cap"
    write_generated(
        Potential.parse("sqrt(4 - x**2 - y**2)", ["x", "y"], name="cap", domain={"x": (-1, 1), "y": (-1, 1)}),
        folder,
    )
    text = f"""
command = "simulate"
folder = "{folder}"
[grid]
followers = [4, 40]
[fixed]
head = [0, 0, 0, 1]
d = 0.1
ts = 0.1
T = 0.5
"""
    result = sweep(spec_file(tmp_path, text), tmp_path / "out", workers=0, progress=False)
    assert result.status == "ok" and result.runs == 2 and result.failed == 1
    rows = {r["followers"]: r for r in table(tmp_path / "out")}
    assert rows[4]["status"] == "ok" and rows[40]["status"] == "failed"
    assert "non-finite" in rows[40]["error"] and "\n" not in rows[40]["error"]
    assert rows[40]["metric_median_pct"] is None and rows[4]["metric_n_kept"] > 0


@pytest.mark.parametrize(
    "edit, fragment",
    [
        ({"extra": "colour = 3\n"}, "colour: unknown key"),
        ({"grid": "d = []\n"}, "grid.d: must be a non-empty list"),
        ({"grid": "d = [0.1, -1]\n"}, "grid.d: d must be a positive finite number"),
        ({"grid": "wind = [1]\n"}, "grid.wind: unknown key for simulate"),
        ({"fixed": "followers = 2\n"}, "fixed.followers: followers must be at least 3"),
        ({"fixed": "followers = 5\nside = 'up'\n"}, "fixed.side: side must be left or right"),
    ],
)
def test_spec_errors_are_one_line_naming_the_key_before_any_run(golden_copy, tmp_path, edit, fragment):
    base = {
        "extra": "",
        "grid": "d = [0.1]\n",
        "fixed": "followers = 5\n",
    }
    base.update(edit)
    text = (
        f'command = "simulate"\nfolder = "{golden_copy("sincos")}"\n{base["extra"]}'
        f"[grid]\n{base['grid']}[fixed]\n{base['fixed']}head = [0, 0, 1, 0]\nts = 0.1\nT = 1\n"
    )
    path = spec_file(tmp_path, text)
    with pytest.raises(SpecError, match=fragment):
        list(Spec.read(path).cells())
    proc = run_cli("sweep", str(path), "--out", str(tmp_path / "o"), "--workers", "0")
    assert proc.returncode == 2 and fragment in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_an_interrupted_sweep_resumes_with_only_the_missing_keys(golden_copy, tmp_path):
    """SIGINT the client mid-sweep: the finished runs are kept (each part is written whole, by rename);
    --resume runs the rest, and the table equals an uninterrupted one."""
    text = SPEC.format(folder=golden_copy("sincos")).replace("a = [1.5, 2.5]", "a = [1.2, 1.5, 1.8, 2.1, 2.4, 2.7]")
    spec = spec_file(tmp_path, text)
    sweep(spec, tmp_path / "whole", workers=0, progress=False)
    code = (
        "import sys, geoswarm.runtime.sweep.table as e\n"
        "e.PART_ROWS = 1\n"  # a part per run, so the test sees the sweep advance
        "from geoswarm.runtime.cli import main\n"
        f"sys.exit(main(['sweep', {str(spec)!r}, '--out', {str(tmp_path / 'cut')!r}, '--workers', '0']))\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    parts = tmp_path / "cut" / "results.parquet"
    while time.monotonic() < deadline and len(list(parts.glob("part-*.parquet"))) < 3:
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(60) == 130, proc.stderr.read()
    kept = table(tmp_path / "cut") if (tmp_path / "cut" / "results.parquet").exists() else []
    assert 0 < len(kept) < 12
    resumed = sweep(spec, tmp_path / "cut", workers=0, resume=True, progress=False)
    assert resumed.runs == 12 - len(kept)
    assert table(tmp_path / "cut") == table(tmp_path / "whole")
    with pytest.raises(Exception, match="--resume"):
        sweep(spec, tmp_path / "cut", workers=0, progress=False)


def _free_port():
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_real_cluster_survives_a_killed_worker(golden_copy, tmp_path):
    """`dask scheduler` and two `dask worker` processes on 127.0.0.1, started in a folder with no checkout:
    the sweep ships the generated folder to them. One worker is SIGKILLed mid-sweep; Dask reruns its
    tasks on the other, and the table is complete and equal to the serial one."""
    from pathlib import Path

    dask = str(Path(sys.executable).parent / "dask")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    text = SPEC.format(folder=golden_copy("sincos")).replace("a = [1.5, 2.5]", "a = [1.2, 1.5, 1.8, 2.1, 2.4, 2.7]")
    spec = spec_file(tmp_path, text)
    sweep(spec, tmp_path / "serial", workers=0, progress=False)
    bare = tmp_path / "bare"
    bare.mkdir()
    common = {"cwd": bare, "stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    procs = [
        subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"], **common)
    ]
    try:
        worker = [dask, "worker", address, "--no-nanny", "--nthreads", "1", "--no-dashboard", "--host", "127.0.0.1"]
        for i in range(2):  # each worker its own cache: nothing shared on disk but what travels with the tasks
            env = {**os.environ, "GEOSWARM_CACHE": str(tmp_path / f"cache-{i}")}
            procs.append(subprocess.Popen(worker, env=env, **common))
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        code = (
            "import sys, geoswarm.runtime.sweep.table as e\n"
            "e.PART_ROWS = 1\n"
            "from geoswarm.runtime.cli import main\n"
            f"out = {str(tmp_path / 'remote')!r}\n"
            f"sys.exit(main(['sweep', {str(spec)!r}, '--out', out, '--scheduler', {address!r}]))\n"
        )
        client_proc = subprocess.Popen([sys.executable, "-c", code], cwd=bare, stderr=subprocess.PIPE, text=True)
        parts = tmp_path / "remote" / "results.parquet"
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and len(list(parts.glob("part-*.parquet"))) < 2:
            time.sleep(0.02)
        procs[1].send_signal(signal.SIGKILL)
        assert client_proc.wait(180) == 0, client_proc.stderr.read()
    finally:
        for p in procs:
            p.kill()
            p.wait(30)
    assert table(tmp_path / "remote") == table(tmp_path / "serial")
    survivor = list((tmp_path / "cache-1" / "sweep").glob("*/sincos/build/lib-double/libsincos.so"))
    assert len(survivor) == 1  # the worker built the folder that travelled with its tasks


def test_the_build_cache_is_keyed_by_content_and_a_tampered_copy_is_replaced(golden_copy, tmp_path, monkeypatch):
    monkeypatch.setenv("GEOSWARM_CACHE", str(tmp_path / "cache"))
    folder = golden_copy("sincos")
    blob, digest = pack(folder), Manifest.read(folder).digest
    lib = library.__wrapped__(blob, digest)
    root = tmp_path / "cache" / "sweep" / digest[:32] / "sincos"
    assert lib.folder == root and (root / "build" / "lib-double" / "libsincos.so").is_file()
    built = (root / "build" / "lib-double" / "libsincos.so").stat().st_mtime_ns
    assert library.__wrapped__(blob, digest).folder == root  # a second load builds nothing
    assert (root / "build" / "lib-double" / "libsincos.so").stat().st_mtime_ns == built
    source = (root / "sincos.c").read_bytes()
    (root / "sincos.c").write_bytes(source + b"int injected;\n")
    lib = library.__wrapped__(blob, digest)
    assert (root / "sincos.c").read_bytes() == source and lib.call("gaussian_curvature", [[0.1, 0.2]], [2.0]).shape == (
        1,
        1,
    )
    assert not [p for p in (tmp_path / "cache" / "sweep").iterdir() if p.name.startswith(".")]
