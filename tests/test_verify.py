"""`geoswarm verify`: passes on good code, FAILS (naming the row) on broken code."""

import json
import re
import shutil
import subprocess
import sys

import pytest
from conftest import GOLDEN

from geoswarm.codegen import Metric
from geoswarm.codegen.errors import ManifestError
from geoswarm.codegen.folder import write_generated
from geoswarm.runtime.check import verify

ROW_KEYS = {"name", "quantity", "max_abs", "max_rel", "tol", "pass"}
NAMES = {
    "c_double_vs_casadi",
    "c_float_vs_casadi",
    "casadi_vs_sympy",
    "fd_vs_generated",
    "closed_form_gaussian",
    "gauss_equation",
    "gauss_bonnet",
    "steppers_vs_solve_ivp",
    "speed_conservation",
}


def cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "geoswarm.runtime.cli", "verify", *args], capture_output=True, text=True
    )


@pytest.mark.parametrize("name", GOLDEN)
def test_verify_passes_on_generated(name, golden_copy):
    r = verify(golden_copy(name), points=300, seed=1)
    assert r["pass"], [c for c in r["checks"] if c["pass"] is False]
    assert {c["name"] for c in r["checks"]} == NAMES
    for c in r["checks"]:
        assert set(c) >= ROW_KEYS
    fd = [c for c in r["checks"] if c["name"] == "fd_vs_generated"]
    assert {c["quantity"] for c in fd} >= {"metric", "christoffel", "riemann", "scalar_curvature"}


def test_verify_passes_on_sphere_metric_and_skips_closed_forms(tmp_path):
    import sympy as sp

    th, ph = sp.symbols("theta phi", real=True)
    m = Metric(
        sp.Matrix([[4, 0], [0, 4 * sp.sin(th) ** 2]]),
        [th, ph],
        name="sphere",
        domain={"theta": (0.4, 2.7), "phi": (-3, 3)},
    )
    write_generated(m, tmp_path / "sphere")
    r = verify(tmp_path / "sphere", points=200)
    assert r["pass"]
    skipped = {c["name"]: c for c in r["checks"] if c["pass"] is None}
    assert set(skipped) == {"closed_form_gaussian", "gauss_equation"}
    assert all(c["skipped"] for c in skipped.values())
    gb = next(c for c in r["checks"] if c["name"] == "gauss_bonnet")
    assert gb["pass"] is True


def test_verify_fails_on_a_changed_coefficient(golden_copy):
    d = golden_copy("elliptic")
    src = d / "elliptic.c"
    text = src.read_text()
    start = text.index("int elliptic_gaussian_curvature(")
    body = text[start:]
    new_body = re.sub(r"= 4/", "= 4.0001/", body, count=1)
    assert new_body != body
    src.write_text(text[:start] + new_body)
    refused = cli(str(d), "--points", "100")
    assert refused.returncode == 2 and "was modified after it was generated (elliptic.c" in refused.stderr
    proc = cli(str(d), "--points", "100", "--json", "--allow-modified")
    assert proc.returncode == 1
    r = json.loads(proc.stdout)
    failed = {(c["name"], c["quantity"]) for c in r["checks"] if c["pass"] is False}
    assert ("c_double_vs_casadi", "gaussian_curvature") in failed
    assert ("closed_form_gaussian", "gaussian_curvature") in failed
    human = cli(str(d), "--points", "100", "--allow-modified")
    assert (
        human.returncode == 1 and "FAILED: " in human.stdout and "c_double_vs_casadi/gaussian_curvature" in human.stdout
    )


def test_verify_fails_on_a_swapped_casadi_file(golden_copy):
    d = golden_copy("sincos")
    other = golden_copy("hyperbolic")
    shutil.copy(other / "casadi" / "christoffel.casadi", d / "casadi" / "christoffel.casadi")
    with pytest.raises(ManifestError, match=r"casadi/christoffel\.casadi"):
        verify(d, points=100)
    r = verify(d, points=100, allow_modified=True)  # looked at on purpose: the checks themselves catch it
    assert r["pass"] is False
    failed = {(c["name"], c["quantity"]) for c in r["checks"] if c["pass"] is False}
    assert ("c_double_vs_casadi", "christoffel") in failed and ("casadi_vs_sympy", "christoffel") in failed


def test_verify_param_values_and_errors(tmp_path):
    out = tmp_path / "nodefault"
    write_generated(
        __import__("geoswarm.codegen", fromlist=["Potential"]).Potential.parse(
            "(x**2-y**2)/a", ["x", "y"], {"a": None}, name="hyp"
        ),
        out,
    )
    proc = cli(str(out), "--points", "10")
    assert proc.returncode == 2 and "pass --param a=VALUE" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    proc = cli(str(out), "--points", "50", "--param", "a=5", "--json")
    assert proc.returncode == 0 and json.loads(proc.stdout)["pass"] is True
    proc = cli(str(out), "--param", "b=1")
    assert proc.returncode == 2 and "not a runtime parameter" in proc.stderr
    proc = cli(str(tmp_path))
    assert proc.returncode == 2 and "not a geoswarm output" in proc.stderr


def test_verify_is_seeded(golden_copy):
    d = golden_copy("sincos")
    a = verify(d, points=50, seed=7)["checks"]
    b = verify(d, points=50, seed=7)["checks"]
    assert [c["max_abs"] for c in a] == [c["max_abs"] for c in b]


def test_tiny_sample(golden_copy):
    assert verify(golden_copy("sincos"), points=1)["pass"]


def test_box_option(golden_copy):
    proc = cli(str(golden_copy("hyperbolic")), "--points", "50", "--box", "1", "--json")
    assert proc.returncode == 0 and json.loads(proc.stdout)["pass"]
