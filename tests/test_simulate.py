"""`geoswarm simulate` as a user runs it: outputs of docs/cli.md, bad input, runs that fail midway."""

import json

import numpy as np
import pytest
from conftest import cli_json, lattice, run_cli
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as hst

from geoswarm.codegen import Potential
from geoswarm.codegen.folder import write_generated
from geoswarm.runtime.swarm import ESTIMATORS, WITH_ERROR_BAR

pytestmark = pytest.mark.slow  # each test here takes over a second; `make test-fast` leaves them out

HEAD = "--head=0,0,cos(pi/18),sin(pi/18)"


def test_simulate_writes_summary_and_agents(golden_copy, tmp_path):
    d = golden_copy("sincos")
    out = tmp_path / "run"
    summary = cli_json("simulate", str(d), HEAD, *lattice("10"), "--out", str(out), "--json")
    assert summary == json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and set(summary) >= {"status", "config", "estimators", "conjugate", "wall_s"}
    assert set(summary["estimators"]) == set(ESTIMATORS)
    for st in summary["estimators"].values():
        assert set(st) == {
            "mean_pct",
            "median_pct",
            "p90_pct",
            "max_pct",
            "scaled_mean_pct",
            "n_kept",
            "n_lost_conjugate",
            "error_bar_median",
            "calibration",
        }
    assert summary["conjugate"] == {"geodesics_with_zero": 0, "min_s": None}
    assert summary["config"]["params"] == [2.0]  # from the manifest's defaults
    z = np.load(out / "agents.npz")
    assert z["t"].shape == (11,) and np.allclose(z["t"], np.arange(11) * 0.1)
    assert z["x"].shape == (11, 11, 2) and z["K"].shape == (11, 11) and z["J"].shape == (11, 11)
    for name in ESTIMATORS:
        k = z[f"kappa_{name}"]
        assert k.shape == (11, 11) and np.all(np.isnan(k[:, [0, 10]]))
    for name in WITH_ERROR_BAR:
        E, k = z[f"E_{name}"], z[f"kappa_{name}"]
        assert E.shape == (11, 11) and np.array_equal(np.isnan(E), np.isnan(k)) and np.all(E[np.isfinite(E)] >= 0)
        assert 0 <= summary["estimators"][name]["calibration"] <= 1
    assert all(summary["estimators"][n]["calibration"] is None for n in ESTIMATORS if n not in WITH_ERROR_BAR)
    assert (out / "formation.png").stat().st_size > 10_000
    human = run_cli("simulate", str(d), HEAD, *lattice("10"), "--out", str(out), "--force")
    assert human.returncode == 0 and "metric_signed" in human.stdout and "conjugate points: 0" in human.stdout


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--followers", "2"], "at least 3"),
        (["--d", "0"], "--d must be a positive"),
        (["--ts", "-0.1"], "--ts must be a positive"),
        (["--head=0,0,0,0"], "velocity is zero"),
        (["--head=0,0,1"], "four finite numbers"),
        (["--head=0,0,foo,1"], "unknown name 'foo'"),
    ],
)
def test_bad_input_one_line_exit_2(golden_copy, tmp_path, args, fragment):
    base = {"--followers": "10", "--d": "0.1", "--ts": "0.1"}
    flags = dict(base)
    head = HEAD
    for a in args:
        if a.startswith("--head"):
            head = a
    it = iter([a for a in args if not a.startswith("--head")])
    for key in it:
        flags[key] = next(it)
    argv = [str(golden_copy("sincos")), head, "--T", "1", "--out", str(tmp_path / "r")]
    for k, v in flags.items():
        argv += [k, v]
    proc = run_cli("simulate", *argv)
    assert proc.returncode == 2 and fragment in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "r").exists(), "bad flags are refused before anything is written"
    assert not list(tmp_path.glob(".r.*")), "no temporary sibling is left behind"


def test_bad_flags_leave_an_existing_run_intact(golden_copy, tmp_path):
    folder, out = str(golden_copy("sincos")), tmp_path / "r"
    good = run_cli("simulate", folder, HEAD, *lattice("10"), "--out", str(out))
    assert good.returncode == 0, good.stderr
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    bad = run_cli("simulate", folder, HEAD, *lattice("0"), "--out", str(out))
    assert bad.returncode == 2 and "--followers" in bad.stderr and "got 0" in bad.stderr, bad.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


@pytest.mark.parametrize(
    ("domain", "cause"),
    [
        ({"x": (-1, 1), "y": (-1, 1)}, "left the declared domain"),  # the head reaches y = 1 first
        (None, "non-finite"),  # no --domain: the followers reach the rim, where F stops being real
    ],
)
def test_leaving_the_domain_fails_with_agent_and_time(tmp_path, domain, cause):
    # A hemisphere of radius 2: the followers (left of a head heading +y) reach its rim at s = π < N·d.
    write_generated(
        Potential.parse("sqrt(4 - x**2 - y**2)", ["x", "y"], name="cap", **({"domain": domain} if domain else {})),
        tmp_path / "cap",
    )
    out = tmp_path / "r"
    proc = run_cli("simulate", str(tmp_path / "cap"), "--head=0,0,0,1", *lattice("40"), "--out", str(out))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert "t = " in proc.stderr and "agent " in proc.stderr and cause in proc.stderr, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and cause in summary["error"] and summary["config"]["followers"] == 40


def test_missing_parameter_value(tmp_path):
    write_generated(Potential.parse("(x**2+y**2)/a", ["x", "y"], {"a": None}, name="ell"), tmp_path / "e")
    proc = run_cli(
        "simulate",
        str(tmp_path / "e"),
        HEAD,
        *lattice(),
        "--out",
        str(tmp_path / "r"),
    )
    assert proc.returncode == 2 and "--param a=VALUE" in proc.stderr
    proc = run_cli(
        "simulate",
        str(tmp_path / "e"),
        HEAD,
        *lattice(),
        "--param",
        "a=20",
        "--out",
        str(tmp_path / "r"),
        "--backend",
        "casadi",
    )
    assert proc.returncode == 0, proc.stderr


def test_refuses_to_replace_a_foreign_folder(golden_copy, tmp_path):
    (tmp_path / "r").mkdir()
    (tmp_path / "r" / "notes.txt").write_text("keep")
    proc = run_cli(
        "simulate",
        str(golden_copy("sincos")),
        HEAD,
        *lattice(),
        "--out",
        str(tmp_path / "r"),
    )
    assert proc.returncode == 2 and (tmp_path / "r" / "notes.txt").read_text() == "keep"


@pytest.mark.parametrize(
    "flags, fragment",
    [
        (["--step", "1e-300"], "--step 1e-300 gives 1e+299 RK4 steps"),
        (["--ts", "1e-9", "--T", "1e3"], "agent-steps: about"),
        (["--T", "0.05"], "--T must be at least ts"),
    ],
)
def test_absurd_runs_are_refused_with_an_estimate(golden_copy, tmp_path, flags, fragment):
    base = {"--followers": "10", "--d": "0.1", "--ts": "0.1", "--T": "1"}
    it = iter(flags)
    for key in it:
        base[key] = next(it)
    argv = [str(golden_copy("sincos")), HEAD, "--out", str(tmp_path / "r")]
    for k, v in base.items():
        argv += [k, v]
    proc = run_cli("simulate", *argv)
    assert proc.returncode == 2 and fragment in proc.stderr, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and not (tmp_path / "r").exists()


def test_the_swarm_refuses_a_lorentzian_surface(tmp_path):
    import sympy as sp

    from geoswarm.codegen import Metric

    x, y = sp.symbols("x y", real=True)
    write_generated(Metric(sp.Matrix([[-1, 0], [0, 1 + x**2]]), [x, y], name="lor", signature=(1, 1)), tmp_path / "l")
    proc = run_cli(
        "simulate",
        str(tmp_path / "l"),
        HEAD,
        *lattice(),
        "--out",
        str(tmp_path / "r"),
    )
    assert proc.returncode == 2 and "needs a Riemannian surface" in proc.stderr, proc.stderr


def test_a_run_command_reads_a_folder_without_sympy_or_scipy(golden_copy, tmp_path):
    """simulate with plain numbers imports no SymPy (its import costs more than a run) and no SciPy (the jet
    estimator runs on the lattice, geoswarm.runtime.sensing, with no k-d tree); --no-plot --npz plain writes
    no figure and an uncompressed agents.npz with the same arrays."""
    import json
    import subprocess
    import sys
    import zipfile

    import numpy as np

    d = golden_copy("sincos")
    code = (
        "import sys, runpy; sys.argv = ['geoswarm', *sys.argv[1:]]\n"
        "try:\n    runpy.run_module('geoswarm.runtime.cli', run_name='__main__')\n"
        "except SystemExit:\n    pass\n"
        "print('LOADED', 'sympy' in sys.modules, 'scipy' in sys.modules, 'geoswarm.runtime.sensing' in sys.modules)"
    )
    args = [str(d), "--head=0,0,1,0", "--followers", "20", "--d", "0.1", "--ts", "0.1", "--T", "1"]
    proc = subprocess.run(
        [sys.executable, "-c", code, "simulate", *args, "--out", str(tmp_path / "r"), "--no-plot", "--npz", "plain"],
        capture_output=True,
        text=True,
    )
    assert "LOADED False False True" in proc.stdout, proc.stderr
    assert not (tmp_path / "r" / "formation.png").exists()
    with zipfile.ZipFile(tmp_path / "r" / "agents.npz") as z:
        assert all(info.compress_type == zipfile.ZIP_STORED for info in z.infolist())
    plain = run_cli("simulate", *args, "--out", str(tmp_path / "c"))
    assert plain.returncode == 0, plain.stderr
    a, b = np.load(tmp_path / "r" / "agents.npz"), np.load(tmp_path / "c" / "agents.npz")
    assert sorted(a) == sorted(b) and all(np.array_equal(a[k], b[k], equal_nan=True) for k in a)
    assert json.loads((tmp_path / "c" / "summary.json").read_text())["status"] == "ok"


def test_jet_flags_reach_the_config_and_are_checked(golden_copy, tmp_path):
    d = golden_copy("sincos")
    out = tmp_path / "run"
    args = [str(d), HEAD, *lattice("10"), "--no-plot"]
    summary = cli_json("simulate", *args, "--jet-radius", "0.6", "--jet-degree", "3", "--out", str(out), "--json")
    assert summary["config"]["jet_radius"] == 0.6 and summary["config"]["jet_degree"] == 3
    assert summary["estimators"]["jet"]["n_kept"] > 0
    for flag, value, fragment in (("--jet-radius", "0", "--jet-radius"), ("--jet-degree", "5", "--jet-degree")):
        proc = run_cli("simulate", *args, flag, value, "--out", str(tmp_path / "bad"))
        assert proc.returncode == 2 and fragment in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


@pytest.fixture(scope="module")
def shapes(tmp_path_factory):
    """A hemisphere of radius 1 without --domain, and a plane (K ≡ 0)."""
    root = tmp_path_factory.mktemp("shapes")
    write_generated(Potential.parse("sqrt(1 - x**2 - y**2)", ["x", "y"], name="hemi"), root / "hemi")
    write_generated(Potential.parse("x + 2*y", ["x", "y"], name="plane"), root / "plane")
    box = {"x": (-0.8, 0.8), "y": (-0.8, 0.8)}
    write_generated(Potential.parse("sqrt(1 - x**2 - y**2)", ["x", "y"], name="cap", domain=box), root / "cap")
    return root


def _simulate(capsys, folder, *flags):
    from geoswarm.runtime.cli import main

    rc = main(["simulate", str(folder), *flags, "--no-plot"])
    return rc, capsys.readouterr().err


def test_a_head_over_the_rim_of_a_hemisphere_fails_naming_agent_and_time(shapes, tmp_path, capsys):
    """The chart's stepper turns back at the rim with every value finite: the lost unit speed shows it."""
    rc, err = _simulate(capsys, shapes / "hemi", "--head=0,0,1,0", *lattice("5", T="3"), "--out", str(tmp_path / "r"))
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "the head (agent 0) lost unit speed at t = " in err and "reference solve" not in err, err
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["status"] == "failed"


@pytest.mark.parametrize("reference", [False, True])
def test_a_head_that_starts_where_f_is_not_real_is_refused_before_any_file(shapes, tmp_path, capsys, reference):
    flags = ["--head=2,0,1,0", *lattice("5"), "--out", str(tmp_path / "r"), *(["--reference"] if reference else [])]
    rc, err = _simulate(capsys, shapes / "hemi", *flags)
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "--head starts at (2, 0), where g is not a metric" in err and "reference solve" not in err, err
    assert not (tmp_path / "r").exists()


def test_the_reference_solve_is_blamed_only_when_asked_for(shapes, tmp_path, capsys):
    flags = ["--head=0.5,0.3,1,0.4", *lattice("5", T="4")]
    rc, err = _simulate(capsys, shapes / "hemi", *flags, "--out", str(tmp_path / "rk4"))
    assert rc == 2 and "went non-finite at t = " in err and "reference solve" not in err, err
    rc, err = _simulate(capsys, shapes / "hemi", *flags, "--reference", "--out", str(tmp_path / "ref"))
    assert rc == 2 and "(--reference)" in err, err


def test_a_plane_is_no_estimate_with_the_reason_and_its_absolute_error(shapes, tmp_path, capsys):
    rc, err = _simulate(capsys, shapes / "plane", "--head=0,0,1,0.2", *lattice("12"), "--out", str(tmp_path / "r"))
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert rc == 0 and summary["status"] == "no_estimate" and "nan" not in (tmp_path / "r" / "summary.json").read_text()
    assert summary["reason"].startswith("K = 0 at every point of the run (a flat surface)")
    assert err.strip() == f"geoswarm simulate: no estimate: {summary['reason']}"
    largest = float(summary["reason"].split("estimated is ")[1].split(" ")[0])
    assert largest < 1e-9  # the metric estimators read the plane as flat


def test_run_swarm_reports_no_estimate_and_ok(shapes, golden_copy):
    from geoswarm.runtime import open_folder
    from geoswarm.runtime.backends import load
    from geoswarm.runtime.swarm import SwarmConfig, run_swarm

    cfg = SwarmConfig(head=(0.0, 0.0, 1.0, 0.2), followers=12, d=0.1, ts=0.1, T=1.0)
    flat = run_swarm(load(open_folder(shapes / "plane")), cfg)
    assert flat.status == "no_estimate" and flat.to_json()["reason"] == flat.reason
    curved = run_swarm(load(open_folder(golden_copy("sincos"))), SwarmConfig(**{**cfg.__dict__, "params": [2.0]}))
    assert curved.status == "ok" and curved.reason is None and "reason" not in curved.to_json()


@given(
    x0=hst.floats(-0.7, 0.7),
    y0=hst.floats(-0.7, 0.7),
    angle=hst.floats(0, 6.28),
    T=hst.floats(0.3, 3),
    followers=hst.integers(3, 15),
    side=hst.sampled_from(["left", "right"]),
)
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_a_run_on_a_declared_domain_stays_in_it_or_fails_naming_agent_and_time(
    shapes, x0, y0, angle, T, followers, side
):
    """Every run on a cap declared on [-0.8, 0.8]²: no agent outside the box, or one SimulationError line."""
    from geoswarm.codegen.errors import SimulationError
    from geoswarm.runtime.swarm import SwarmConfig, run_swarm

    lib = _cap_lib(shapes)
    head = (x0, y0, float(np.cos(angle)), float(np.sin(angle)))
    cfg = SwarmConfig(head=head, followers=followers, d=0.1, ts=0.1, T=max(T, 0.1), side=side)
    try:
        result = run_swarm(lib, cfg)
    except SimulationError as exc:
        text = str(exc)
        assert "\n" not in text and "t = " in text and "agent " in text, text
        return
    x = result.arrays["x"]
    assert np.all(np.abs(x) <= 0.8) and np.all(np.isfinite(result.arrays["K"]))
    assert result.status in ("ok", "no_estimate")


_LIBS: dict = {}  # the cap's library, loaded once for every example


def _cap_lib(root):
    from geoswarm.runtime import open_folder
    from geoswarm.runtime.backends import load

    if root not in _LIBS:
        _LIBS[root] = load(open_folder(root / "cap"))
    return _LIBS[root]


def test_no_estimate_reasons_name_the_estimator_and_the_cause():
    from geoswarm.runtime.swarm.estimators import EstimatorStats, applicable, no_estimate_reason

    def stats(kept, lost=0):
        return EstimatorStats(None, None, None, None, None, kept, lost)

    J, K = np.ones((4, 8)), np.ones((4, 8))
    kappa = {"metric": np.full((4, 8), 1.0), "jacobi": np.full((4, 8), 1.0)}
    assert no_estimate_reason({"metric": stats(3), "jacobi": stats(3)}, kappa, K, J, ["metric", "jacobi"]) is None
    lost = no_estimate_reason({"metric": stats(0, 5), "jacobi": stats(3)}, kappa, K, J, ["metric", "jacobi"])
    assert lost == "no point kept by metric (every point lies past a conjugate point)"
    small = no_estimate_reason({"metric": stats(0)}, kappa, K, 0.01 * J, ["metric"])
    assert small == "no point kept by metric (|J| < 0.1 everywhere)"
    flat = no_estimate_reason({"metric": stats(0)}, {"metric": np.full((4, 8), 3e-13)}, 0 * K, J, ["metric"])
    assert flat.startswith("K = 0 at every point") and flat.endswith("is 3e-13 (metric)")
    assert not applicable("metric4", 5) and applicable("metric4", 6) and not applicable("metric_lsq", 9)


@pytest.mark.parametrize("noise", [0.0, 1e-3])
def test_the_outputs_are_byte_identical_whatever_the_thread_count(golden_copy, tmp_path, monkeypatch, noise):
    """Blocks of communication times stepped on 1, 2 or 3 threads (more blocks than threads, a last short
    block) write the same agents.npz bytes and the same summary, timings aside; the npz is plain by default."""
    import importlib
    import zipfile

    from geoswarm.runtime.swarm import SwarmConfig, simulate

    sim_module = importlib.import_module("geoswarm.runtime.swarm.simulate")
    monkeypatch.setattr(sim_module, "BLOCK_AGENT_STEPS", 1)  # 32 times a block: 101 times are 4 blocks
    d = golden_copy("sincos")
    cfg = SwarmConfig(
        head=(0.0, 0.0, 0.98, 0.17), followers=12, d=0.1, ts=0.1, T=10.0, noise_pos=noise, noise_seed=3, params=[2.0]
    )
    runs = {}
    for threads in (1, 2, 3):
        out = tmp_path / f"t{threads}"
        simulate(d, cfg, out, plot=False, threads=threads)
        summary = json.loads((out / "summary.json").read_text())
        for k in ("wall_s", "sim_s"):
            summary.pop(k, None)
        runs[threads] = ((out / "agents.npz").read_bytes(), summary)
        with zipfile.ZipFile(out / "agents.npz") as z:
            assert all(info.compress_type == zipfile.ZIP_STORED for info in z.infolist())
    assert runs[1][1]["status"] == "ok"
    assert runs[1] == runs[2] == runs[3]


def test_the_thread_count_is_the_usable_cores_unless_geoswarm_threads_says(monkeypatch):
    from geoswarm.codegen.errors import InputError
    from geoswarm.runtime.swarm.simulate import usable_cores

    monkeypatch.delenv("GEOSWARM_THREADS", raising=False)
    assert usable_cores() >= 1
    monkeypatch.setenv("GEOSWARM_THREADS", "3")
    assert usable_cores() == 3
    monkeypatch.setenv("GEOSWARM_THREADS", "two")
    with pytest.raises(InputError, match="GEOSWARM_THREADS"):
        usable_cores()


def test_row_files_write_the_npz_numpy_writes(tmp_path):
    """A run's outputs on disk (swarm/rowfiles.py): read and written by rows, and agents.npz from them is
    np.savez's, member by member and byte for byte (the zip's timestamps aside), plain and compressed."""
    import zipfile

    from geoswarm.runtime.swarm.rowfiles import RowStore, kept, set_where, write_npz

    rng = np.random.default_rng(1)
    a, x = rng.standard_normal((7, 5)), rng.standard_normal((7, 5, 2))
    store = RowStore(tmp_path / ".rows")
    f = store.array("a", a.shape)
    f[0:4], f[4:7] = a[:4], a[4:]
    np.testing.assert_array_equal(f[0:7], a)
    keep = a > 0
    np.testing.assert_array_equal(kept(f, keep, 2), a[keep])
    set_where(f, ~keep, np.nan)
    b = np.where(keep, a, np.nan)
    np.testing.assert_array_equal(f[:], b)
    for compress in (False, True):
        write_npz(tmp_path / "rows.npz", {"x": x, "a": f, "t": np.arange(3.0)}, compress)
        (np.savez_compressed if compress else np.savez)(tmp_path / "ref.npz", x=x, a=b, t=np.arange(3.0))
        with zipfile.ZipFile(tmp_path / "rows.npz") as got, zipfile.ZipFile(tmp_path / "ref.npz") as want:
            assert [i.filename for i in got.infolist()] == [i.filename for i in want.infolist()]
            assert all(got.read(n) == want.read(n) for n in want.namelist())
            assert [i.compress_type for i in got.infolist()] == [i.compress_type for i in want.infolist()]
    store.close()
    assert not (tmp_path / ".rows").exists()


@pytest.mark.parametrize(
    ("flags", "shape"),
    [(["--followers", "3", "--T", "10"], (101, 4)), (["--followers", "100", "--T", "0.4"], (5, 101))],
)
def test_a_lattice_narrower_than_the_lattice_jets_window_gets_the_pca_jet(golden_copy, tmp_path, flags, shape):
    """Fewer than 6 followers, or under 7 communication times: the jet is the PCA jet on the run's measured
    points (sensed.narrow_jet): K and E finite wherever the run keeps a point, E covering most of them."""
    d = golden_copy("sincos")
    out = tmp_path / "run"
    args = [str(d), HEAD, *flags, "--d", "0.1", "--ts", "0.1", "--noise-pos", "1e-4", "--no-plot", "--out", str(out)]
    summary = cli_json("simulate", *args, "--json")
    jet = summary["estimators"]["jet"]
    assert summary["status"] == "ok" and jet["n_kept"] > 0 and jet["calibration"] >= 0.8
    z = np.load(out / "agents.npz")
    assert z["kappa_jet"].shape == shape and np.isfinite(z["E_jet"][np.isfinite(z["kappa_jet"])]).all()


def test_a_lattice_too_narrow_for_any_jet_is_no_estimate_with_the_reason(golden_copy, tmp_path):
    """Two communication times: no jet determines the curvature across them, and the run says so."""
    d = golden_copy("sincos")
    args = [str(d), HEAD, "--followers", "20", "--d", "0.1", "--ts", "0.1", "--T", "0.1", "--no-plot"]
    summary = cli_json("simulate", *args, "--out", str(tmp_path / "run"), "--json")
    assert summary["status"] == "no_estimate"
    assert "jet (the lattice of 21 agents x 2 communication times has fewer than 3 points" in summary["reason"]
