"""The C printer's speed-ups give exactly what SymPy gives: the memoised CSE and the memoised ``doprint``."""

import sympy as sp
import sympy.core.sorting as sorting
from sympy.printing.c import C99CodePrinter

from geoswarm.codegen import Potential, derive
from geoswarm.codegen.c_printer import RealPrinter, shared_cse


def _outputs(expr, coords):
    geom = derive(Potential.parse(expr, coords.split(","), {"a": None} if "a" in expr else {}, name="t"))
    return list(dict.fromkeys(sp.sympify(o) for s in geom.functions() if s.rhs is None for o in s.outputs))


def test_shared_cse_is_sympys_canonical_cse_and_restores_sympy():
    original = sorting._node_count
    for expr, coords in (("sin(x/a)+cos(y/a)", "x,y"), ("sin(x)*cos(y) + z**2/4 + x*y*z/5", "x,y,z")):
        exprs = _outputs(expr, coords)
        assert shared_cse(exprs) == sp.cse(exprs, symbols=sp.numbered_symbols("_t"), order="canonical")
    assert sorting._node_count is original


def test_memoised_doprint_prints_what_sympys_doprint_prints():
    x, y = sp.symbols("x y", real=True)
    names = {x: "x[0]", y: "x[1]"}
    ours = RealPrinter("t", names)
    plain = RealPrinter("t", names)
    cases = (x**2 * sp.sin(y) / 3 - sp.sqrt(x + y), sp.exp(-(x**2)) + sp.Rational(1, 10) * y**-3, sp.pi * x + sp.E)
    for e in cases:
        want = C99CodePrinter.doprint(plain, e)
        assert ours.doprint(e) == want
        assert ours.doprint(e) == want  # the memo's answer
