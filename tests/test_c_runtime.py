"""The static C of templates/c/runtime/ compiled and run on its own (no generated folder), against NumPy;
and its emission: the placeholder prefix renamed, the folder's files holding it verbatim."""

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import GENERATED, ROOT

from geoswarm.codegen.c_emit import StaticC
from geoswarm.codegen.c_templates import static_c

RUNTIME = ROOT / "templates" / "c" / "runtime"
MAIN = ROOT / "tests" / "c" / "test_runtime.c"
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wconversion", "-Wdouble-promotion", "-Wshadow"]
STRICT += ["-Wmissing-prototypes", "-Wcast-qual"]
SANITIZE = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-g", "-O1"]
SIZES = (2, 3, 10)  # 10: NAME_odmd_update's layout above 8
BUILDS = [(p, n, s) for p in ("double", "float") for n in SIZES for s in (False, True)]
TOL = {"double": 1e-9, "float": 2e-3}

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")


@pytest.fixture(scope="module")
def programs(tmp_path_factory):
    """Every (precision, size, sanitized) build of the test main, compiled once for the module."""
    built = {}
    out = tmp_path_factory.mktemp("c_runtime")

    def get(precision, n, sanitize):
        key = (precision, n, sanitize)
        if key not in built:
            exe = out / f"rt-{precision}-{n}-{'san' if sanitize else 'O2'}"
            flags = [*STRICT, *(SANITIZE if sanitize else ["-O2"]), f"-DGS_DIM={n}", f"-DGS_ODMD_N={n}"]
            flags += ["-DGS_REAL_FLOAT"] if precision == "float" else []
            includes = [f"-I{RUNTIME}", f"-I{MAIN.parent}"]
            proc = subprocess.run(["cc", *flags, *includes, str(MAIN), "-lm", "-o", str(exe)], capture_output=True)
            assert proc.returncode == 0 and not proc.stderr, proc.stderr.decode()
            built[key] = exe
        return built[key]

    return get


def run(exe: Path, commands: list[str]) -> list[list[str]]:
    proc = subprocess.run([str(exe)], input="\n".join(commands) + "\n", capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == "", proc.stdout + proc.stderr
    return [line.split() for line in proc.stdout.splitlines()]


def nums(values) -> str:
    return " ".join(repr(float(v)) for v in np.ravel(values))


def test_every_runtime_file_is_in_the_test_main():
    """The test main includes each static .c (directly or as a runtime file includes it), so none is untested."""
    seen, todo = set(), [MAIN]
    while todo:
        text = todo.pop().read_text()
        for inc in re.findall(r'^#include "(\w+\.[ch])"', text, re.M):
            if inc not in seen and (RUNTIME / inc).is_file():
                seen.add(inc)
                todo.append(RUNTIME / inc)
    assert seen == {p.name for p in RUNTIME.iterdir() if p.suffix in (".c", ".h")}


@pytest.mark.parametrize("precision, n, sanitize", BUILDS)
def test_nonfinite_and_outside(programs, precision, n, sanitize):
    big = "1e300" if precision == "double" else "3e38"
    cases = {"1 2 3": 0, "1 inf 3": 1, "-inf": 1, "nan 0": 1, "0 -nan": 1, f"{big} -{big}": 0, "": 0}
    cmds = [f"nonfinite {len(v.split())} {v}" for v in cases] + ["outside 5", "outside 0"]
    out = run(programs(precision, n, sanitize), cmds)
    assert [int(r[1]) for r in out[: len(cases)]] == list(cases.values())
    assert out[-2:] == [["outside", "2", "5"], ["outside", "2", "0"]]  # every entry NaN, GS_OUTSIDE


def _symmetric(rng, eigs):
    q, _ = np.linalg.qr(rng.standard_normal((len(eigs), len(eigs))))
    g = q @ np.diag(eigs) @ q.T
    return (g + g.T) / 2


@pytest.mark.parametrize("precision, n, sanitize", BUILDS)
def test_signature_check_counts_negative_eigenvalues_as_numpy(programs, precision, n, sanitize):
    """For each symmetric g, exactly the NEG equal to numpy's count of negative eigenvalues is accepted; a
    singular or non-finite g is refused for every NEG."""
    rng = np.random.default_rng(n)
    mats = []
    for _ in range(6):
        eigs = rng.uniform(0.3, 3, n) * rng.choice([-1, 1], n)
        mats.append(_symmetric(rng, eigs))
    mats.append(np.diag(np.arange(n) - 1.0))  # an exact zero eigenvalue
    bad = np.eye(n)
    bad[0, n - 1] = bad[n - 1, 0] = np.inf
    mats.append(bad)
    if precision == "double":  # float's rounding lifts an eigenvalue of 1e-14 above its 1e-12 threshold
        mats.append(_symmetric(rng, [1e-14, *rng.uniform(1, 2, n - 1)]))
    cmds = [f"signature {neg} {nums(g)}" for g in mats for neg in range(n + 1)]
    got = np.array([int(r[1]) for r in run(programs(precision, n, sanitize), cmds)]).reshape(len(mats), n + 1)
    for g, row in zip(mats, got, strict=True):
        want = np.zeros(n + 1, int)
        if np.all(np.isfinite(g)):
            eig = np.linalg.eigvalsh(g)
            if np.min(np.abs(eig)) > 1e-12 * np.max(np.abs(eig)):
                want[np.sum(eig < 0)] = 1
        assert list(row) == list(want), (g, row)


def _model(line, n):
    vals = np.array([float(v) for v in line[2:]])
    return int(line[1]), vals[: n * n].reshape(n, n), vals[n * n :].reshape(n, n)


def _relerr(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


@pytest.mark.parametrize("precision, n, sanitize", BUILDS)
@pytest.mark.parametrize("rho", [1.0, 0.9])
def test_odmd_is_weighted_least_squares(programs, precision, n, sanitize, rho):
    """After the batch start and every update, A = Y W Xᵀ (X W Xᵀ)⁻¹ and P = (X W Xᵀ)⁻¹ / ρ over all the
    pairs so far (W = diag(ρ^(age))), P exactly symmetric; predict is A x and cond is NumPy's cond(P)."""
    rng = np.random.default_rng(10 * n + int(rho * 10))
    truth = rng.standard_normal((n, n)) / np.sqrt(n)
    k, steps = 2 * n + 1, 12
    X = rng.standard_normal((n, k + steps))
    Y = truth @ X + 0.05 * rng.standard_normal(X.shape)
    if precision == "float":  # what the float build holds: the reference starts from the same numbers
        X, Y = X.astype(np.float32).astype(float), Y.astype(np.float32).astype(float)
    cmds = [f"init {k} {rho!r} {nums(X[:, :k])} {nums(Y[:, :k])}"]
    cmds += [f"update {nums(X[:, t])} {nums(Y[:, t])}" for t in range(k, k + steps)]
    probe = rng.standard_normal(n)
    cmds += [f"predict {nums(probe)}", "cond"]
    out = run(programs(precision, n, sanitize), cmds)
    for t, line in enumerate(out[: 1 + steps]):
        used = k + t
        w = rho ** np.arange(used - 1, -1, -1.0)
        C = (X[:, :used] * w) @ X[:, :used].T
        rc, A, P = _model(line, n)
        assert rc == 0
        assert _relerr(A, (Y[:, :used] * w) @ X[:, :used].T @ np.linalg.inv(C)) < TOL[precision]
        assert _relerr(P, np.linalg.inv(C) / rho) < TOL[precision]
        assert np.array_equal(P, P.T)
    assert _relerr(np.array([float(v) for v in out[-2][1:]]), A @ probe) < TOL[precision]
    assert abs(float(out[-1][1]) / np.linalg.cond(P) - 1) < TOL[precision]


@pytest.mark.parametrize("precision", ["double", "float"])
def test_odmd_reports_singular_and_non_finite(programs, precision):
    n = 3
    X = np.ones((n, 2 * n))  # rank 1
    out = run(
        programs(precision, n, True),
        [
            f"init {2 * n} 1.0 {nums(X)} {nums(X)}",
            f"init {2 * n} 1.0 {nums(np.eye(n, 2 * n) + np.eye(n, 2 * n, n))} {nums(np.eye(n, 2 * n))}",
            f"update inf 0 0 {nums(np.zeros(n))}",
        ],
    )
    assert out[0][:2] == ["init", "1"] and out[1][:2] == ["init", "0"]
    assert out[2][1] != "0"


def test_emission_renames_the_placeholder_prefix():
    text = static_c("odmd.c", "sincos", {"gs_nonfinite": "sincos_odmd_bad"})
    assert not re.search(r"\b(gs|GS)(_\w*)?\b", text) and not re.search(r"^//", text, re.M)
    assert "#include" not in text  # nonfinite.c inlined
    assert "static int sincos_odmd_bad(const sincos_real *v, int len)" in text and "SINCOS_ODMD_EPS" in text
    sig = static_c("signature.c", "m", {"GS_SIGNATURE_NEG": "1"})
    assert "return neg == 1;" in sig and "M_DIM * M_DIM" in sig


@pytest.mark.parametrize("name", ["sincos", "wavy3"])
def test_the_generated_folder_holds_the_static_c_verbatim(name):
    static = StaticC.of(name, 0)
    assert static.nonfinite in (GENERATED / name / f"{name}.c").read_text()
    assert static.odmd_c in (GENERATED / name / f"{name}_odmd.c").read_text()
    assert static.odmd_h in (GENERATED / name / f"{name}_odmd.h").read_text()
