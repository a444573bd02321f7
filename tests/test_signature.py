"""A metric's declared signature and the sampled check that g has it on its domain (codegen/signature.py)."""

import numpy as np
import pytest
import sympy as sp

from geoswarm.codegen import InputError, Metric
from geoswarm.codegen.signature import declared, inertia


def test_inertia_counts_signs_relative_to_the_largest_eigenvalue():
    assert inertia(np.diag([2.0, 1.0, -3.0])) == (2, 1, 0)
    assert inertia(np.array([[0.0, 1.0], [1.0, 0.0]])) == (1, 1, 0)
    assert inertia(np.diag([1.0, 1e-14])) == (1, 0, 1)


def test_declarations_are_normalised_or_refused():
    assert declared(None, 3) == (3, 0) and declared("riemannian", 4) == (4, 0)
    assert declared("lorentzian", 4) == "lorentzian" and declared((3, 1), 4) == (3, 1)
    for bad in ((3, 0), (2, -1), "euclidean", (True, 3), 4):
        with pytest.raises(InputError, match="signature must be"):
            declared(bad, 4)


def test_metrics_are_checked_against_their_signature():
    x, y = sp.symbols("x y", real=True)
    with pytest.raises(InputError, match=r"signature \(1, 1\) at .* declared \(2, 0\)"):
        Metric(sp.Matrix([[1, 0], [0, -1]]), [x, y])
    with pytest.raises(InputError, match="singular"):
        Metric(sp.Matrix([[1, 1], [1, 1]]), [x, y])
    assert Metric(sp.Matrix([[1, 0], [0, -1]]), [x, y], signature=(1, 1)).signature == (1, 1)
    assert Metric(sp.Matrix([[0, 1], [1, 0]]), [x, y], signature="lorentzian").signature == (1, 1)
    with pytest.raises(InputError, match="signature must be"):
        Metric(sp.eye(2), [x, y], signature=(3, 0))


def test_schwarzschild_declares_lorentzian():
    t, r, th, ph, m = sp.symbols("t r theta phi m", real=True)
    f = 1 - 2 * m / r
    g = sp.diag(-f, 1 / f, r**2, r**2 * sp.sin(th) ** 2)
    dom = {"t": (0, 1), "r": (3, 10), "theta": (0.5, 2.5), "phi": (0, 6)}
    with pytest.raises(InputError, match="declared"):
        Metric(g, [t, r, th, ph], {m: None}, domain=dom, defaults={"m": 1})
    s = Metric(g, [t, r, th, ph], {m: None}, domain=dom, defaults={"m": 1}, signature="lorentzian")
    assert s.signature == (3, 1) and not s.riemannian
