"""CasADi functions (as saved in generated/) against sympy.lambdify of the Geometry."""

import numpy as np
import pytest
import sympy as sp
from conftest import GENERATED, GOLDEN, np_rk4, rel_err

from geoswarm.codegen import derive, load
from geoswarm.codegen.geometry import state_symbols
from geoswarm.codegen.manifest import Manifest


def _setup(name):
    folder = GENERATED / name
    geo = derive(Manifest.read(folder).source())
    return folder, geo, [2.0] * len(geo.params)


@pytest.mark.slow
@pytest.mark.parametrize("name", GOLDEN)
def test_casadi_matches_lambdify(name, rng):
    folder, geo, pv = _setup(name)
    funcs = load(folder)
    n = geo.dim
    for spec in geo.functions():
        if spec.rhs:
            continue
        syms = [s for _, group in spec.inputs for s in group]
        f = sp.lambdify((*syms, *geo.params), list(spec.outputs), "numpy")
        got, want = [], []
        for _ in range(25):
            vals = [rng.uniform(-1.5, 1.5, len(group)) for _, group in spec.inputs]
            args = [vals[0], pv, *vals[1:]]
            got.append(np.array(funcs[spec.name](*args)).ravel())
            want.append(np.broadcast_to(np.array(f(*np.concatenate(vals), *pv), dtype=float), got[-1].shape))
        assert rel_err(got, want) < 1e-12, spec.name
        assert funcs[spec.name].sparsity_out(0).is_dense()
    assert set(funcs) == set(Manifest.read(folder).functions)
    assert funcs["christoffel"].size1_out(0) == n**3


@pytest.mark.parametrize("name", ["sincos", "wavy3"])
def test_steppers_match_numpy_rk4(name, rng):
    folder, geo, pv = _setup(name)
    funcs = load(folder)
    n = geo.dim
    v, J, Jd = (state_symbols(p, n) for p in ("v", "J", "Jd"))
    for stepper, rhs, syms in (
        ("geodesic_rk4", geo.geodesic_rhs, (*geo.coords, *v)),
        ("jacobi_rk4", geo.jacobi_rhs, (*geo.coords, *v, *J, *Jd)),
    ):
        f = sp.lambdify((syms, geo.params), list(rhs), "numpy")
        rhs_np = lambda s, f=f: np.array(f(s, pv), dtype=float)  # noqa: E731
        s0 = rng.uniform(-1, 1, len(syms))
        got, want = s0.copy(), s0.copy()
        for _ in range(20):
            got = np.array(funcs[stepper](got, pv, 0.05)).ravel()
            want = np_rk4(rhs_np, want, 0.05)
        assert rel_err(got, want) < 1e-12, stepper


def test_plain_casadi_load_without_geoswarm(tmp_path):
    """A saved function loads in a CasADi program that never imports geoswarm."""
    import subprocess
    import sys

    code = (
        "import casadi, sys; f = casadi.Function.load(sys.argv[1]); print(f.name_in(), float(f([0.3, -0.2], [2.0])[0]))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(GENERATED / "sincos" / "casadi" / "gaussian_curvature.casadi")],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "['x', 'p']" in out
    x, y, a = 0.3, -0.2, 2.0
    hxx, hyy = -np.sin(x / a) / a**2, -np.cos(y / a) / a**2
    W2 = 1 + (np.cos(x / a) / a) ** 2 + (np.sin(y / a) / a) ** 2
    assert float(out.split()[-1]) == pytest.approx(hxx * hyy / W2**2, rel=1e-12)


def test_level_by_level_translation_evaluates_every_node_kind(rng):
    x, y = sp.symbols("x y", real=True)
    exprs = [
        x + 2 * y - 3,
        x * y * sp.Rational(1, 3),
        x**2,
        x**-3,
        x**5,
        sp.sqrt(x),
        1 / sp.sqrt(x + y),
        x ** sp.Rational(1, 3),
        x**y,
        sp.sin(x) * sp.cos(y) + sp.exp(-x) + sp.log(y) + sp.atan(x * y),
        sp.pi * x + sp.E,
        sp.Integer(7),
    ]
    import casadi as ca

    from geoswarm.codegen.casadi_emit import to_sx

    sym = ca.SX.sym("s", 2)
    f = ca.Function("f", [sym], [ca.vertcat(*to_sx(exprs, {x: sym[0], y: sym[1]}))])
    g = sp.lambdify((x, y), exprs, "numpy")
    for _ in range(10):
        pt = rng.uniform(0.2, 2.0, 2)
        assert rel_err(np.array(f(pt)).ravel(), np.array(g(*pt), dtype=float)) < 1e-14
