"""`geoswarm verify`: passes on good code, FAILS (naming the row) on broken code."""

import json
import re
import shutil

import pytest
from conftest import GOLDEN, cli_json, run_cli
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from geoswarm.codegen import InputError, Metric, Potential
from geoswarm.codegen.errors import ManifestError
from geoswarm.codegen.folder import write_generated
from geoswarm.runtime.check import verify

pytestmark = pytest.mark.slow  # each test here takes over a second; `make test-fast` leaves them out

ROW_KEYS = {"name", "quantity", "max_abs", "max_rel", "tol", "pass"}
NAMES = {
    "c_double_vs_casadi",
    "c_float_vs_casadi",
    "casadi_vs_sympy",
    "kernel_vs_parts",
    "fd_vs_generated",
    "closed_form_gaussian",
    "gauss_equation",
    "gauss_bonnet",
    "steppers_vs_solve_ivp",
    "speed_conservation",
}


@pytest.mark.parametrize("name", GOLDEN)
def test_verify_passes_on_generated(name, golden_copy):
    r = verify(golden_copy(name), points=300, seed=1)
    assert r.pass_, r.failed()
    assert {c.name for c in r.checks} == NAMES
    for c in r.checks:
        assert set(c.to_json()) >= ROW_KEYS
    fd = [c for c in r.checks if c.name == "fd_vs_generated"]
    assert {c.quantity for c in fd} >= {"metric", "christoffel", "riemann", "scalar_curvature"}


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
    assert r.pass_
    skipped = {c.name: c for c in r.checks if c.pass_ is None}
    assert set(skipped) == {"closed_form_gaussian", "gauss_equation"}
    assert all(c.skipped for c in skipped.values())
    gb = next(c for c in r.checks if c.name == "gauss_bonnet")
    assert gb.pass_ is True


def test_verify_fails_on_a_changed_coefficient(golden_copy):
    d = golden_copy("elliptic")
    src = d / "elliptic.c"
    text = src.read_text()
    start = text.index("static int elliptic_gaussian_curvature_eval(")
    body = text[start:]
    new_body = re.sub(r"= 4\*(t\d+);", r"= 4.0001*\1;", body, count=1)
    assert new_body != body
    src.write_text(text[:start] + new_body)
    refused = run_cli("verify", str(d), "--points", "100")
    assert refused.returncode == 2 and "was modified after it was generated (elliptic.c" in refused.stderr
    proc = run_cli("verify", str(d), "--points", "100", "--json", "--allow-modified")
    assert proc.returncode == 1
    r = json.loads(proc.stdout)
    failed = {(c["name"], c["quantity"]) for c in r["checks"] if c["pass"] is False}
    assert ("c_double_vs_casadi", "gaussian_curvature") in failed
    assert ("closed_form_gaussian", "gaussian_curvature") in failed
    human = run_cli("verify", str(d), "--points", "100", "--allow-modified")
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
    assert r.pass_ is False
    failed = {(c.name, c.quantity) for c in r.failed()}
    assert ("c_double_vs_casadi", "christoffel") in failed and ("casadi_vs_sympy", "christoffel") in failed


def test_verify_param_values_and_errors(tmp_path):
    out = tmp_path / "nodefault"
    write_generated(
        __import__("geoswarm.codegen", fromlist=["Potential"]).Potential.parse(
            "(x**2-y**2)/a", ["x", "y"], {"a": None}, name="hyp"
        ),
        out,
    )
    proc = run_cli("verify", str(out), "--points", "10")
    assert proc.returncode == 2 and "pass --param a=VALUE" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    proc = run_cli("verify", str(out), "--points", "50", "--param", "a=5", "--json")
    assert proc.returncode == 0 and json.loads(proc.stdout)["pass"] is True
    proc = run_cli("verify", str(out), "--param", "b=1")
    assert proc.returncode == 2 and "not a runtime parameter" in proc.stderr
    proc = run_cli("verify", str(tmp_path))
    assert proc.returncode == 2 and "not a geoswarm output" in proc.stderr


def test_verify_is_seeded(golden_copy):
    d = golden_copy("sincos")
    a = verify(d, points=50, seed=7).checks
    b = verify(d, points=50, seed=7).checks
    assert [c.max_abs for c in a] == [c.max_abs for c in b]


def test_tiny_sample(golden_copy):
    assert verify(golden_copy("sincos"), points=1).pass_


def test_box_option(golden_copy):
    proc = run_cli("verify", str(golden_copy("hyperbolic")), "--points", "50", "--box", "1", "--json")
    assert proc.returncode == 0 and json.loads(proc.stdout)["pass"]


def _gen(tmp_path, text, name, **kw):
    from geoswarm.codegen import Potential

    d = tmp_path / name
    write_generated(Potential.parse(text, ["x", "y"], name=name, **kw), d)
    return d


@pytest.mark.parametrize(
    "text, domain",
    [
        ("x + 2*y", None),  # a plane: every curvature is exactly 0, the references are noise around 0
        ("sin(5*x)*cos(5*y)", None),  # a short wavelength: steps follow the potential's own scale
        ("sqrt(4 - x**2 - y**2)", {"x": (-1.2, 1.2), "y": (-1.2, 1.2)}),  # steppers stay inside the domain
    ],
)
def test_no_false_failures_on_correct_code(tmp_path, text, domain):
    d = _gen(tmp_path, text, "ok", **({"domain": domain} if domain else {}))
    for seed in (1, 2):
        r = verify(d, points=300, seed=seed)
        assert r.pass_, r.failed()


def test_float_rows_follow_the_builds_own_noise_on_many_seeds(golden_copy):
    d = golden_copy("sincos")
    fails = [s for s in range(1, 6) if not verify(d, points=300, seed=s).pass_]
    assert not fails


def test_a_ricci_flat_metric_passes(tmp_path):
    import sympy as sp

    t, r, th, ph, m = sp.symbols("t r theta phi m", real=True)
    f = 1 - 2 * m / r
    d = tmp_path / "schw"
    write_generated(
        Metric(
            sp.diag(-f, 1 / f, r**2, r**2 * sp.sin(th) ** 2),
            [t, r, th, ph],
            {m: None},
            name="schw",
            domain={"t": (0, 1), "r": (3, 10), "theta": (0.5, 2.5), "phi": (0, 6)},
            defaults={"m": 1},
            signature="lorentzian",
        ),
        d,
    )
    r = verify(d, points=100)
    assert r.pass_, r.failed()
    assert any(c.name == "gauss_bonnet" and c.pass_ is None for c in r.checks)


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--box", "1e300"], "--box must be in (0, 1e+06]"),
        (["--param", "a=0"], "the metric is not defined at"),
    ],
)
def test_a_sample_where_the_source_is_undefined_is_one_line(golden_copy, args, fragment):
    proc = run_cli("verify", str(golden_copy("sincos")), "--points", "50", *args)
    assert proc.returncode == 2 and fragment in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


def test_a_domain_where_f_is_not_real_is_one_line(tmp_path):
    d = _gen(tmp_path, "sqrt(1 - x**2 - y**2)", "hemi")  # default box [-2, 2]²: mostly outside the unit disc
    proc = run_cli("verify", str(d), "--points", "50")
    assert proc.returncode == 2 and "choose a box, domain or --param" in proc.stderr, proc.stderr


_SMOOTH = [
    "sin(x/a)",
    "cos(y/a)",
    "x*y/a",
    "(x**2 - y**2)/(4*a)",
    "exp(-(x**2 + y**2)/(4*a))",
    "atan(x + y/a)",
    "log(2 + cos(x*y/a))",
    "(x/a)**3/6",
]


@settings(max_examples=4, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    st.lists(st.tuples(st.sampled_from(_SMOOTH), st.integers(1, 3)), min_size=1, max_size=3, unique_by=lambda t: t[0]),
    st.floats(0.5, 3.0),
    st.floats(-2.0, 1.0),
    st.floats(0.5, 3.0),
)
def test_random_smooth_potentials_build_and_verify(tmp_path_factory, terms, a, lo, width):
    """Random smooth potentials, parameter values and domains: the self-test and every verify check pass."""
    from geoswarm.codegen import Potential
    from geoswarm.runtime.build import build_host

    text = " + ".join(f"{k}*{t}/2" for t, k in terms)
    pot = Potential.parse(
        text,
        ["x", "y"],
        {"a": None},
        name="rs",
        defaults={"a": round(a, 3)},
        domain={"x": (lo, lo + width), "y": (-width / 2, width / 2)},
    )
    d = tmp_path_factory.mktemp("rs") / "rs"
    write_generated(pot, d)
    st = build_host(d).selftest
    assert st is not None and st.failed == 0, text
    r = verify(d, points=150, seed=3)
    assert r.pass_, (text, a, lo, width, r.failed())


@pytest.mark.parametrize("text", ["sin(3*x)*cos(2*y)", "sin(20*x)*cos(20*y)", "-1.5*sin(20*x + 0.5)"])
def test_fast_and_high_frequency_potentials_build_self_test_and_verify_clean(tmp_path, text):
    """Once refused by correct code: the speed drift of sin(3x)cos(2y) fell only 5-fold at the fixed steps
    0.02/0.01 (not yet in RK4's h⁴ regime), and sin(20x)cos(20y) crossed a wavelength in a few steps and
    diverged (10 failures: geodesic_rk4_n rc and the drift, at every case)."""
    d = tmp_path / "hf"
    cli_json("generate", text, "--coords", "x,y", "--name", "hf", "--out", d, "--json")
    for precision in ("double", "float"):
        rec = cli_json("build", d, "--precision", precision, "--json")
        assert rec["selftest"]["failed"] == 0 and rec["selftest"]["passed"] > 200, rec
    r = cli_json("verify", d, "--points", "300", "--json")
    assert r["pass"], [c for c in r["checks"] if c["pass"] is False]


def _term(kind: str, f1: str, f2: str, k1: int, k2: int, c: float, phase: float, i: int, j: int) -> str:
    if kind == "trig":
        return f"{c}*{f1}({k1}*x + {phase})" + ("" if f2 == "1" else f"*{f2}({k2}*y)")
    if kind == "poly":
        return f"{c}*x**{i}*y**{j}/8"
    return f"{c}*exp(-(x**2 + y**2)/{k1})"


_TERMS = st.builds(
    _term,
    st.sampled_from(["trig", "trig", "poly", "bump"]),
    st.sampled_from(["sin", "cos"]),
    st.sampled_from(["sin", "cos", "1"]),
    st.integers(1, 20),
    st.integers(1, 20),
    st.sampled_from([-1.5, -0.7, 0.3, 1, 2]),
    st.sampled_from([0, 0.5, 1.3]),
    st.integers(0, 3),
    st.integers(0, 3),
)
# A potential real nowhere on [-2, 2]²: the log or root of something below -1 everywhere.
_NOWHERE = st.builds(lambda t, f: f.format(t), _TERMS, st.sampled_from(["log(-2 - ({})**2)", "sqrt(-1 - ({})**2)"]))
_POTENTIALS = st.one_of(
    st.lists(_TERMS, min_size=1, max_size=3).map(" + ".join),
    st.tuples(_NOWHERE, _TERMS).map(" + ".join),
)


def _generate(text: str) -> Potential | None:
    """The potential, or None when generate refuses it: then with a one-line reason, and only when it is one
    of the potentials real nowhere (a trig/polynomial combination is always accepted)."""
    try:
        return Potential.parse(text, ["x", "y"], name="rp")
    except InputError as exc:
        # real nowhere; or, where x**0*y**0 leaves no coordinate, a complex constant
        reasons = ("not finite and real anywhere on its domain", "complex numbers are not supported")
        assert "\n" not in str(exc) and any(r in str(exc) for r in reasons), (text, str(exc))
        assert "log(-2" in text or "sqrt(-1" in text, (text, str(exc))
        return None


@settings(max_examples=200, deadline=None, derandomize=True)
@given(_POTENTIALS)
def test_random_potentials_are_generated_with_sound_self_test_inputs_or_refused(text):
    """200 random smooth potentials, frequencies up to 20: generate accepts each (and its self-test's
    references, round-off sizes and drift steps are finite and positive) or refuses it with a reason.
    Building 200 C libraries would take ~15 minutes on a shared machine: the next test builds a few."""
    from geoswarm.codegen import derive
    from geoswarm.codegen.references import selftest_cases

    pot = _generate(text)
    if pot is None:
        return
    cases = selftest_cases(derive(pot), [])
    assert cases, text
    for c in cases:
        assert float(c.h) > 0 and float(c.size) >= abs(float(c.ref)) and all(map(float, c.x)), text


@settings(max_examples=6, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(_POTENTIALS)
def test_random_potentials_build_self_test_and_verify_clean_or_are_refused(tmp_path_factory, text):
    """The same potentials end to end: generate, build (host), self-test and verify clean, or refused at
    generate. 6 examples (~6 s each: build 1.5 s, verify 3 s) keep it under a minute; the test above takes
    all 200 through generate."""
    from geoswarm.runtime.build import build_host

    pot = _generate(text)
    if pot is None:
        return
    d = tmp_path_factory.mktemp("rp") / "rp"
    write_generated(pot, d)
    st_ = build_host(d).selftest
    assert st_ is not None and st_.failed == 0, text
    r = verify(d, points=150, seed=3)
    assert r.pass_, (text, r.failed())


def test_verify_samples_away_from_a_coordinate_singularity(tmp_path):
    """S² on the default box [-2, 2]² holds the pole θ = 0: points near it (where sin²θ changes by more
    than 2× within a tenth of g's length) are redrawn, and the Gauss–Bonnet vertices keep clear of it; the
    finite differences there measured the pole (7e-5 against 1e-6) and a triangle across it had 96% error."""
    import numpy as np
    import sympy as sp

    from geoswarm.runtime.backends import CLibrary
    from geoswarm.runtime.check.singular import move_away, near_singular

    th, ph = sp.symbols("theta phi", real=True)
    write_generated(Metric(sp.diag(1, sp.sin(th) ** 2), [th, ph], name="s2"), tmp_path / "s2")
    lib = CLibrary(tmp_path / "s2", "double")
    x = np.column_stack([np.linspace(-2, 2, 41), np.zeros(41)])
    near = near_singular(lib, x, [], 0.1)
    assert near[20] and not near[0] and 3 <= near.sum() <= 9  # |θ| < ~0.3
    moved = move_away(lib, x, np.array([-2.0, -2.0]), np.array([2.0, 2.0]), [], 0)
    assert np.array_equal(moved[~near], x[~near]) and not near_singular(lib, moved, [], 0.1).any()
    r = verify(tmp_path / "s2", points=300)
    assert r.pass_, r.failed()
