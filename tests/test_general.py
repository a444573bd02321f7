"""The general path from g alone: block inverse, ∂Γ without differentiating g⁻¹, on Kerr–Newman."""

import numpy as np
import pytest
import sympy as sp

from geoswarm.codegen import Metric, derive
from geoswarm.codegen.general import block_inverse, blocks

t, r, th, ph = sp.symbols("t r theta phi", real=True)
M, a, Q = sp.symbols("M a Q", positive=True)


def kerr_newman():
    """Boyer–Lindquist, G = c = 1: Σ = r² + a² cos²θ, Δ = r² − 2Mr + a² + Q²."""
    S = r**2 + a**2 * sp.cos(th) ** 2
    D = r**2 - 2 * M * r + a**2 + Q**2
    f = (2 * M * r - Q**2) / S
    g = sp.zeros(4, 4)
    g[0, 0] = -(1 - f)
    g[0, 3] = g[3, 0] = -a * sp.sin(th) ** 2 * f
    g[1, 1], g[2, 2] = S / D, S
    g[3, 3] = (r**2 + a**2 + a**2 * sp.sin(th) ** 2 * f) * sp.sin(th) ** 2
    return g


def _at(exprs, point):
    fn = sp.lambdify((t, r, th, ph, M, a, Q), exprs, "numpy", cse=True)
    return np.array(fn(*point), dtype=float)


def test_blocks_and_the_block_inverse_of_kerr_newman():
    g = kerr_newman()
    assert blocks(g) == [[0, 3], [1], [2]]
    ginv = block_inverse(g)
    point = (0.1, 4.0, 1.1, 0.3, 1.0, 0.6, 0.4)
    assert np.allclose(_at(list(ginv * g), point), np.eye(4).ravel(), atol=1e-13)
    assert ginv[0, 1] == 0 and ginv[1, 3] == 0  # outside the blocks: exact zeros


@pytest.mark.slow
def test_kerr_is_ricci_flat_and_kerr_newman_has_zero_scalar_curvature():
    """Kerr (Q = 0) is a vacuum solution: R_bd = 0. Kerr–Newman is electrovac: its stress tensor is
    traceless, so S = 0 while R_bd ≠ 0."""
    src = Metric(
        kerr_newman(),
        [t, r, th, ph],
        params={M: None, a: None, Q: None},
        name="kn",
        signature="lorentzian",
        domain={"t": (0, 1), "r": (3, 10), "theta": (0.5, 2.5), "phi": (0, 6)},
        defaults={"M": 1, "a": 0.6, "Q": 0.4},
    )
    geom = derive(src)
    point = [0.1, 4.0, 1.1, 0.3, 1.0, 0.6]
    riemann = _at(list(sp.flatten(geom.riemann)), [*point, 0.4])
    scale = np.max(np.abs(riemann))
    assert scale > 1e-3
    assert abs(_at([geom.scalar_curvature], [*point, 0.4])[0]) < 1e-12 * scale
    assert np.max(np.abs(_at(list(geom.ricci), [*point, 0.0]))) < 1e-12 * scale
    assert np.max(np.abs(_at(list(geom.ricci), [*point, 0.4]))) > 1e-3 * scale
