"""The generated C: strict compilation, sanitizers, agreement with CasADi through ctypes, float purity."""

import ctypes
import re
import shutil
import subprocess

import numpy as np
import pytest
from conftest import GENERATED, GOLDEN, np_rk4, rel_err
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from geoswarm.codegen import Potential, load
from geoswarm.codegen.errors import NonFiniteError
from geoswarm.codegen.folder import write_generated
from geoswarm.codegen.manifest import Manifest
from geoswarm.runtime.backends import CLibrary

STRICT = [
    "-std=c99",
    "-O2",
    "-Wall",
    "-Wextra",
    "-Werror",
    "-pedantic",
    "-Wconversion",
    "-Wdouble-promotion",
    "-Wshadow",
    "-Wmissing-prototypes",
    "-Wcast-qual",
]
DOUBLE_MATH = {"sin", "cos", "tan", "exp", "log", "sqrt", "sinh", "cosh", "tanh", "asin", "acos", "atan", "pow", "fabs"}


def cc(*args, cwd):
    proc = subprocess.run(["cc", *args], cwd=cwd, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == "", proc.stderr  # not one warning


@pytest.mark.slow
@pytest.mark.parametrize("name", GOLDEN)
@pytest.mark.parametrize("precision", ["double", "float"])
def test_strict_flags_and_sanitizers(name, precision, golden_copy):
    d = golden_copy(name)
    defs = [f"-D{name.upper()}_REAL_FLOAT"] if precision == "float" else []
    cc(*STRICT, *defs, "-c", f"{name}.c", "-o", "lib.o", cwd=d)
    cc(*STRICT, *defs, "-c", f"{name}_odmd.c", "-o", "odmd.o", cwd=d)
    cc(*STRICT, *defs, "-c", f"{name}_selftest.c", "-o", "st.o", cwd=d)
    san = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-g", "-O1"]
    cc(
        *STRICT[:6],
        *defs,
        *san,
        f"{name}.c",
        f"{name}_odmd.c",
        f"{name}_selftest.c",
        "-lm",
        "-o",
        "selftest_san",
        cwd=d,
    )
    proc = subprocess.run(["./selftest_san"], cwd=d, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stderr == "", proc.stderr
    assert re.search(r"^\d+ passed, 0 failed$", proc.stdout, re.M)
    if precision == "float":
        for obj in ("lib.o", "odmd.o"):
            undefined = subprocess.run(["nm", "-u", obj], cwd=d, capture_output=True, text=True).stdout.split()
            assert not DOUBLE_MATH & set(undefined), (obj, undefined)


def _plane(rng, n, count=40):
    """Well-conditioned 2-planes: v has its Euclidean projection on u removed (float cancels nothing)."""
    u = rng.uniform(-1, 1, (count, n)) + np.eye(n)[0]
    v = rng.uniform(-1, 1, (count, n))
    v -= (np.sum(u * v, axis=1) / np.sum(u * u, axis=1))[:, None] * u
    return [u, v + 0.1 * np.eye(n)[1]]


@pytest.mark.slow
@pytest.mark.parametrize("name", GOLDEN)
@pytest.mark.parametrize("precision, tol", [("double", 1e-12), ("float", 1e-5)])
def test_c_matches_casadi_for_every_function(name, precision, tol, golden_copy, rng):
    d = golden_copy(name)
    lib = CLibrary(d, precision)
    funcs = load(d)
    n = lib.dim
    p = [2.0] * lib.nparam
    widths = {"geodesic_rhs": 2 * n, "jacobi_rhs": 4 * n}
    for fn, length in Manifest.read(d).functions.items():
        if fn.endswith("_rk4"):
            continue
        X = rng.uniform(-1.5, 1.5, (40, widths.get(fn, n)))
        extra = _plane(rng, n) if fn == "sectional_curvature" else []
        got = lib.call(fn, X.astype(lib.dtype), p, *extra)
        X64 = X.astype(lib.dtype).astype(float)
        want = np.array(
            [
                np.array(funcs[fn](X64[i], p, *(e.astype(lib.dtype).astype(float)[i] for e in extra))).ravel()
                for i in range(40)
            ]
        )
        assert got.shape == (40, length)
        assert rel_err(got, want) < tol, fn


@pytest.mark.slow
@pytest.mark.parametrize("name", ["sincos", "wavy3"])
def test_c_steppers_match_numpy_rk4_over_casadi_rhs(name, golden_copy, rng):
    d = golden_copy(name)
    lib, funcs = CLibrary(d), load(d)
    p = [2.0] * lib.nparam
    for stepper, rhs, width in (
        ("geodesic_rk4", "geodesic_rhs", 2 * lib.dim),
        ("jacobi_rk4", "jacobi_rhs", 4 * lib.dim),
    ):
        S0 = rng.uniform(-1, 1, (5, width))
        got = lib.step(stepper, S0, p, 0.02, steps=30)
        want = []
        for s in S0:
            for _ in range(30):
                s = np_rk4(lambda q, rhs=rhs: np.array(funcs[rhs](q, p)).ravel(), s, 0.02)
            want.append(s)
        assert rel_err(got, want) < 1e-12, stepper


def test_non_finite_is_reported_with_row(golden_copy):
    lib = CLibrary(golden_copy("sincos"))
    X = np.array([[0.1, 0.2], [0.3, 0.4]])
    with pytest.raises(NonFiniteError) as info:
        lib.call("christoffel", X, [0.0])  # a = 0 divides by zero
    assert info.value.row == 0
    out = lib.call("christoffel", X, [2.0])
    assert np.all(np.isfinite(out))
    S = np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, np.nan, 0.0]])
    with pytest.raises(NonFiniteError) as info:
        lib.step("geodesic_rk4", S, [2.0], 0.01, steps=3)
    assert info.value.row == 1


@pytest.mark.slow
def test_null_p_when_no_parameters(golden_copy):
    d = golden_copy("wavy3")
    lib = CLibrary(d)
    raw = ctypes.CDLL(str(d / "build" / "lib-double" / "libwavy3.so"))  # what CLibrary built and loaded
    x = (ctypes.c_double * 3)(0.1, 0.2, 0.3)
    out = (ctypes.c_double * 1)()
    assert raw.wavy3_scalar_curvature(x, None, out) == 0
    assert out[0] == pytest.approx(float(lib.call("scalar_curvature", [[0.1, 0.2, 0.3]])[0, 0]), rel=1e-15)


def test_header_contract(golden_copy):
    h = (golden_copy("sincos") / "sincos.h").read_text()
    for macro in (
        "SINCOS_DIM 2",
        "SINCOS_NPARAM 1",
        'SINCOS_PARAM_NAMES {"a"}',
        "SINCOS_ABI_VERSION 1",
        "SINCOS_CHRISTOFFEL_LEN 8",
        "SINCOS_GEODESIC_STATE_LEN 4",
        "SINCOS_JACOBI_STATE_LEN 8",
    ):
        assert f"#define {macro}" in h
    assert "typedef double sincos_real;" in h and "typedef float sincos_real;" in h
    assert (
        "int sincos_geodesic_rk4_n(int count, sincos_real *states, const sincos_real *p, sincos_real h, int steps);"
        in h
    )
    c = (golden_copy("sincos") / "sincos.c").read_text()
    assert "pow(" not in c.replace("SINCOS_POW", "") and "malloc" not in c
    assert re.search(r"^static [a-z_]+ [a-z_]+ *=", c, re.M) is None  # no mutable static state
    wavy = (golden_copy("wavy3") / "wavy3.h").read_text()
    assert "WAVY3_PARAM_NAMES" not in wavy and "gaussian_curvature" not in wavy


@pytest.mark.slow
def test_exported_symbols_carry_prefix(golden_copy):
    from geoswarm.runtime.build import build_host

    d = golden_copy("hyperbolic")
    build_host(d, run_selftest=False)
    syms = subprocess.run(
        ["nm", "-g", "--defined-only", str(d / "build" / "host-double" / "libhyperbolic.a")],
        capture_output=True,
        text=True,
    ).stdout
    names = [ln.split()[-1] for ln in syms.splitlines() if re.match(r"^[0-9a-f]+ T ", ln)]
    assert names and all(s.startswith("hyperbolic_") for s in names)


@pytest.mark.slow
@pytest.mark.parametrize("tool", ["make", "cmake"])
def test_vendored_build_without_geoswarm(tool, golden_copy, tmp_path):
    if shutil.which(tool) is None:
        pytest.skip(f"{tool} not installed")
    d = golden_copy("elliptic")
    env = {"PATH": "/usr/bin:/bin"}
    if tool == "make":
        for prec in ("double", "float"):
            proc = subprocess.run(
                ["make", "-s", f"PRECISION={prec}", "check"], cwd=d, capture_output=True, text=True, env=env
            )
            assert proc.returncode == 0 and " 0 failed" in proc.stdout, proc.stdout + proc.stderr
    else:
        b = tmp_path / "cm"
        subprocess.run(["cmake", "-S", str(d), "-B", str(b)], check=True, capture_output=True, env=env)
        subprocess.run(["cmake", "--build", str(b)], check=True, capture_output=True, env=env)
        proc = subprocess.run([str(b / "elliptic_selftest")], capture_output=True, text=True)
        assert proc.returncode == 0 and " 0 failed" in proc.stdout


_ATOMS = ["x", "y", "x*y", "(x - y/3)", "(1 + x**2)", "(2 + sin(y))"]
_WRAP = [
    "sin({})",
    "cos({})",
    "exp({}/4)",
    "sqrt(1 + {}**2)",
    "atan({})",
    "tanh({})",
    "log(3 + cos({}))",
    "({})**3",
    "1/(2 + ({})**2)",
    "({})**(3/2)",
    "cosh({}/3)",
]


@pytest.mark.slow
@settings(max_examples=5, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(st.sampled_from(_WRAP), st.sampled_from(_ATOMS), st.integers(-3, 3)), min_size=1, max_size=3))
def test_random_potentials_compile_strictly_and_match_casadi(tmp_path_factory, terms):
    """Random trigonometric/polynomial potentials: the printed C compiles warning-free and equals CasADi."""
    text = " + ".join(f"({k}/2)*" + w.format(a) for w, a, k in terms if k) or "x*y"
    pot = Potential.parse(text, ["x", "y"], {"a": None}, name="rnd", domain={"x": (0.1, 1.5), "y": (0.1, 1.5)})
    d = tmp_path_factory.mktemp("rnd") / "rnd"
    write_generated(pot, d)
    for defs in ([], ["-DRND_REAL_FLOAT"]):
        cc(*STRICT, *defs, "-c", "rnd.c", "-o", "rnd.o", cwd=d)
    lib, funcs = CLibrary(d), load(d)
    X = np.random.default_rng(3).uniform(0.1, 1.5, (30, 2))
    for fn in ("christoffel", "riemann", "gaussian_curvature", "metric_inv"):
        got = lib.call(fn, X, [1.0], check=False)
        want = np.array([np.array(funcs[fn](x, [1.0])).ravel() for x in X])
        # Developable draws (F of one linear combination) have K = 0: compare against max(1, max|want|).
        assert np.max(np.abs(got - want)) <= 1e-11 * max(1.0, np.max(np.abs(want))), (text, fn)


@pytest.mark.slow
@pytest.mark.parametrize("n", [1, 3, 5])
def test_selftest_holds_for_any_odmd_size(golden_copy, n):
    """NAME_odmd.h invites users to redefine NAME_ODMD_N; the self-test must hold for every size, not only 2."""
    d = golden_copy("sincos")
    exe = d / f"selftest_{n}"
    flags = ["-std=c99", "-O1", "-Wall", "-Wextra", "-Werror", "-pedantic", f"-DSINCOS_ODMD_N={n}"]
    subprocess.run(
        ["cc", *flags, "sincos_selftest.c", "sincos.c", "sincos_odmd.c", "-lm", "-o", str(exe)],
        cwd=d,
        check=True,
        capture_output=True,
    )
    out = subprocess.run([str(exe)], capture_output=True, text=True).stdout
    passed, failed = map(int, re.search(r"^(\d+) passed, (\d+) failed$", out, re.M).groups())
    assert failed == 0 and passed > 50, out[-2000:]


def _metric_folder(tmp_path, g, coords, name, **kw):
    from geoswarm.codegen import Metric

    d = tmp_path / name
    write_generated(Metric(g, coords, name=name, **kw), d)
    return d


@pytest.mark.slow
def test_cse_leftovers_are_pruned_so_schwarzschild_compiles_strictly(tmp_path):
    """SymPy's CSE leaves a temporary nothing uses when an expression holds both 1 − a/r and a/r − 1."""
    import sympy as sp

    t, r, th, ph, m = sp.symbols("t r theta phi m", real=True)
    f = 1 - 2 * m / r
    d = _metric_folder(
        tmp_path,
        sp.diag(-f, 1 / f, r**2, r**2 * sp.sin(th) ** 2),
        [t, r, th, ph],
        "schw",
        params={m: None},
        defaults={"m": 1},
        signature="lorentzian",
        domain={"t": (0, 1), "r": (3, 10), "theta": (0.5, 2.5), "phi": (0, 6)},
    )
    for defs in ([], ["-DSCHW_REAL_FLOAT"]):
        cc(*STRICT, *defs, "-c", "schw.c", "-o", "schw.o", cwd=d)
    assert "unused" not in (d / "schw.c").read_text()


@pytest.mark.slow
def test_outside_the_real_domain_the_c_refuses_and_writes_nan(tmp_path):
    """sqrt(1 − x² − y²) at (0.9, 0.9): SymPy's simplified g00 = 1 + x²/(1 − x² − y²) = −0.31 would be finite."""
    d = tmp_path / "hemi"
    write_generated(
        Potential.parse("sqrt(1 - x**2 - y**2)", ["x", "y"], name="hemi", domain={"x": (-0.6, 0.6), "y": (-0.6, 0.6)}),
        d,
    )
    lib = CLibrary(d)
    out = lib.call("metric", [[0.9, 0.9], [0.1, 0.2]], [], check=False)
    assert np.all(np.isnan(out[0])) and np.all(np.isfinite(out[1])) and out[1][0] > 1
    with pytest.raises(NonFiniteError) as info:
        lib.call("christoffel", [[0.1, 0.2], [0.9, 0.9]], [])
    assert info.value.row == 1
    assert "#define HEMI_OUTSIDE 2" in (d / "hemi.h").read_text()


@pytest.mark.slow
def test_a_metric_outside_its_declared_signature_is_refused_in_c(tmp_path):
    import sympy as sp

    x, y = sp.symbols("x y", real=True)
    # Positive definite on the domain x in [0.5, 2], indefinite for x < 0: the C must say so there.
    d = _metric_folder(tmp_path, sp.Matrix([[x, 0], [0, 1]]), [x, y], "half", domain={"x": (0.5, 2), "y": (0, 1)})
    out = CLibrary(d).call("christoffel", [[1.0, 0.5], [-1.0, 0.5]], [], check=False)
    assert np.all(np.isfinite(out[0])) and np.all(np.isnan(out[1]))
    # An off-diagonal Lorentzian metric (null coordinates) is accepted at every point of its domain.
    d2 = _metric_folder(tmp_path, sp.Matrix([[0, 1], [1, 0]]) * sp.exp(x * y / 10), [x, y], "null", signature=(1, 1))
    assert np.all(np.isfinite(CLibrary(d2).call("riemann", np.random.default_rng(0).uniform(-2, 2, (20, 2)), [])))


_METRIC_ENTRIES = ["1 + x**2", "exp(y/3)", "2 + sin(x)*cos(y)", "1/(1 + y**2)", "cosh(x/4)", "(3 + x)**(1/2)"]


@pytest.mark.slow
@settings(max_examples=4, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.sampled_from(_METRIC_ENTRIES), st.sampled_from(_METRIC_ENTRIES), st.sampled_from(["0", "x*y/20", "sin(x)/5"]))
def test_every_metric_geoswarm_accepts_builds(tmp_path_factory, a, b, c):
    """Random metrics that pass the signature check compile with every warning and run their self-test."""
    from geoswarm.codegen import InputError, Metric
    from geoswarm.runtime.build import build_host

    try:
        m = Metric.parse([[a, c], [c, b]], ["x", "y"], name="rm", domain={"x": (-1, 1), "y": (-1, 1)})
    except InputError:
        return  # refused at generate time: then nothing is promised to build
    d = tmp_path_factory.mktemp("rm") / "rm"
    write_generated(m, d)
    for defs in ([], ["-DRM_REAL_FLOAT"]):
        cc(*STRICT, *defs, "-c", "rm.c", "-o", "rm.o", cwd=d)
    assert build_host(d).to_json()["selftest"]["failed"] == 0


@pytest.mark.slow
def test_kernel_equals_its_parts_and_the_header_gives_its_offsets(golden_copy, rng):
    """The fused kernel shares one CSE with every function: its slices equal each part's own C output."""
    for name in ("sincos", "wavy3"):
        d = golden_copy(name)
        man = Manifest.read(d)
        lib = CLibrary(d)
        X = rng.uniform(-1.5, 1.5, (40, man.dim))
        p = man.param_values()
        got = lib.call("kernel", X, p)
        header = (d / f"{name}.h").read_text()
        at = 0
        for q in man.kernel:
            assert f"#define {name.upper()}_KERNEL_{q.upper()} {at}\n" in header
            part = lib.call(q, X, p)
            assert np.array_equal(got[:, at : at + part.shape[1]], part), q
            at += part.shape[1]
        assert at == got.shape[1] == man.functions["kernel"]


@pytest.mark.slow
def test_a_chosen_kernel_is_compiled_strictly_and_checks_finiteness_by_its_sum(tmp_path):
    """--kernel christoffel,gaussian_curvature: only those parts; a non-finite output still gives rc 1, and
    finite outputs whose sum overflows (1e308 + 1e308) are re-tested one by one and give 0."""
    pot = Potential.parse("c*x*y", ["x", "y"], {"c": None}, name="kq")
    d = tmp_path / "kq"
    write_generated(pot, d, kernel=["gaussian_curvature", "christoffel"])
    man = Manifest.read(d)
    assert man.kernel == ["christoffel", "gaussian_curvature"]
    assert man.functions["kernel"] == 8 + 1
    for defs in ([], ["-DKQ_REAL_FLOAT"]):
        cc(*STRICT, *defs, "-c", "kq.c", "-o", "kq.o", cwd=d)
    lib = CLibrary(d)
    # metric at (x, y) = (1e154, 1e154), c = 1: g00 = 1 + y² = 1e308 and g11 = 1 + x² = 1e308 are finite,
    # but their sum overflows; the exact re-test must not report them.
    big = np.array([[1e154, 1e154]])
    g = lib.call("metric", big, [1.0])
    with np.errstate(over="ignore"):
        assert np.all(np.isfinite(g)) and not np.isfinite(g.sum())
    with pytest.raises(NonFiniteError):
        lib.call("metric", np.array([[1e200, 1.0]]), [1.0])  # g11 = 1 + x² overflows
    with pytest.raises(NonFiniteError):
        lib.call("kernel", np.array([[np.nan, 0.0]]), [1.0])


def test_repeated_outputs_are_copies_and_only_distinct_ones_are_summed(golden_copy):
    """Γ^a_bc = Γ^a_cb and R^e_bcd = −R^e_bdc are printed as copies of the first occurrence."""
    src = (golden_copy("wavy3") / "wavy3.c").read_text()
    body = src[src.index("static int wavy3_christoffel_eval") :]
    body = body[: body.index("\n}\n")]
    copies = re.findall(r"out\[(\d+)\] = -?out\[(\d+)\];", body)
    assert copies and all(int(k) > int(j) for k, j in copies)
    summed = set(re.findall(r"s\d \+= out\[(\d+)\];", body))
    constants = re.findall(r"out\[(\d+)\] = -?[\d.]+;", body)
    assert summed.isdisjoint(k for k, _ in copies)
    assert len(summed) + len(copies) + len(constants) == 27
    assert len(summed) <= 18  # at most n²(n+1)/2 distinct Γ for n = 3, by the symmetry in b, c


def test_steppers_print_their_stages_and_the_p_only_terms_once():
    """A potential's RK4 step calls no right-hand side (``-Os`` would not inline it) and computes 1/a once per
    step; a short stage is unrolled, a long one (sincos's Jacobi stage) is printed once, in a loop."""
    src = (GENERATED / "sincos" / "sincos.c").read_text()

    def body(fn):
        return src[src.index(f"int sincos_{fn}(sincos_real *state") :].split("\n}\n")[0]

    for fn in ("geodesic_rk4", "jacobi_rk4"):
        text = body(fn)
        assert "_rhs_eval(" not in text and text.count("(SINCOS_LIT(1.0)/(p[0]))") == 1, fn
    assert body("geodesic_rk4").count("/* stage") == 4 and "for (j = 0; j < 4; ++j)" in body("jacobi_rk4")
