"""The symbolic derivation against closed forms and identities that share no code with it."""

import casadi as ca
import numpy as np
import pytest
import sympy as sp
from conftest import rel_err
from hypothesis import given, settings
from hypothesis import strategies as st

from geoswarm.codegen import Metric, Potential, derive
from geoswarm.codegen.casadi_emit import build_functions, to_sx

x, y, z, a = sp.symbols("x y z a", real=True)
PAPER = ["(x**2+y**2)/a", "(x**2-y**2)/a", "sin(x/a)+cos(y/a)"]


def numeric(expr_or_array, args, pts):
    """Evaluate SymPy expressions at points through the tree-walking SX translation (fast on large trees)."""
    exprs = (
        [expr_or_array]
        if isinstance(expr_or_array, sp.Basic) and not isinstance(expr_or_array, sp.NDimArray)
        else list(sp.flatten(expr_or_array))
    )
    sym = ca.SX.sym("a", len(args))
    f = ca.Function("f", [sym], [ca.vertcat(*to_sx(exprs, {s: sym[i] for i, s in enumerate(args)}))])
    out = np.array([np.array(f(list(map(float, p)))).ravel() for p in pts])
    return out[:, 0] if len(exprs) == 1 else out


def paper_potential(text, baked):
    return Potential.parse(text, ["x", "y"], {"a": 2 if baked else None}, name="p")


def sample(rng, n, count=20, params=(2.0,)):
    return [tuple(rng.uniform(-2, 2, n)) + tuple(params) for _ in range(count)]


@pytest.mark.parametrize("text", PAPER)
@pytest.mark.parametrize("baked", [False, True])
def test_closed_forms_on_paper_potentials(text, baked, rng):
    pot = paper_potential(text, baked)
    geo = derive(pot)
    F, c = pot.F, pot.coords
    Fi = [sp.diff(F, v) for v in c]
    H = sp.hessian(F, c)
    W2 = 1 + sum(f**2 for f in Fi)
    args = (*c, *geo.params)
    pts = sample(rng, 2, params=() if baked else (2.0,))
    gamma_closed = [[[Fi[i] * H[j, k] / W2 for k in range(2)] for j in range(2)] for i in range(2)]
    assert rel_err(numeric(geo.christoffel, args, pts), numeric(gamma_closed, args, pts)) < 1e-13
    K_closed = H.det() / W2**2
    K = numeric(geo.gaussian_curvature, args, pts)
    assert rel_err(K, numeric(K_closed, args, pts)) < 1e-13
    assert rel_err(numeric(geo.scalar_curvature, args, pts), 2 * K) < 1e-12
    # The general path (metric only: Γ from ∂g, R from ∂Γ) must reproduce the closed forms.
    gen = derive(pot, method="general")
    assert gen.method == "general"
    assert rel_err(numeric(gen.riemann, args, pts), numeric(geo.riemann, args, pts)) < 1e-11
    assert rel_err(numeric(gen.gaussian_curvature, args, pts), K) < 1e-11


def test_signs_of_gaussian_curvature():
    for text, sign in [("(x**2+y**2)/a", 1), ("(x**2-y**2)/a", -1)]:
        K = derive(paper_potential(text, True)).gaussian_curvature
        assert sign * float(K.subs({x: 0.3, y: -0.7})) > 0


@pytest.mark.slow
def test_gauss_equation_n3(rng):
    pot = Potential.parse("sin(x)*cos(y) + z**2/4 + x*y*z/5", ["x", "y", "z"], name="w")
    geo = derive(pot, method="general")  # R from Christoffel derivatives, not from Gauss
    c = pot.coords
    Fi = [sp.diff(pot.F, v) for v in c]
    W = sp.sqrt(1 + sum(f**2 for f in Fi))
    h = sp.hessian(pot.F, c) / W
    gauss = [
        [[[h[i, k] * h[j, l] - h[i, l] * h[j, k] for l in range(3)] for k in range(3)] for j in range(3)]
        for i in range(3)
    ]
    pts = sample(rng, 3, count=10, params=())
    assert rel_err(numeric(geo.riemann_lower, c, pts), numeric(gauss, c, pts)) < 1e-11
    closed = derive(pot)
    assert rel_err(numeric(closed.riemann, c, pts), numeric(geo.riemann, c, pts)) < 1e-11


@pytest.mark.parametrize("text, coords", [("sin(x/a)+cos(y/a)", "x,y"), ("sin(x)*cos(y) + z**2/4 + x*y*z/5", "x,y,z")])
def test_riemann_symmetries_and_bianchi(text, coords, rng):
    pot = Potential.parse(text, coords.split(","), {"a": 2} if "a" in text else None, name="p")
    geo = derive(pot)
    n = pot.dim
    R = numeric(geo.riemann_lower, pot.coords, sample(rng, n, count=8, params=())).reshape(-1, n, n, n, n)
    assert np.allclose(R, -R.transpose(0, 2, 1, 3, 4), atol=1e-14)
    assert np.allclose(R, -R.transpose(0, 1, 2, 4, 3), atol=1e-14)
    assert np.allclose(R, R.transpose(0, 3, 4, 1, 2), atol=1e-14)
    bianchi = R + R.transpose(0, 1, 3, 4, 2) + R.transpose(0, 1, 4, 2, 3)  # R_abcd + R_acdb + R_adbc
    assert np.max(np.abs(bianchi)) < 1e-13 * max(1.0, np.max(np.abs(R)))


@pytest.mark.parametrize(
    "text, coords",
    [("sin(x/a)+cos(y/a)", "x,y"), ("(x**2-y**2)/a", "x,y"), ("sin(x)*cos(y) + z**2/4 + x*y*z/5", "x,y,z")],
)
def test_jacobi_rhs_is_variational_equation(text, coords, rng):
    pot = Potential.parse(text, coords.split(","), {"a": None} if "a" in text else None, name="p")
    funcs = build_functions(derive(pot))
    n = pot.dim
    s = ca.SX.sym("s", 2 * n)
    ds = ca.SX.sym("ds", 2 * n)
    p = ca.SX.sym("p", len(pot.runtime_params))
    jt = ca.Function("jt", [s, ds, p], [ca.jtimes(funcs["geodesic_rhs"](s, p), s, ds)])
    for _ in range(10):
        st_ = rng.uniform(-1.5, 1.5, 4 * n)
        pv = [2.0] * len(pot.runtime_params)
        J = np.array(funcs["jacobi_rhs"](st_, pv)).ravel()
        want = np.array(jt(st_[: 2 * n], st_[2 * n :], pv)).ravel()
        assert np.allclose(J[2 * n :], want, rtol=1e-12, atol=1e-12)
        assert np.allclose(J[: 2 * n], np.array(funcs["geodesic_rhs"](st_[: 2 * n], pv)).ravel(), atol=0)


def test_sphere_metric_gives_inverse_radius_squared(rng):
    th, ph, r = sp.symbols("theta phi r", positive=True)
    g = sp.Matrix([[r**2, 0], [0, r**2 * sp.sin(th) ** 2]])
    geo = derive(Metric(g, [th, ph], {r: None}, name="sphere", domain={"theta": (0.3, 2.8), "phi": (-3, 3)}))
    pts = [(rng.uniform(0.3, 2.8), rng.uniform(-3, 3), rv) for rv in (0.5, 1.0, 3.0) for _ in range(5)]
    K = numeric(geo.gaussian_curvature, (th, ph, r), pts)
    assert rel_err(K, [1 / p[2] ** 2 for p in pts]) < 1e-13
    assert rel_err(numeric(geo.scalar_curvature, (th, ph, r), pts), 2 * K) < 1e-13


def test_sectional_curvature_equals_gaussian_in_2d(rng):
    geo = derive(paper_potential("sin(x/a)+cos(y/a)", True))
    u, v = sp.symbols("u0 u1", real=True), sp.symbols("v0 v1", real=True)
    kappa = geo.sectional_curvature(u, v)
    args = (x, y, *u, *v)
    pts = [tuple(rng.uniform(-2, 2, 6)) for _ in range(10)]
    assert rel_err(numeric(kappa, args, pts), numeric(geo.gaussian_curvature, args, pts)) < 1e-11


def _random_potential(draw):
    terms = draw(
        st.lists(
            st.tuples(
                st.integers(-3, 3), st.integers(0, 3), st.integers(0, 3), st.sampled_from(["poly", "sin", "cos"])
            ),
            min_size=1,
            max_size=3,
        )
    )
    expr = sp.Integer(0)
    for coeff, i, j, kind in terms:
        mono = x**i * y**j
        expr += sp.Rational(coeff, 4) * (mono if kind == "poly" else getattr(sp, kind)(x * (i + 1) / 3 + y * j / 2))
    return expr


@pytest.mark.slow
@settings(max_examples=10, deadline=None, derandomize=True)
@given(st.data())
def test_closed_and_general_agree_on_random_potentials(data):
    expr = _random_potential(data.draw)
    pot = Potential(expr, [x, y], name="r")
    closed, general = derive(pot), derive(pot, method="general")
    pts = [(0.3, -0.4), (1.1, 0.7), (-0.9, 1.3)]
    for name in ("christoffel", "riemann", "gaussian_curvature"):
        a_, b_ = numeric(getattr(closed, name), (x, y), pts), numeric(getattr(general, name), (x, y), pts)
        assert np.allclose(a_, b_, rtol=1e-9, atol=1e-9 * max(1.0, np.max(np.abs(b_)))), name
    Fi = [sp.diff(pot.F, v) for v in (x, y)]
    H = sp.hessian(pot.F, (x, y))
    Kc = numeric(H.det() / (1 + Fi[0] ** 2 + Fi[1] ** 2) ** 2, (x, y), pts)
    assert np.allclose(numeric(closed.gaussian_curvature, (x, y), pts), Kc, rtol=1e-12, atol=1e-13)


def _spacetime(g, coords, params, domain, defaults):
    from geoswarm.codegen import Metric

    return derive(Metric(g, coords, params, name="st", domain=domain, defaults=defaults, signature="lorentzian"))


def _at(expr, values):
    return float(expr.xreplace(values).evalf(30))


def test_pseudo_riemannian_metrics_match_their_closed_forms():
    """de Sitter and anti-de Sitter (static patches) have R = ±12/L²; Reissner–Nordström has R = 0 but Ricci ≠ 0."""
    t, r, th, ph, L, M, Q = sp.symbols("t r theta phi L M Q", real=True)
    ang = {"theta": (0.5, 2.5), "phi": (0, 6), "t": (0, 1)}
    pt = {t: sp.Rational(1, 3), th: sp.Rational(6, 5), ph: sp.Rational(1, 2)}
    for sign, rdom in ((1, (0.2, 0.8)), (-1, (0.2, 3.0))):
        f = 1 - sign * r**2 / L**2
        geo = _spacetime(
            sp.diag(-f, 1 / f, r**2, r**2 * sp.sin(th) ** 2), [t, r, th, ph], {L: None}, {"r": rdom, **ang}, {"L": 1}
        )
        for rv, Lv in ((0.5, 1.0), (0.3, 2.0)):
            S = _at(geo.scalar_curvature, {**pt, r: rv, L: Lv})
            assert abs(S - sign * 12 / Lv**2) < 1e-12 * 12 / Lv**2
    f = 1 - 2 * M / r + Q**2 / r**2
    geo = _spacetime(
        sp.diag(-f, 1 / f, r**2, r**2 * sp.sin(th) ** 2),
        [t, r, th, ph],
        {M: None, Q: None},
        {"r": (3, 10), **ang},
        {"M": 1, "Q": sp.Rational(1, 2)},
    )
    vals = {**pt, r: 4, M: 1, Q: sp.Rational(1, 2)}
    assert abs(_at(geo.scalar_curvature, vals)) < 1e-14
    # R_tt of Reissner–Nordström is Q² f / r⁴ (from the electromagnetic stress), not 0
    assert abs(_at(geo.ricci[0, 0], vals) - _at(Q**2 * f / r**4, vals)) < 1e-14
