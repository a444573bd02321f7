"""The folder handle: a folder is opened once (manifest read, files hashed), and every command works on the
handle. Measured before the handle (issue 18): simulate read the manifest 5 times; a serial map read it 7
times, hashed the files 3 times, tarred the folder and compiled the library twice."""

import tarfile

import pytest

import geoswarm.runtime.build as build
from geoswarm.codegen.errors import ManifestError
from geoswarm.codegen.manifest import Manifest
from geoswarm.runtime import Folder, load, open_folder
from geoswarm.runtime.cli import main
from geoswarm.runtime.maps import MapConfig, Region, curvature_map
from geoswarm.runtime.swarm import SwarmConfig, simulate


@pytest.fixture
def counts(monkeypatch):
    """Counters of Manifest.read, Manifest.check_files, compiler calls and tar archives opened."""
    seen = {"read": 0, "hash": 0, "compile": 0, "tar": 0}
    read, check, run, tar = Manifest.read.__func__, Manifest.check_files, build._run, tarfile.open

    def counted(key, f):
        def wrapper(*a, **k):
            seen[key] += 1
            return f(*a, **k)

        return wrapper

    def compiler(cmd, *a, **k):
        seen["compile"] += "-shared" in cmd or "-c" in cmd
        return run(cmd, *a, **k)

    monkeypatch.setattr(Manifest, "read", classmethod(counted("read", read)))
    monkeypatch.setattr(Manifest, "check_files", counted("hash", check))
    monkeypatch.setattr(build, "_run", compiler)
    monkeypatch.setattr(tarfile, "open", counted("tar", tar))
    return seen


def test_simulate_reads_the_manifest_once_and_hashes_once(golden_copy, tmp_path, counts):
    d = golden_copy("sincos")
    cfg = SwarmConfig(head=(0.0, 0.0, 1.0, 0.0), followers=5, d=0.1, ts=0.1, T=1.0, params=[2.0])
    summary = simulate(open_folder(d), cfg, tmp_path / "run", plot=False)
    assert summary.status == "ok"
    assert counts == {"read": 1, "hash": 1, "compile": 1, "tar": 0}
    simulate(open_folder(d), cfg, tmp_path / "again", plot=False)
    assert counts["compile"] == 1  # the second run reuses the build


def test_the_simulate_command_reads_the_manifest_once(golden_copy, tmp_path, counts, capsys):
    """The CLI opens the handle once; the flags become the folder's parameter values from its manifest."""
    d = golden_copy("sincos")
    flags = ["--head=0,0,1,0", "--followers", "5", "--d", "0.1", "--ts", "0.1", "--T", "1", "--no-plot"]
    assert main(["simulate", str(d), *flags, "--out", str(tmp_path / "r"), "--json"]) == 0
    capsys.readouterr()
    assert counts == {"read": 1, "hash": 1, "compile": 1, "tar": 0}


@pytest.mark.slow
def test_verify_reads_the_manifest_once(golden_copy, counts, capsys):
    """verify read the manifest 8 times and hashed the files 5 times before the handle; now once each, and
    one compile per precision it checks (double and float)."""
    assert main(["verify", str(golden_copy("sincos")), "--points", "20", "--json"]) == 0
    capsys.readouterr()
    assert counts == {"read": 1, "hash": 1, "compile": 2, "tar": 0}


def test_a_serial_map_runs_on_the_loaded_library(golden_copy, tmp_path, counts):
    """workers=0: the passes run in this process on the library the map loaded: no tar, no cache, one compile."""
    cfg = MapConfig(region=Region(-1, 1, -1, 1), followers=8, d=0.1, ts=0.1, grid=40, params=[2.0])
    summary = curvature_map(open_folder(golden_copy("sincos")), cfg, tmp_path / "m", workers=0, progress=False)
    assert summary.status == "ok" and summary.errors is not None
    assert counts == {"read": 1, "hash": 1, "compile": 1, "tar": 0}


def test_the_trust_decision_is_made_once_on_the_handle(golden_copy):
    d = golden_copy("sincos")
    (d / "sincos.c").write_bytes((d / "sincos.c").read_bytes() + b"\n")
    with pytest.raises(ManifestError, match="was modified"):
        open_folder(d)
    handle = open_folder(d, allow_modified=True)
    assert isinstance(handle, Folder) and handle.allow_modified and handle.name == "sincos"
    assert open_folder(handle) is handle  # a handle is taken as it was opened
    assert load(handle).call("gaussian_curvature", [[0.1, 0.2]], [2.0]).shape == (1, 1)
    assert load(handle, "casadi").handle is handle
    with pytest.raises(ManifestError, match="was modified"):
        load(d)  # a path is opened (and checked) by load itself


def test_a_serial_sweep_runs_in_process_with_one_compile(golden_copy, tmp_path, counts):
    from geoswarm.runtime.sweep import sweep

    spec = tmp_path / "spec.toml"
    spec.write_text(
        f'command = "simulate"\nfolder = "{golden_copy("sincos")}"\n[grid]\nd = [0.1, 0.2]\n'
        "[fixed]\nhead = [0, 0, 1, 0]\nfollowers = 5\nts = 0.1\nT = 1\n"
    )
    assert sweep(spec, tmp_path / "out", workers=0, progress=False).runs == 2
    assert counts["compile"] == 1 and counts["tar"] == 0 and counts["hash"] == 1
