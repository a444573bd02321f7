"""`geoswarm figures`: every figure of DESIGN §6.5 as PNG and CSV, the error CSVs long-form."""

import csv
import json
import subprocess
import sys

from geoswarm.runtime.figures import ERROR_FIELDS

NAMES = ["fig1_formation", "fig3_error_ts", "fig4_error_d", "fig5_conjugate", "fig6_striction", "fig7_dmd_velocity"]


def test_figures_cli(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "geoswarm.runtime.cli", "figures", "--out", str(tmp_path), "--json"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    figs = json.loads(proc.stdout)["figures"]
    assert [f["name"] for f in figs] == NAMES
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
    assert all(abs(float(r["chart_vector"])) < 1e-12 for r in s if r["chart_vector"] != "nan")
