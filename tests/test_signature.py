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


th, ph, ps = sp.symbols("theta phi psi", real=True)


@pytest.mark.parametrize(
    "domain",
    [None, {"theta": (0, np.pi), "phi": (0, 2 * np.pi)}, {"theta": (-1, 1.4), "phi": (0, 6)}],
    ids=["default box", "the chart's own box", "a box whose old grid sat on theta = 0"],
)
def test_the_round_sphere_chart_is_accepted_across_its_coordinate_singularity(domain):
    """θ = 0 (and π) is a coordinate singularity of measure zero: g = diag(1, sin²θ) is singular there only."""
    assert Metric(sp.diag(1, sp.sin(th) ** 2), [th, ph], domain=domain).signature == (2, 0)


def test_the_round_three_sphere_chart_is_accepted():
    g = sp.diag(1, sp.sin(ps) ** 2, sp.sin(ps) ** 2 * sp.sin(th) ** 2)
    assert Metric(g, [ps, th, ph]).signature == (3, 0)  # the old 3-per-axis grid of [-2, 2] hit θ = 0


def test_kerr_newman_in_boyer_lindquist_form_without_a_domain():
    """The form of einsteinpy's predefined metrics (parameters without assumptions) on the default box
    [-2, 2]⁴: θ = 0, the horizons Δ = 0 and the ring Σ = 0 are all of measure zero; g is Lorentzian
    everywhere else, inside the horizons and in the r < 0 region included."""
    t, r = sp.symbols("t r", real=True)
    a, M, Q = sp.symbols("a M Q")
    rho2 = a**2 * sp.cos(th) ** 2 + r**2
    g = sp.zeros(4)
    g[0, 0] = -(a**2 - sp.sin(th) ** 2 * a**2 + r**2 - (2 * M * r - Q**2)) / rho2
    g[1, 1] = rho2 / (r**2 - 2 * M * r + Q**2 + a**2)
    g[2, 2] = rho2
    g[3, 3] = (r**2 + a**2 + a**2 * sp.sin(th) ** 2 * (2 * M * r - Q**2) / rho2) * sp.sin(th) ** 2
    g[0, 3] = g[3, 0] = -a * sp.sin(th) ** 2 * (2 * M * r - Q**2) / rho2
    kn = Metric(
        g, [t, r, th, ph], {a: None, M: None, Q: None}, signature="lorentzian", defaults={"M": 1, "a": 0.6, "Q": 0.4}
    )
    assert kn.signature == (3, 1)


@pytest.mark.parametrize(
    "g",
    [sp.Matrix([[1, th], [th, th**2]]), sp.Matrix([[1, 0], [0, 0]]), sp.Matrix([[sp.sin(ph) ** 2, 0], [0, 0]])],
)
def test_a_metric_singular_on_an_open_part_is_refused_naming_a_point(g):
    with pytest.raises(InputError, match=r"^metric is singular at theta=.*, phi=.* and around it"):
        Metric(g, [th, ph])


def test_a_wrong_signature_still_refuses_where_a_singular_set_is_skipped():
    with pytest.raises(InputError, match=r"signature \(1, 1\) at .* declared \(2, 0\)"):
        Metric(sp.diag(1, -(sp.sin(th) ** 2)), [th, ph])
    assert Metric(sp.diag(1, -(sp.sin(th) ** 2)), [th, ph], signature="lorentzian").signature == (1, 1)


def test_a_default_that_leaves_g_undefined_is_refused_naming_it():
    a = sp.Symbol("a", real=True)
    with pytest.raises(InputError, match=r"anywhere on its domain with a = 0: .*--default"):
        Metric(sp.diag(1, th**2 / a + 1), [th, ph], {a: None}, defaults={"a": 0})
    assert Metric(sp.diag(1, th**2 / a + 1), [th, ph], {a: None}, defaults={"a": 2}).signature == (2, 0)
