"""The self-test references: mpmath from the metric's derivatives, against SymPy's 30-digit evalf."""

import pytest
import sympy as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from geoswarm.codegen import Metric, Potential, derive
from geoswarm.codegen.references import curvature_at, selftest_cases


def _evalf(expr, geom, point, params):
    subs = dict(zip(geom.coords, map(sp.Float, point), strict=True))
    subs.update(zip(geom.params, map(sp.Float, params), strict=True))
    return float(sp.sympify(expr).evalf(30, subs=subs))


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(
        st.sampled_from(["sin(x)*cos(y)", "x**2*y/3", "exp(x/3)", "cos(x+y)", "x*y", "y**3/5"]), min_size=1, max_size=3
    ),
    st.floats(-1.5, 1.5),
    st.floats(-1.5, 1.5),
)
def test_graph_references_match_evalf_of_the_derivation(terms, x, y):
    pot = Potential.parse(" + ".join(terms), ["x", "y"], name="r")
    geom = derive(pot)
    got = curvature_at(geom, [x, y], [])
    for name, expr in (("scalar_curvature", geom.scalar_curvature), ("gaussian_curvature", geom.gaussian_curvature)):
        want = _evalf(expr, geom, [x, y], [])
        assert got[name] == pytest.approx(want, rel=1e-13, abs=1e-15)


def test_metric_references_match_the_closed_curvature_of_a_sphere_and_of_schwarzschild():
    """Round sphere of radius r: K = 1/r², S = 2/r². Schwarzschild is Ricci-flat: S = 0."""
    th, ph, r = sp.symbols("theta phi r", positive=True)
    sphere = Metric(
        sp.diag(r**2, r**2 * sp.sin(th) ** 2),
        [th, ph],
        params={r: None},
        name="sph",
        domain={"theta": (0.5, 2.5), "phi": (0, 6)},
    )
    vals = curvature_at(derive(sphere), [1.1, 0.3], [2.0])
    assert vals["gaussian_curvature"] == pytest.approx(0.25, rel=1e-25)
    assert vals["scalar_curvature"] == pytest.approx(0.5, rel=1e-25)
    t, rr, m = sp.symbols("t r m", real=True)
    f = 1 - 2 * m / rr
    schw = Metric(
        sp.diag(-f, 1 / f, rr**2, rr**2 * sp.sin(th) ** 2),
        [t, rr, th, ph],
        params={m: None},
        name="schw",
        signature="lorentzian",
        domain={"t": (0, 1), "r": (3, 10), "theta": (0.5, 2.5), "phi": (0, 6)},
    )
    assert abs(curvature_at(derive(schw), [0.2, 4.0, 1.0, 0.5], [1.0])["scalar_curvature"]) < 1e-25


def test_cases_sit_in_the_domain_and_skip_points_where_the_source_is_not_real():
    hemi = Potential.parse(
        "sqrt(1 - x**2 - y**2)", ["x", "y"], name="hemi", domain={"x": (-0.9, 0.9), "y": (-0.9, 0.9)}
    )
    cases = selftest_cases(derive(hemi), [])
    for c in cases:
        x, y = map(float, c.x)
        assert x * x + y * y < 1


def test_length_scale_follows_the_frequency_of_f():
    from geoswarm.codegen.references import length_scale

    slow = Potential.parse("sin(x)*cos(y)", ["x", "y"], name="s")
    fast = Potential.parse("sin(20*x)*cos(20*y)", ["x", "y"], name="f")
    assert length_scale(slow, [], ()) == 1.0  # clipped: rms|∇F| / rms|Hess F| = 1 exactly on average
    assert length_scale(fast, [], ()) == pytest.approx(1 / 200, rel=0.15)  # 1 / rms|Hess F|: its crests' radius
    assert length_scale(Potential.parse("x + y", ["x", "y"], name="pl"), [], ()) == 1.0  # Hess F = 0
    steep = Potential.parse("-1.5*sin(20*x + 0.5)", ["x", "y"], name="st")  # crests of radius 1/600
    assert length_scale(steep, [], ()) == pytest.approx(2 * 2**0.5 / 600, rel=0.15)  # rms over four entries


def test_the_drift_step_resolves_the_source_and_the_sizes_bound_the_references():
    """sin(20x)cos(20y) with the old fixed step 0.02 crossed a wavelength in a few steps and diverged; the
    step now is 1/40 of the time to cross the length scale, at the chart speed the start velocity can reach."""
    from geoswarm.codegen.references import STEP_FRACTION

    for text, ell in (("sin(3*x)*cos(2*y)", 0.4), ("sin(20*x)*cos(20*y)", 0.05)):
        cases = selftest_cases(derive(Potential.parse(text, ["x", "y"], name="c")), [])
        assert len(cases) == 4
        for c in cases:
            h, size, ref = float(c.h), float(c.size), float(c.ref)
            assert 0 < h <= STEP_FRACTION * ell * 1.2 and size >= abs(ref) > 0


def test_no_case_where_f_is_not_real_even_when_g_is():
    """At (0.84, 1.36) sqrt(1 − x² − y²) is imaginary but g = I + ∇F ∇Fᵀ is real: the C says outside there,
    so the self-test has no reference at that point."""
    cases = selftest_cases(derive(Potential.parse("sqrt(1 - x**2 - y**2)", ["x", "y"], name="hemi")), [])
    assert cases and all(sum(float(v) ** 2 for v in c.x) < 1 for c in cases)
