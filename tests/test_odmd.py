"""Online DMD: exact (weighted) least squares after every update, convergence, errors, and the C twin."""

import ctypes

import numpy as np
import pytest
from conftest import rel_err
from hypothesis import given, settings
from hypothesis import strategies as st

from geoswarm.runtime import OnlineDMD
from geoswarm.runtime.backends import CLibrary


def weighted_ls(X, Y, rho):
    w = rho ** np.arange(X.shape[1] - 1, -1, -1)
    return (Y * w) @ X.T @ np.linalg.inv((X * w) @ X.T)


@settings(max_examples=25, deadline=None, derandomize=True)
@given(st.integers(2, 6), st.sampled_from([1.0, 0.9, 0.5]), st.integers(0, 10_000))
def test_every_update_is_the_weighted_least_squares(n, rho, seed):
    rng = np.random.default_rng(seed)
    # With ρ = 0.5, RLS amplifies rounding ~2× per update along unexcited directions: a shorter horizon.
    total = 3 * n + 6 if rho >= 0.9 else n + 9
    X, Y = rng.standard_normal((n, total)), rng.standard_normal((n, total))
    # A well-conditioned first window: the recursion inherits cond(X₀)² of rounding, so 1e-10 means something.
    X[:, :n] = np.linalg.qr(rng.standard_normal((n, n)))[0]
    k = n + 1
    m = OnlineDMD(n, rho).initialize(X[:, :k], Y[:, :k])
    assert rel_err(m.A, weighted_ls(X[:, :k], Y[:, :k], rho)) < 1e-10
    for t in range(k, X.shape[1]):
        m.update(X[:, t], Y[:, t])
        Xs, Ys = X[:, : t + 1], Y[:, : t + 1]
        assert rel_err(m.A, weighted_ls(Xs, Ys, rho)) < 1e-10
        w = rho ** np.arange(t, -1, -1)
        assert rel_err(m.P, np.linalg.inv(rho * (Xs * w) @ Xs.T)) < 1e-9
        if rho == 1.0:
            assert rel_err(m.A, Ys @ np.linalg.pinv(Xs)) < 1e-10


@pytest.mark.parametrize("n", [2, 4, 10])
def test_converges_to_a_true_A_within_2n_updates(n):
    rng = np.random.default_rng(n)
    A = rng.standard_normal((n, n))
    m = OnlineDMD(n)  # no initialize: the vague prior P = 1e15 I, as odmd's own test
    for _ in range(2 * n):
        x = rng.standard_normal(n)
        m.update(x, A @ x)
    assert rel_err(m.A, A) < 1e-6
    assert np.allclose(m.predict(np.ones(n)), A @ np.ones(n), rtol=1e-6, atol=1e-6)


def test_cond_is_the_2_norm_condition_number():
    rng = np.random.default_rng(1)
    m = OnlineDMD(3).initialize(rng.standard_normal((3, 5)), rng.standard_normal((3, 5)))
    assert m.cond() == pytest.approx(np.linalg.cond(m.P, 2), rel=1e-10)


def test_clear_errors():
    with pytest.raises(ValueError, match="at least 2 linearly independent snapshots, got 3 spanning only 1"):
        OnlineDMD(2).initialize([[1, 2, 3], [2, 4, 6]], [[1, 1, 1], [1, 1, 1]])
    with pytest.raises(ValueError, match="non-finite"):
        OnlineDMD(2).update([np.nan, 1], [1, 1])
    with pytest.raises(ValueError, match="weighting must be in"):
        OnlineDMD(2, 1.5)
    m = OnlineDMD(2).initialize([[1, 2, 3], [2, 4, 6]], [[1, 1, 1], [1, 1, 1]], ridge=1e-9)
    assert np.all(np.isfinite(m.A)) and m.cond() > 1e6


def test_matches_the_odmd_package():
    odmd = pytest.importorskip("odmd")
    rng = np.random.default_rng(7)
    X, Y = rng.standard_normal((3, 30)), rng.standard_normal((3, 30))
    theirs, ours = odmd.OnlineDMD(3, 0.9), OnlineDMD(3, 0.9)
    theirs.initialize(X[:, :6], Y[:, :6])
    ours.initialize(X[:, :6], Y[:, :6])
    for t in range(6, 30):
        theirs.update(X[:, t], Y[:, t])
        ours.update(X[:, t], Y[:, t])
    assert rel_err(ours.A, theirs.A) < 1e-10


class COdmd(ctypes.Structure):
    _fields_ = [("A", ctypes.c_double * 4), ("P", ctypes.c_double * 4), ("rho", ctypes.c_double)]


@pytest.mark.slow
@pytest.mark.parametrize("rho", [1.0, 0.9, 0.5])
def test_c_matches_python(golden_copy, rho):
    lib = CLibrary(golden_copy("sincos"))._lib
    D = ctypes.POINTER(ctypes.c_double)
    lib.sincos_odmd_cond.restype = ctypes.c_double
    rng = np.random.default_rng(3)
    X, Y = rng.standard_normal((2, 24)), rng.standard_normal((2, 24))
    m = COdmd()
    Xw, Yw = np.ascontiguousarray(X[:, :3]), np.ascontiguousarray(Y[:, :3])
    assert (
        lib.sincos_odmd_init(ctypes.byref(m), Xw.ctypes.data_as(D), Yw.ctypes.data_as(D), 3, ctypes.c_double(rho)) == 0
    )
    py = OnlineDMD(2, rho).initialize(Xw, Yw)
    # RLS with forgetting amplifies rounding by ~1/ρ per step along unexcited directions, so two correct
    # implementations drift apart like ρ^-t: compare over a horizon where that stays below 1e-12.
    for t in range(3, 24 if rho >= 0.9 else 13):
        x, y = np.ascontiguousarray(X[:, t]), np.ascontiguousarray(Y[:, t])
        assert lib.sincos_odmd_update(ctypes.byref(m), x.ctypes.data_as(D), y.ctypes.data_as(D)) == 0
        py.update(x, y)
        assert rel_err(np.array(m.A).reshape(2, 2), py.A) < 1e-12
        assert rel_err(np.array(m.P).reshape(2, 2), py.P) < 1e-12
        assert m.P[1] == m.P[2], "the C keeps P exactly symmetric"
    out = np.zeros(2)
    lib.sincos_odmd_predict(ctypes.byref(m), X[:, 0].copy().ctypes.data_as(D), out.ctypes.data_as(D))
    assert rel_err(out, py.predict(X[:, 0])) < 1e-12
    assert lib.sincos_odmd_cond(ctypes.byref(m)) == pytest.approx(py.cond(), rel=1e-10)
    flat = np.ascontiguousarray([[1.0, 2, 3], [2, 4, 6]])
    assert (
        lib.sincos_odmd_init(ctypes.byref(m), flat.ctypes.data_as(D), Yw.ctypes.data_as(D), 3, ctypes.c_double(1.0))
        == 1
    )


def _wls(X, Y, rho):
    lam = rho ** np.arange(X.shape[1] - 1, -1, -1)
    return (Y * lam) @ X.T @ np.linalg.inv((X * lam) @ X.T)


@pytest.mark.slow
@pytest.mark.parametrize("n, rho", [(2, 0.5), (10, 0.9), (40, 0.9)])
def test_forgetting_stays_on_the_weighted_least_squares_for_ten_thousand_updates(n, rho):
    """Before P was kept symmetric, A drifted to relative errors of 18 (n = 10, ρ = 0.9) and 480 (n = 2, ρ = 0.5)."""
    import odmd

    rng = np.random.default_rng(11)
    T = 10_000 if n <= 10 else 3_000
    A = rng.standard_normal((n, n)) / np.sqrt(n)
    X = rng.standard_normal((n, T))
    Y = A @ X + 1e-3 * rng.standard_normal((n, T))
    ours, peer = OnlineDMD(n, rho).initialize(X[:, : 2 * n], Y[:, : 2 * n]), odmd.OnlineDMD(n, rho)
    peer.initialize(X[:, : 2 * n], Y[:, : 2 * n])
    for t in range(2 * n, T):
        ours.update(X[:, t], Y[:, t])
        peer.update(X[:, t], Y[:, t])
    assert rel_err(ours.A, _wls(X, Y, rho)) < 1e-12
    assert rel_err(ours.A, peer.A) < 1e-12
    assert np.array_equal(ours.P, ours.P.T)


@pytest.mark.parametrize("n", [2, 5, 9])
def test_learns_from_the_first_pair_without_initialize_as_odmd_does(n):
    """odmd's own property: no initialize, an update per pair from t = 0, A exact once 2n pairs were seen."""
    rng = np.random.default_rng(n)
    A = rng.standard_normal((n, n))
    X = rng.standard_normal((n, 100 * n))
    model = OnlineDMD(n)
    for t in range(X.shape[1]):
        model.update(X[:, t], A @ X[:, t])
        assert model.ready == (t + 1 >= 2 * n)
        if t >= 2 * n:
            assert np.linalg.norm(model.A - A) < 1e-6


def test_the_rest_of_the_odmd_interface():
    rng = np.random.default_rng(4)
    A = np.array([[0.9, 0.2], [-0.2, 0.9]])
    X = rng.standard_normal((2, 4))
    m = OnlineDMD(2, weighting=0.9).initialize(Xp=X, Yp=A @ X)
    assert m.ready and m.timestep == 4
    evals, modes = m.computemodes()
    assert np.allclose(np.sort_complex(evals), np.sort_complex(np.linalg.eigvals(A)))
    assert np.allclose(m.A @ modes, modes * evals)
    with pytest.raises(ValueError, match="not ready: it has seen 0 snapshot pairs, needs 4"):
        OnlineDMD(2).computemodes()


@pytest.mark.slow
@pytest.mark.parametrize("rho", [1.0, 0.9, 0.5])
def test_the_batched_form_is_m_independent_models(rho):
    """BatchedOnlineDMD over m models equals m OnlineDMD models fed the same pairs, stays on each model's
    weighted least squares for 10⁴ updates, and keeps every P exactly symmetric."""
    from geoswarm.runtime.control.odmd import BatchedOnlineDMD

    rng = np.random.default_rng(5)
    m, n, T = 7, 3, 10_000
    A = rng.standard_normal((m, n, n)) / np.sqrt(n)
    X = rng.standard_normal((m, n, T))
    Y = A @ X + 1e-3 * rng.standard_normal((m, n, T))
    batch = BatchedOnlineDMD(m, n, rho).initialize(X[:, :, : 2 * n], Y[:, :, : 2 * n])
    singles = [OnlineDMD(n, rho).initialize(X[i, :, : 2 * n], Y[i, :, : 2 * n]) for i in range(m)]
    for t in range(2 * n, T):
        batch.update(X[:, :, t], Y[:, :, t])
        if t < 2 * n + 200:
            for i, s in enumerate(singles):
                s.update(X[i, :, t], Y[i, :, t])
        if t == 2 * n + 199:
            assert max(rel_err(batch.A[i], s.A) for i, s in enumerate(singles)) < 1e-12
            want = np.linalg.matrix_power(batch.A[2], 3) @ X[2, :, t]
            assert np.allclose(batch.predict(X[:, :, t], 3)[2], want, rtol=1e-13, atol=0)
    assert max(rel_err(batch.A[i], _wls(X[i], Y[i], rho)) for i in range(m)) < 1e-12
    assert np.array_equal(batch.P, batch.P.transpose(0, 2, 1))
    assert batch.cond().shape == (m,) and np.all(batch.cond() >= 1)


def test_the_batched_form_names_a_singular_window_and_refuses_bad_data():
    from geoswarm.codegen.errors import InputError
    from geoswarm.runtime.control.odmd import BatchedOnlineDMD

    X = np.ones((3, 2, 4))
    X[0] = np.random.default_rng(1).standard_normal((2, 4))  # model 0 is informative, models 1 and 2 are not
    assert list(BatchedOnlineDMD.singular(X)) == [False, True, True]
    with pytest.raises(InputError, match="model 1 is singular"):
        BatchedOnlineDMD(3, 2).initialize(X, X)
    model = BatchedOnlineDMD(3, 2).initialize(X, X, ridge=[0.0, 1e-9, 1e-9])
    with pytest.raises(InputError, match="non-finite"):
        model.update(np.full((3, 2), np.nan), np.zeros((3, 2)))


def test_one_blas_thread_from_single_thread_n():
    """From n = SINGLE_THREAD_N the update runs on one OpenBLAS thread (and gives the count back after), with
    the same A and P as the update on the default threads up to round-off; below it the count is left alone."""
    from geoswarm.runtime.control.blas_threads import blas_switch
    from geoswarm.runtime.control.odmd import SINGLE_THREAD_N

    switch = blas_switch()
    if switch is None:
        pytest.skip("no OpenBLAS under scipy.linalg.blas")
    get = switch.pairs[0][0]
    rng = np.random.default_rng(3)
    for n, want in ((SINGLE_THREAD_N - 1, get()), (SINGLE_THREAD_N + 16, 1)):
        X, Y = rng.standard_normal((n, 3 * n)), rng.standard_normal((n, 3 * n))
        ours = OnlineDMD(n).initialize(X[:, : n + 1], Y[:, : n + 1])
        raw = OnlineDMD(n).initialize(X[:, : n + 1], Y[:, : n + 1])
        seen, inner = [], ours._update_blas
        ours._update_blas = lambda x, y, inner=inner, seen=seen: (seen.append(get()), inner(x, y))
        before = get()
        for t in range(n + 1, 3 * n):
            ours.update(X[:, t], Y[:, t])
            raw._update_blas(X[:, t], Y[:, t])
        assert get() == before and set(seen) == {want}
        np.testing.assert_allclose(ours.A, raw.A, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(ours.P, raw.P, rtol=1e-9, atol=1e-12 * np.abs(raw.P).max())
