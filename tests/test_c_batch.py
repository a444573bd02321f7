"""The batched ``NAME_<fn>_n`` bodies: the same bits as the per-point functions, the same reported row."""

import subprocess

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from geoswarm.codegen import Potential
from geoswarm.codegen.c_batch import BLOCK
from geoswarm.codegen.errors import NonFiniteError
from geoswarm.codegen.folder import write_generated
from geoswarm.runtime.backends import CLibrary
from geoswarm.runtime.backends.base import extra_inputs, state_width

BATCHED = ["sincos", "wavy3", "elliptic"]  # golden potentials without domain guards


def _rows(lib: CLibrary, name: str, count: int, rng: np.random.Generator) -> tuple[np.ndarray, list[np.ndarray]]:
    x = rng.uniform(-2, 2, (count, state_width(name, lib.dim)))
    return x, [rng.uniform(-1, 1, (count, lib.dim)) for _ in extra_inputs(name)]


def _one_by_one(lib: CLibrary, name: str, x: np.ndarray, p: list[float], extra: list[np.ndarray]) -> np.ndarray:
    """Each row alone: a call of one row never reaches a block, so it is the per-point function."""
    return np.vstack([lib.call(name, x[i : i + 1], p, *(e[i : i + 1] for e in extra)) for i in range(len(x))])


@pytest.mark.parametrize("precision", ["double", "float"])
@pytest.mark.parametrize("name", BATCHED)
def test_every_batched_function_gives_the_per_point_bits(name, precision, golden_copy, rng):
    lib = CLibrary(golden_copy(name), precision)
    p = [2.0] * lib.nparam
    count = 4 * BLOCK + 1  # whole blocks and a tail row
    for fn in (f for f in lib.lengths if not f.endswith("_rk4")):
        x, extra = _rows(lib, fn, count, rng)
        got = lib.call(fn, x, p, *extra)
        want = _one_by_one(lib, fn, x, p, extra)
        assert got.tobytes() == want.tobytes(), fn


@pytest.fixture(scope="module")
def sincos_lib(tmp_path_factory):
    pot = Potential.parse("sin(x/a)+cos(y/a)", ["x", "y"], {"a": None}, name="sincos")
    d = tmp_path_factory.mktemp("batch") / "sincos"
    write_generated(pot, d)
    return CLibrary(d)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    count=st.integers(1, 4 * BLOCK + 3),
    bad=st.lists(
        st.tuples(st.integers(0, 4 * BLOCK + 2), st.sampled_from([np.inf, -np.inf, np.nan, 1e308])), max_size=3
    ),
    seed=st.integers(0, 2**32 - 1),
)
def test_a_non_finite_row_is_reported_as_the_per_point_loop_reports_it(sincos_lib, count, bad, seed):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-3, 3, (count, 2))
    for row, value in bad:
        if row < count:
            x[row, row % 2] = value
    for fn in ("kernel", "christoffel", "gaussian_curvature", "potential"):
        want_row = None
        for i in range(count):
            try:
                sincos_lib.call(fn, x[i : i + 1], [2.0])
            except NonFiniteError:
                want_row = i
                break
        got = sincos_lib.call(fn, x, [2.0], check=False)
        # the same values; a NaN's sign and payload are not (the operand that carries it may differ)
        assert np.array_equal(got, _one_by_one_unchecked(sincos_lib, fn, x), equal_nan=True)
        if want_row is None:
            sincos_lib.call(fn, x, [2.0])
        else:
            with pytest.raises(NonFiniteError) as info:
                sincos_lib.call(fn, x, [2.0])
            assert info.value.row == want_row


def _one_by_one_unchecked(lib: CLibrary, fn: str, x: np.ndarray) -> np.ndarray:
    return np.vstack([lib.call(fn, x[i : i + 1], [2.0], check=False) for i in range(len(x))])


def test_a_build_for_size_keeps_the_per_row_loops(golden_copy):
    """-Os (the microcontroller's build) sets SINCOS_SCALAR_N itself: the object is the one of the per-row
    loops, byte for byte in its code, so the Cortex-M4 flash budget is untouched."""
    d = golden_copy("sincos")

    def text(*flags: str) -> int:
        cmd = ["cc", "-std=c99", "-Os", *flags, "-c", "sincos.c", "-o", "s.o"]
        subprocess.run(cmd, cwd=d, check=True, capture_output=True)
        size = subprocess.run(["size", "s.o"], cwd=d, check=True, capture_output=True, text=True).stdout
        return int(size.splitlines()[1].split()[0])

    assert text() == text("-DSINCOS_SCALAR_N")
    assert text("-O2") > text("-O2", "-DSINCOS_SCALAR_N")  # the host build has the batched bodies
