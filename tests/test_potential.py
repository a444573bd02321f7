import re

import pytest
import sympy as sp
from conftest import run_cli

from geoswarm.codegen import InputError, Metric, Potential

x, y, a = sp.symbols("x y a", real=True)


@pytest.mark.parametrize(
    "expr, fragment",
    [
        (sp.Abs(x) + y, "Abs is not smooth"),
        (sp.sign(x) * y, "sign is not smooth"),
        (sp.Piecewise((x, x > 0), (y, True)), "Piecewise is not smooth"),
        (sp.floor(x) + y, "floor is not smooth"),
        (sp.Heaviside(x) + y, "Heaviside is not smooth"),
        (sp.Min(x, y), "Min is not smooth"),
        (sp.Max(x, y), "Max is not smooth"),
        (sp.I * x + y, "complex numbers"),
        (x + sp.Symbol("b"), "symbol(s) b are neither coordinates nor parameters"),
        (sp.gamma(x) + y, "gamma is not supported"),
    ],
)
def test_rejects_non_smooth_and_unknown(expr, fragment):
    with pytest.raises(InputError, match=re.escape(fragment)):
        Potential(expr, [x, y], name="p")


@pytest.mark.parametrize(
    "name, fragment",
    [
        ("Sincos", "not a C identifier"),
        ("1abc", "not a C identifier"),
        ("a-b", "not a C identifier"),
        ("x" * 33, "not a C identifier"),
        ("double", "C keyword"),
        ("int", "C keyword"),
        ("", "not a C identifier"),
    ],
)
def test_rejects_bad_names(name, fragment):
    with pytest.raises(InputError, match=fragment):
        Potential(x * y, [x, y], name=name)


def test_parse_rejects_through_whitelist():
    with pytest.raises(InputError, match="potential rejected: unknown function 'Abs'"):
        Potential.parse("Abs(x)", ["x", "y"], name="p")


def test_params_baked_and_runtime():
    p = Potential.parse("(x**2+y**2)/a", ["x", "y"], {"a": 2}, name="p")
    assert p.runtime_params == ()
    assert sp.simplify(p.F - (x**2 + y**2) / 2) == 0
    q = Potential.parse("(x**2+y**2)/a", ["x", "y"], {"a": None}, name="p", defaults={"a": 2})
    assert [s.name for s in q.runtime_params] == ["a"] and q.defaults == {"a": 2}


def test_default_for_unknown_param_rejected():
    with pytest.raises(InputError, match="not a runtime parameter"):
        Potential.parse("x*y", ["x", "y"], name="p", defaults={"b": 1})


def test_domain_default_and_validation():
    p = Potential(x * y, [x, y], name="p", domain={"x": (-1, 3)})
    assert p.domain == {"x": (-1.0, 3.0), "y": (-2.0, 2.0)}
    with pytest.raises(InputError, match="empty"):
        Potential(x * y, [x, y], name="p", domain={"x": (1, 1)})
    with pytest.raises(InputError, match="unknown coordinate"):
        Potential(x * y, [x, y], name="p", domain={"z": (0, 1)})


def test_metric_must_be_symmetric_and_square():
    with pytest.raises(InputError, match="not symmetric"):
        Metric(sp.Matrix([[1, x], [0, 1]]), [x, y], name="m")
    with pytest.raises(InputError, match="must be 2x2"):
        Metric(sp.eye(3), [x, y], name="m")
    with pytest.raises(InputError, match="Abs is not smooth"):
        Metric(sp.Matrix([[1, 0], [0, sp.Abs(x) + 1]]), [x, y], name="m")


def test_reserved_coordinate_names():
    with pytest.raises(InputError, match="must not start with '_'"):
        Potential.parse("_v0 * y", ["_v0", "y"], name="p")
    with pytest.raises(InputError, match="keyword, function or constant"):
        Potential.parse("x", ["x", "sin"], name="p")


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("(x**200)**200", "exponent 40000"),
        ("acos(2)*x + y", "acos(2) is not real"),
        ("(-8)**(1/3)*x*y", "is not real"),
        ("exp(1000)*x + y", "exp(1000) is not a finite number"),
        ("exp(100)*x + y", "beyond the float range"),
        ("log(-1)*x + y", "complex numbers are not supported"),
    ],
)
def test_values_later_stages_cannot_hold_are_refused(text, fragment):
    with pytest.raises(InputError, match=re.escape(fragment)):
        Potential.parse(text, ["x", "y"])


@pytest.mark.parametrize("name", ["math", "stdio", "stdlib", "string", "assert", "time"])
def test_names_that_shadow_a_c_header_are_refused(name):
    with pytest.raises(InputError, match="shadow the C standard header"):
        Potential.parse("x*y", ["x", "y"], name=name)


def test_a_string_is_not_an_expression():
    with pytest.raises(InputError, match="must be a SymPy expression, got str"):
        Potential("x**2+y**2", ["x", "y"])


@pytest.mark.parametrize(
    "text, params, defaults, fragment",
    [
        ("log(-1 - x**2) + y", {}, {}, "not finite and real anywhere on its domain: at none of the 36 probe points"),
        ("sqrt(-2 - sin(x)) * y", {}, {}, "give a --domain where it is"),
        ("x/a", {"a": None}, {"a": 0}, "anywhere on its domain with a = 0: "),
        ("log(a - 1 - x**2) + y", {"a": None}, {}, "with a = 1: "),  # no default: the self-test's value 1
    ],
)
def test_a_potential_defined_nowhere_on_its_domain_is_refused(text, params, defaults, fragment):
    with pytest.raises(InputError, match=re.escape(fragment)):
        Potential.parse(text, ["x", "y"], params, defaults=defaults)


def test_a_potential_real_on_part_of_its_domain_or_for_its_default_is_accepted():
    Potential.parse("sqrt(1 - x**2 - y**2)", ["x", "y"])  # the unit disc of [-2, 2]²: verify refuses the box
    Potential.parse("x/a", ["x", "y"], {"a": None}, defaults={"a": 2})
    Potential.parse("log(a - 1 - x**2) + y", ["x", "y"], {"a": None}, defaults={"a": 3})


@pytest.mark.slow  # a CLI process each (~3 s)
@pytest.mark.parametrize(
    "args, fragment",
    [
        (["log(-1-x**2)+y"], "potential is not finite and real anywhere on its domain"),
        (["x/a+y", "--param", "a", "--default", "a=0"], "with a = 0: "),
    ],
)
def test_generate_refuses_a_potential_defined_nowhere_in_one_line(tmp_path, args, fragment):
    proc = run_cli("generate", *args, "--coords", "x,y", "--name", "nowhere", "--out", tmp_path / "nowhere")
    assert proc.returncode == 2 and fragment in proc.stderr and "--d" in proc.stderr, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and not (tmp_path / "nowhere").exists()


def test_a_baked_value_that_leaves_f_undefined_is_named():
    with pytest.raises(InputError, match=r"with a = 0: .*\(--param, --default\)"):
        Potential.parse("x/a + y", ["x", "y"], {"a": 0})
