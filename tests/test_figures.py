"""`geoswarm figures`: every figure of docs/cli.md as PNG and CSV, the error CSVs long-form."""

import csv
import json

import pytest
from conftest import cli_json

from geoswarm.runtime.figures import ERROR_FIELDS

pytestmark = pytest.mark.slow  # every paper figure, and a LocalCluster

NAMES = [
    "fig1_formation",
    "fig3_error_ts",
    "fig4_error_d",
    "fig5_conjugate",
    "fig6_striction",
    "fig7_dmd_velocity",
    "fig8_curvature_map",
    "fig9_noise",
]


def test_figures_cli(tmp_path):
    figs = cli_json("figures", "--out", str(tmp_path), "--json")["figures"]
    assert [f["name"] for f in figs] == NAMES
    assert json.loads((tmp_path / "figures.json").read_text())["figures"] == figs
    for f in figs:
        assert (tmp_path / f"{f['name']}.png").stat().st_size > 20_000
        assert (tmp_path / f"{f['name']}.csv").is_file()
    with open(tmp_path / "fig3_error_ts.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ERROR_FIELDS
    assert {r["potential"] for r in rows} == {"elliptic", "hyperbolic", "sincos"}
    assert {float(r["a"]) for r in rows} == {2, 4, 10, 20} and {float(r["ts"]) for r in rows} == {0.1, 0.5}
    assert {r["estimator"] for r in rows} >= {"metric", "metric4", "chart"}
    with open(tmp_path / "fig4_error_d.csv") as fh:
        assert {float(r["d"]) for r in csv.DictReader(fh)} == {0.05, 0.1, 0.2}
    with open(tmp_path / "fig5_conjugate.csv") as fh:
        roots = list(csv.DictReader(fh))
    assert len({r["geodesic"] for r in roots}) == 14
    with open(tmp_path / "fig6_striction.csv") as fh:
        s = list(csv.DictReader(fh))
    # On the striction curve chart_vector reads exactly 0 while K does not: check it on the points it kept,
    # and that it kept most of them (an all-NaN column must not pass), and that metric tracks K there.
    kept = [r for r in s if r["chart_vector"] != "nan"]
    assert len(kept) >= 0.8 * len(s)
    assert all(abs(float(r["chart_vector"])) < 1e-12 for r in kept)
    assert max(abs(float(r["K"])) for r in kept) > 1e-4
    tracked = [r for r in s if r["metric"] != "nan"]
    assert len(tracked) >= 0.8 * len(s)
    assert all(abs(float(r["metric"]) - float(r["K"])) <= 1e-2 * abs(float(r["K"])) for r in tracked)
    with open(tmp_path / "fig9_noise.csv") as fh:
        noise = list(csv.DictReader(fh))
    assert {r["model"] for r in noise} == {"off-surface", "on-surface"}
    assert {float(r["sigma"]) for r in noise} == {0.0, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2}
    jet = {float(r["sigma"]): r for r in noise if r["estimator"] == "jet" and r["model"] == "off-surface"}
    assert float(jet[1e-4]["median_pct"]) <= 0.5 and float(jet[1e-3]["median_pct"]) <= 3.0
    assert all(float(r["calibration"]) >= 0.9 for r in noise if r["calibration"])
    assert all(r["calibration"] == "" for r in noise if r["estimator"] == "metric")


def test_fig9_draws_error_against_noise(tmp_path):
    """Fig. 9 on its own from rows: one panel per noise model, the PNG written."""
    from geoswarm.runtime.figures.noise import SHOWN, SIGMAS, noise_figure

    rows = [
        {
            "model": m,
            "sigma": s,
            "estimator": n,
            "median_pct": 1.0 + 1e4 * s,
            "error_bar_pct": 2.0 + 1e4 * s if n == "jet" else None,
        }
        for m in ("off-surface", "on-surface")
        for s in SIGMAS
        for n in SHOWN
    ]
    noise_figure(rows, tmp_path / "f.png", "test")
    assert (tmp_path / "f.png").stat().st_size > 20_000


def test_the_grid_of_figs_3_and_4_gives_the_same_csv_on_two_local_workers(tmp_path):
    """Fig. 3 runs on the sweep engine: its CSV is byte for byte the same serially and on a LocalCluster of
    two processes, and each row matches a direct run_swarm of its cell."""
    import math

    from geoswarm.runtime.figures.paper import PAPER_HEAD, _golden, fig34
    from geoswarm.runtime.swarm import SwarmConfig, run_swarm

    class Quiet:
        def set_postfix_str(self, s):
            pass

        def update(self):
            pass

    libs = _golden(tmp_path / "work")
    (tmp_path / "serial").mkdir()
    (tmp_path / "local").mkdir()
    fig34(libs, tmp_path / "serial", Quiet(), "ts", workers=0)
    fig34(libs, tmp_path / "local", Quiet(), "ts", workers=2)
    serial = (tmp_path / "serial" / "fig3_error_ts.csv").read_bytes()
    assert serial == (tmp_path / "local" / "fig3_error_ts.csv").read_bytes()
    with open(tmp_path / "serial" / "fig3_error_ts.csv") as fh:
        row = next(
            r for r in csv.DictReader(fh) if r["potential"] == "hyperbolic" and r["a"] == "10" and r["ts"] == "0.5"
        )
    _folder, lib = libs["hyperbolic"]
    cfg = SwarmConfig(head=PAPER_HEAD, followers=100, d=0.1, ts=0.5, T=10.0, params=[10.0])
    direct = run_swarm(lib, cfg).estimators[row["estimator"]]
    assert math.isclose(float(row["median_pct"]), direct.median_pct, rel_tol=0, abs_tol=0)
