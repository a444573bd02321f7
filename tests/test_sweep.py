"""geoswarm sweep: real Dask workers on 127.0.0.1, the Parquet table, resume, failures and spec errors."""

import json
import os
import signal
import subprocess
import sys
import time

import pyarrow.dataset as ds
import pytest
from conftest import cli_json, run_cli, start_cli

from geoswarm.codegen import Potential
from geoswarm.codegen.folder import write_generated
from geoswarm.codegen.manifest import Manifest
from geoswarm.runtime import engine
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


@pytest.mark.parametrize("kind", ["threads", "processes"])
def test_serial_and_two_local_workers_give_the_same_table(golden_copy, tmp_path, monkeypatch, kind):
    """Both kinds of local worker; processes are made to pay (else four short runs stay in this process)."""
    monkeypatch.setenv(engine.KIND_ENV, kind)
    monkeypatch.setattr(engine, "CLUSTER_PAYS_S", 0.0)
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


# --- integrity: one writer, digests, resume's refusals, damaged parts (issue 20) ---


def cells_spec(tmp_path, folder, name="spec.toml", grid="a = [1.5, 2.5]\nd = [0.1, 0.2]\n", fixed=""):
    text = (
        f'command = "simulate"\nfolder = "{folder}"\n[grid]\n{grid}[fixed]\n'
        f'head = [0, 0, "cos(pi/18)", "sin(pi/18)"]\nfollowers = 12\nts = 0.1\nT = 1\n{fixed}'
    )
    return spec_file(tmp_path, text, name)


def one_line_refusal(proc, *fragments):
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


HOLDER = """
import sys, time
from pathlib import Path
from geoswarm.runtime.sweep.lock import hold
out = Path(sys.argv[1])
out.mkdir(exist_ok=True)
with hold(out):
    print("held", flush=True)
    time.sleep(float(sys.argv[2]))
"""


def test_one_writer_per_sweep_folder_a_real_second_process_is_refused_naming_the_holder(golden_copy, tmp_path):
    """A process holds the folder's flock; a sweep --resume into it exits 2 naming the holder's PID and host,
    and leaves the folder as it was. Once the holder is SIGKILLed the kernel has released the lock."""
    spec = cells_spec(tmp_path, golden_copy("sincos"))
    out = tmp_path / "out"
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(out), "60"], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        proc = run_cli("sweep", spec, "--out", out, "--workers", "0", "--resume", timeout=120)
        one_line_refusal(proc, "is in use by another sweep", f"pid {holder.pid} on ")
        assert sorted(p.name for p in out.iterdir()) == [".sweep.lock"]
    finally:
        holder.kill()
        holder.wait(30)
    record = cli_json("sweep", spec, "--out", out, "--workers", "0", "--resume", "--json", timeout=120)
    assert record["runs"] == 4 and len(table(out)) == 4


def test_two_resumes_at_once_never_write_a_row_twice(golden_copy, tmp_path):
    """Two `sweep --resume` started together into one fresh folder (as two `make demo`s): one runs, the other
    is refused while it holds the folder, or finds nothing left; never every row twice."""
    spec = cells_spec(tmp_path, golden_copy("sincos"))
    out = tmp_path / "out"
    procs = [start_cli("sweep", spec, "--out", out, "--workers", "0", "--resume", "--json") for _ in range(2)]
    results = [(p.wait(180), p.communicate()) for p in procs]
    for code, (_, err) in results:
        assert code == 0 or (code == 2 and "is in use by another sweep" in err), err
    rows = table(out)
    assert len(rows) == 4 and len({r["key"] for r in rows}) == 4


def test_sweep_json_records_the_digests_and_the_rows_their_folder(golden_copy, tmp_path):
    folder = golden_copy("sincos")
    spec = cells_spec(tmp_path, folder)
    sweep(spec, tmp_path / "out", workers=0, progress=False)
    record = json.loads((tmp_path / "out" / "sweep.json").read_text())
    digest = Manifest.read(folder).digest
    assert record["folder_digests"] == {str(folder): digest} and len(record["spec_digest"]) == 64
    assert {r["folder_digest"] for r in table(tmp_path / "out")} == {digest}


def test_resume_refuses_a_changed_spec_or_a_regenerated_folder(golden_copy, tmp_path):
    """A resume after the folder was regenerated with another potential at the same path would mix two
    potentials under one name: refused, like a changed grid; the table is untouched."""
    import shutil

    from conftest import GENERATED

    folder = golden_copy("sincos")
    spec = cells_spec(tmp_path, folder)
    out = tmp_path / "out"
    sweep(spec, out, workers=0, progress=False)
    before = table(out)
    other = cells_spec(tmp_path, folder, "other.toml", grid="a = [1.5, 2.0]\nd = [0.1, 0.2]\n")
    one_line_refusal(
        run_cli("sweep", other, "--out", out, "--workers", "0", "--resume"),
        "holds a different sweep (its grid differ); --resume needs the same spec",
    )
    shutil.rmtree(folder)
    shutil.copytree(GENERATED / "elliptic", folder, ignore=shutil.ignore_patterns("build"))
    one_line_refusal(
        run_cli("sweep", spec, "--out", out, "--workers", "0", "--resume"),
        f"folder {folder} changed since the sweep began",
        "mix two folders' rows",
    )
    assert table(out) == before


def test_a_damaged_part_is_set_aside_never_deleted_and_its_runs_redone(golden_copy, tmp_path, monkeypatch, capsys):
    import geoswarm.runtime.sweep.table as tbl

    monkeypatch.setattr(tbl, "PART_ROWS", 1)  # a part per run
    spec = cells_spec(tmp_path, golden_copy("sincos"))
    out = tmp_path / "out"
    sweep(spec, out, workers=0, progress=False)
    whole = table(out)
    parts = sorted((out / "results.parquet").glob("part-*.parquet"))
    assert len(parts) == 4
    damaged = parts[1].read_bytes()[:100]
    parts[1].write_bytes(damaged)
    capsys.readouterr()
    resumed = sweep(spec, out, workers=0, resume=True, progress=False)
    moved = out / "damaged" / f"{parts[1].name}.damaged-1"
    assert resumed.runs == 1 and resumed.set_aside == (str(moved),)
    assert resumed.to_json()["set_aside"] == [str(moved)]
    assert moved.read_bytes() == damaged  # renamed, never deleted
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{parts[1]} is damaged" in err[0] and "its runs are redone" in err[0]
    assert table(out) == whole
    again = sweep(spec, out, workers=0, resume=True, progress=False)
    assert again.runs == 0 and again.set_aside == () and "set_aside" not in again.to_json()


def test_a_refused_sweep_leaves_no_folder_and_the_rerun_is_not_refused(golden_copy, tmp_path):
    """An unreachable scheduler (a closed port on 127.0.0.1) is refused after the folder was claimed: no
    sweep.json, no folder; the same sweep then runs."""
    spec = cells_spec(tmp_path, golden_copy("sincos"))
    out = tmp_path / "out"
    port = _free_port()
    proc = run_cli("sweep", spec, "--out", out, "--scheduler", f"tcp://127.0.0.1:{port}", "--resume")
    one_line_refusal(proc, f"--scheduler tcp://127.0.0.1:{port}: cannot connect")
    assert not out.exists()
    proc = run_cli("sweep", spec, "--out", out, "--scheduler", "http://127.0.0.1:1")
    one_line_refusal(proc, "--scheduler 'http://127.0.0.1:1': unknown scheme 'http'")
    assert cli_json("sweep", spec, "--out", out, "--workers", "0", "--json")["runs"] == 4


def test_make_demo_fresh_then_again_on_local_workers_with_a_quiet_stderr(tmp_path):
    """`make demo`'s sweep line, on a fresh folder and a second time: both exit 0 with nothing on stderr (no
    Dask log line, no warning) but the engine's one note that six short runs stay in this process, and the
    second runs nothing."""
    from conftest import ROOT

    out = tmp_path / "sweep"
    first = run_cli("sweep", ROOT / "examples" / "sweep_sincos.toml", "--out", out, "--workers", "2", "--resume")
    note = first.stderr.splitlines()
    assert first.returncode == 0 and len(note) == 1 and "too little work for a local cluster" in note[0], note
    second = run_cli("sweep", ROOT / "examples" / "sweep_sincos.toml", "--out", out, "--workers", "2", "--resume")
    assert second.returncode == 0 and second.stderr == "", second.stderr
    assert len(table(out)) == 6


# --- values that do nothing, or two things ---


@pytest.fixture(scope="module")
def odd_folders(tmp_path_factory):
    """Folders whose runtime parameter is named like a run parameter (d) or a table column (status)."""
    base = tmp_path_factory.mktemp("odd")
    out = {}
    for name in ("d", "status"):
        folder = base / f"p{name}"
        write_generated(
            Potential.parse(
                f"sin(x/{name}) + cos(y/{name})", ["x", "y"], params={name: None}, name=f"p{name}", defaults={name: 2}
            ),
            folder,
        )
        out[name] = folder
    return out


def test_a_runtime_parameter_named_like_a_run_parameter_or_a_column_is_refused_before_any_run(odd_folders, tmp_path):
    spec = cells_spec(tmp_path, odd_folders["d"], grid="noise_pos = [0.0]\n", fixed="d = 0.1\n")
    one_line_refusal(
        run_cli("sweep", spec, "--out", tmp_path / "o", "--workers", "0"),
        "fixed.d: both a runtime parameter of pd and the run parameter d (--d)",
    )
    spec = cells_spec(tmp_path, odd_folders["status"], grid="status = [1.5, 2.5]\nd = [0.1]\n")
    one_line_refusal(
        run_cli("sweep", spec, "--out", tmp_path / "o", "--workers", "0"),
        "grid.status: the name of one of the table's own columns",
    )
    assert not (tmp_path / "o").exists()


def test_keys_that_would_do_nothing_are_refused_with_the_reason(golden_copy, tmp_path):
    text = (
        f'command = "simulate"\nfolder = ["{golden_copy("sincos")}", "{golden_copy("wavy3")}"]\n'
        "[grid]\na = [1.5, 2]\n[fixed]\nhead = [0, 0, 1, 0]\nfollowers = 5\nd = 0.1\nts = 0.1\nT = 1\n"
    )
    with pytest.raises(SpecError, match=r"grid\.a: a runtime parameter of sincos but not of wavy3, where it would do"):
        Spec.read(spec_file(tmp_path, text))
    spec = cells_spec(tmp_path, golden_copy("sincos"), fixed="k = 3\n")
    one_line_refusal(
        run_cli("sweep", spec, "--out", tmp_path / "o", "--workers", "0"),
        "fixed.k: a control key; simulate does not take it",
    )


@pytest.mark.parametrize(
    "grid, fixed, fragment",
    [
        ("a = [1.5, nan]\n", "", "grid.a: nan is not a finite number"),
        ("a = [1.5]\nd = [inf]\n", "", "grid.d: inf is not a finite number"),
        ("a = [1.5]\n", "noise_pos = 1e400\n", "fixed.noise_pos: inf is not a finite number"),
        ("a = [1.5]\nfollowers = [99999999999999999999]\n", "", "does not fit in a 64-bit integer"),
        ("a = [1.5]\n", "noise_seed = -9223372036854775809\n", "fixed.noise_seed: -9223372036854775809 does not fit"),
    ],
)
def test_nan_inf_and_overflowing_integers_are_refused_as_the_cli_refuses_them(
    golden_copy, tmp_path, grid, fixed, fragment
):
    text = cells_spec(tmp_path, golden_copy("sincos"), grid=grid, fixed=fixed).read_text()
    text = text.replace("followers = 12\n", "") if "followers" in grid else text
    path = spec_file(tmp_path, text)
    one_line_refusal(run_cli("sweep", path, "--out", tmp_path / "o", "--workers", "0"), fragment)
    assert not (tmp_path / "o").exists()


def test_a_bad_grid_value_is_not_blamed_on_a_fixed_key(golden_copy, tmp_path):
    """ts = 5 beyond the fixed T = 1: the message names the grid value that made the cell bad."""
    spec = cells_spec(tmp_path, golden_copy("sincos"), grid="a = [1.5]\nd = [0.1]\nts = [0.1, 5]\n")
    text = spec.read_text().replace("ts = 0.1\n", "")
    # the grid leads; the folder's parameter a takes part in no check of a combination and is left out
    with pytest.raises(SpecError, match=r"^grid d = 0.1, ts = 5.0 \(with fixed\.T = 1.0\): T must be at least ts"):
        list(Spec.read(spec_file(tmp_path, text)).cells())


def test_a_modified_folder_is_one_line_without_allow_modified(golden_copy, tmp_path):
    folder = golden_copy("sincos")
    (folder / "sincos.c").write_text((folder / "sincos.c").read_text() + "int injected;\n")
    proc = run_cli("sweep", cells_spec(tmp_path, folder), "--out", tmp_path / "o", "--workers", "0")
    line = one_line_refusal(proc, "was modified after it was generated", "a sweep runs only unmodified folders")
    assert "--allow-modified" not in line and not (tmp_path / "o").exists()


def test_checking_a_large_spec_shows_a_bar_only_when_it_takes_long(golden_copy, tmp_path, monkeypatch):
    import contextlib

    import geoswarm.runtime.progress as progress
    import geoswarm.runtime.sweep.run as run

    bars = []

    class Bar:
        def __init__(self, total, desc, enabled, unit):
            self.total, self.desc, self.n = total, desc, 0
            bars.append(self)

        def update(self, n=1):
            self.n += n

        def close(self):
            pass

    monkeypatch.setattr(progress, "bar", Bar)
    values = ", ".join(str(1.5 + i / 1000) for i in range(600))
    spec = Spec.read(cells_spec(tmp_path, golden_copy("sincos"), grid=f"a = [{values}]\nd = [0.1]\n"))
    run._check_cells(spec, progress=True)
    assert bars == []  # fast: no bar
    monkeypatch.setattr(run, "CHECK_QUIET_S", 0.0)
    with contextlib.suppress(Exception):
        run._check_cells(spec, progress=True)
    assert [(b.desc, b.total, b.n) for b in bars] == [("checking", 600, 600)]


def test_a_control_spec_refuses_the_estimators_noise_keys(golden_copy, tmp_path):
    """Control never reads noise_pos, noise_height or noise_seed: a key for one would label rows with a value
    that did nothing."""
    text = cells_spec(tmp_path, golden_copy("sincos"), fixed="noise_pos = 0.01\n").read_text()
    with pytest.raises(SpecError, match=r"^fixed\.noise_pos: control does not use it"):
        Spec.read(spec_file(tmp_path, text.replace('"simulate"', '"control"')))


def test_a_cell_without_estimate_is_a_no_estimate_row_with_the_reason(tmp_path):
    folder = tmp_path / "plane"
    write_generated(Potential.parse("x + 2*y", ["x", "y"], name="plane"), folder)
    text = f"""
command = "simulate"
folder = "{folder}"
[grid]
followers = [12]
[fixed]
head = [0, 0, 1, 0]
d = 0.1
ts = 0.1
T = 0.5
"""
    result = sweep(spec_file(tmp_path, text), tmp_path / "out", workers=0, progress=False)
    assert result.status == "ok" and result.failed == 0
    [row] = table(tmp_path / "out")
    assert row["status"] == "no_estimate" and row["error"].startswith("K = 0 at every point of the run")


@pytest.mark.slow
def test_a_million_cell_spec_over_a_parameter_checks_in_seconds(golden_copy, tmp_path):
    """Cells that differ only in the folder's runtime parameter are checked once; the bad d is found."""
    a = ", ".join(str(1 + i / 1000) for i in range(1000))
    d = ", ".join(str(0.01 + i / 1e4) for i in range(999)) + ", 2"
    spec = cells_spec(tmp_path, golden_copy("sincos"), grid=f"d = [{d}]\na = [{a}]\n", fixed="step = 0.000001\n")
    t0 = time.process_time()
    with pytest.raises(SpecError, match=r"^grid d = 2.0 \(with fixed\.step = 1e-06\): step 1e-06 gives 2e\+06"):
        list(Spec.read(spec).cells(keyed=False))
    assert time.process_time() - t0 < 30  # about 4 s of CPU here
