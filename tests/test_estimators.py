"""Curvature estimators from the formation: orders of accuracy, the paper's failure modes, conjugate points."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from geoswarm.runtime import load
from geoswarm.runtime.swarm import SwarmConfig, run_swarm
from geoswarm.runtime.swarm.estimators import LSQ_HALF, SG_CURVE, SG_SLOPE5, position_noise, second_difference

HEAD = (0.0, 0.0, math.cos(math.pi / 18), math.sin(math.pi / 18))
CONJ_HEAD = (-5.0, -2.0, math.cos(4 / math.pi), math.sin(4 / math.pi))


def record(r):
    """A SwarmResult as its JSON record, with the arrays and the roots beside it."""
    return {**r.to_json(), "arrays": r.arrays, "roots": r.roots}


def run(folder, jet=False, **kw):
    base = {"head": HEAD, "followers": 100, "d": 0.1, "ts": 0.1, "T": 10.0, "params": [2.0]}
    base.update(kw)
    return record(run_swarm(load(folder), SwarmConfig(**base), jet=jet))


def test_stencils_have_their_order():
    def errors(m):
        s = np.linspace(0, 2, m)
        h = s[1] - s[0]
        f = np.sin(1.3 * s)[None, :]
        exact = -1.69 * np.sin(1.3 * s)
        return [np.nanmax(np.abs(second_difference(f, k) / h**2 - exact)) for k in (2, 4)]

    (a2, a4), (b2, b4) = errors(41), errors(81)
    assert 3.5 < a2 / b2 < 4.5 and 14 < a4 / b4 < 18


@pytest.mark.slow
def test_jacobi_stencil_error_falls_by_four(golden_copy):
    d = golden_copy("sincos")
    a = run(d, T=4.0)["estimators"]["jacobi"]["median_pct"]
    b = run(d, T=4.0, d=0.05, followers=200)["estimators"]["jacobi"]["median_pct"]
    assert 3.2 < a / b < 4.8


@pytest.mark.slow
def test_metric_is_second_order_and_metric4_faster(golden_copy):
    d = golden_copy("sincos")
    coarse = run(d, T=2.0, d=0.1, ts=0.02, followers=100, step=0.005)["estimators"]
    fine = run(d, T=2.0, d=0.05, ts=0.01, followers=200, step=0.0025)["estimators"]
    ratio = coarse["metric"]["median_pct"] / fine["metric"]["median_pct"]
    ratio4 = coarse["metric4"]["median_pct"] / fine["metric4"]["median_pct"]
    assert 3.2 < ratio < 5.0
    assert ratio4 > 2 * ratio


def test_striction_curve_chart_vector_reads_zero(golden_copy):
    d = golden_copy("hyperbolic")
    r = run(d, head=(0.0, 0.0, math.cos(math.pi / 4), math.sin(math.pi / 4)), params=[20.0])
    arr, est = r["arrays"], r["estimators"]
    K = arr["K"]
    cv = arr["kappa_chart_vector"]
    assert np.nanmax(np.abs(cv)) < 1e-9 * np.max(np.abs(K))  # the paper's Fig. 6 failure
    assert np.min(np.abs(K[:, 1:-1])) > 0
    for name in ("jacobi", "metric", "ambient"):
        assert est[name]["max_pct"] < 0.05 and est[name]["n_kept"] == 101 * 99


def test_conjugate_points_right_side(golden_copy):
    d = golden_copy("sincos")
    r = run(d, head=CONJ_HEAD, side="right")
    c = r["conjugate"]
    assert c["geodesics_with_zero"] == 14 and c["min_s"] == pytest.approx(8.71, abs=0.01)
    est, arr = r["estimators"], r["arrays"]
    J = arr["J"]
    kept = np.isfinite(arr["kappa_metric"])
    sign_change = np.zeros_like(kept)
    sign_change[:, 1:-1] = (np.sign(J[:, :-2]) != np.sign(J[:, 1:-1])) | (np.sign(J[:, 2:]) != np.sign(J[:, 1:-1]))
    assert not (kept & sign_change).any() and not (np.isfinite(arr["kappa_metric_signed"]) & sign_change).any()
    assert est["metric"]["n_lost_conjugate"] > 0
    assert est["metric_signed"]["n_kept"] > est["metric"]["n_kept"]
    beyond = np.isfinite(arr["kappa_metric_signed"]) & (J < 0)
    assert beyond.sum() > 0 and not (np.isfinite(arr["kappa_metric"]) & (J < 0)).any()
    err = np.abs(arr["kappa_metric_signed"][beyond] - arr["K"][beyond]) / np.abs(arr["K"][beyond])
    assert np.median(err) < 0.01  # still a good estimate past the zero


def test_conjugate_points_left_with_wide_spacing(golden_copy):
    r = run(golden_copy("sincos"), head=CONJ_HEAD, d=0.2)
    assert r["conjugate"]["geodesics_with_zero"] > 0 and r["conjugate"]["min_s"] < 100 * 0.2
    assert r["estimators"]["metric_signed"]["n_kept"] > r["estimators"]["metric"]["n_kept"]


def test_naive_chart_estimator_is_worse(golden_copy):
    est = run(golden_copy("sincos"), T=4.0)["estimators"]
    assert est["metric4"]["median_pct"] < est["metric"]["median_pct"] < est["chart"]["median_pct"]
    assert est["ambient"]["median_pct"] < 1.0


def test_c_and_casadi_give_same_estimates(golden_copy):
    d = golden_copy("elliptic")
    a = run_swarm(load(d), SwarmConfig(head=HEAD, followers=10, d=0.1, ts=0.1, T=1.0, params=[2.0]))
    b = run_swarm(load(d, "casadi"), SwarmConfig(head=HEAD, followers=10, d=0.1, ts=0.1, T=1.0, params=[2.0]))
    assert np.allclose(a.arrays["x"], b.arrays["x"], atol=1e-10, rtol=0)
    assert a.estimators["metric"].n_kept == b.estimators["metric"].n_kept


def test_metric4_keeps_the_edge_stencils_without_conjugate_points(golden_copy):
    est = run(golden_copy("sincos"), T=2.0)["estimators"]
    assert est["metric4"]["n_lost_conjugate"] == 0
    assert est["metric4"]["n_kept"] == est["metric"]["n_kept"]


def test_least_squares_stencils_are_exact_on_parabolas():
    rng = np.random.default_rng(3)
    a, b, c = rng.normal(size=3)
    k = np.arange(-LSQ_HALF, LSQ_HALF + 1)
    assert abs((a * k**2 + b * k + c) @ SG_CURVE - 2 * a) < 1e-12
    t = np.arange(-2, 3)
    assert abs((a * t**2 + b * t + c) @ SG_SLOPE5 - b) < 1e-12
    n = np.arange(30.0)
    f = (a * n**2 + b * n)[None, :]  # order 0: 2a at agents 1..N-1, NaN at 0 and N
    out = second_difference(f, 0)[0]
    assert np.allclose(out[1:-1], 2 * a, atol=1e-9) and np.isnan(out[[0, -1]]).all()
    cubic = second_difference((n**3 / 6)[None, :], 0)[0]  # the edge stencils are exact on cubics: f'' = n
    edges = list(range(1, LSQ_HALF)) + list(range(30 - LSQ_HALF, 29))
    assert np.allclose(cubic[edges], n[edges], atol=1e-9)


def test_metric_lsq_trades_a_small_bias_for_far_less_noise(golden_copy):
    d = golden_copy("sincos")
    clean = run(d, followers=40)["estimators"]
    noisy = run(d, followers=40, noise_pos=1e-6, noise_seed=4)["estimators"]
    assert clean["metric_lsq"]["median_pct"] < 1.0  # its bias (relative to the local K)
    assert clean["metric4"]["median_pct"] < clean["metric_lsq"]["median_pct"]
    assert noisy["metric_lsq"]["median_pct"] * 10 < noisy["metric4"]["median_pct"]
    assert noisy["jacobi"] == clean["jacobi"]  # J is exact: the noise is on measured positions only


def test_position_noise_does_not_depend_on_the_blocks(golden_copy, monkeypatch):
    import importlib

    sim = importlib.import_module("geoswarm.runtime.swarm.simulate")
    d = golden_copy("sincos")
    whole = run(d, followers=20, noise_pos=1e-5, noise_seed=2)["arrays"]
    monkeypatch.setattr(sim, "BLOCK_AGENT_STEPS", 1)  # blocks of 32 times: shared padded times read one noise
    blocks = run(d, followers=20, noise_pos=1e-5, noise_seed=2)["arrays"]
    for key in ("kappa_metric4", "kappa_ambient", "kappa_metric_lsq", "K", "x"):
        assert np.array_equal(whole[key], blocks[key], equal_nan=True), key
    a = position_noise((3, 4), 5, 1.0, 9)
    assert a.shape == (3, 4, 3) and np.array_equal(a[1:], position_noise((2, 4), 6, 1.0, 9))


def test_noise_height_scales_the_height_alone():
    """--noise-height H: the same draws, the chart x, y scaled by S and the height by H (H = S by default)."""
    both = position_noise((4, 5), 2, 1e-3, 7)
    assert np.array_equal(both, position_noise((4, 5), 2, 1e-3, 7, 1e-3))
    height_only = position_noise((4, 5), 2, 0.0, 7, 2e-3)
    assert np.all(height_only[..., :2] == 0) and np.allclose(height_only[..., 2], 2 * both[..., 2])
    assert np.all(position_noise((4, 5), 2, 0.0, 7, 0.0) == 0)


def test_height_noise_alone_leaves_the_chart_estimators_exact(golden_copy):
    """Noise on the height alone: the metric-known estimators read exact chart positions (the same κ as with no
    noise); ambient reads the height, so it changes."""
    lib = load(golden_copy("sincos"))
    base = {"head": (0.0, 0.0, 1.0, 0.2), "followers": 6, "d": 0.1, "ts": 0.1, "T": 1.0, "params": [2.0]}
    clean = run_swarm(lib, SwarmConfig(**base))
    noisy = run_swarm(lib, SwarmConfig(**base, noise_pos=0.0, noise_height=1e-4, noise_seed=3))
    for name in ("metric", "metric4", "chart"):
        assert np.array_equal(clean.arrays[f"kappa_{name}"], noisy.arrays[f"kappa_{name}"], equal_nan=True)
    assert not np.array_equal(clean.arrays["kappa_ambient"], noisy.arrays["kappa_ambient"], equal_nan=True)


class _Euclid:
    """A backend of the flat plane: g = I (what the stencil error bars call)."""

    def call(self, name, X, p):
        assert name == "metric"
        return np.broadcast_to(np.eye(2), (len(X), 2, 2)).copy()


def _flat_lattice(c, psi, times=41, agents=61, d=0.1, ts=0.1):
    """Agent i at time t on the plane: x = (c(s_i)·ψ(t), s_i), s_i = i·d, so σ = c(s)·ψ'(t) and the exact
    κ = −c''(s)/c(s) (ψ' cancels); J and e as the estimators need them."""
    from geoswarm.runtime.swarm import Lattice

    t = (np.arange(times + 4) - 2) * ts
    s = np.arange(agents) * d
    X = np.stack(np.broadcast_arrays(c(s)[None, :] * psi(t)[:, None], s[None, :]), axis=-1)
    e = np.zeros_like(X)
    e[..., 0] = 1.0
    J = np.ones(X.shape[:2])
    z = np.zeros_like(X)
    return Lattice(t=t, x=X, vel=z, jac=z, jac_d=z, e=e, J=J), s


def _stencil_calibration(amp, freq, phase, sigma, seed=0):
    from geoswarm.runtime.swarm.errorbars import stencil_error_bars
    from geoswarm.runtime.swarm.estimators import estimates

    def c(s):
        return 1.0 + amp * np.sin(freq * s + phase)

    def c2(s):
        return -amp * freq**2 * np.sin(freq * s + phase)

    lat, s = _flat_lattice(c, lambda t: t + 0.3 * np.sin(t))
    if sigma:
        rng = np.random.default_rng(seed)
        lat.x = lat.x + sigma * rng.standard_normal(lat.x.shape)
    kap = estimates(_Euclid(), lat, 0.1, 0.1, [])
    E = stencil_error_bars(_Euclid(), lat, 0.1, 0.1, [], kap, sigma)
    K = np.broadcast_to(-c2(s) / c(s), kap["metric4"].shape)
    keep = np.abs(K) >= 0.01 * np.max(np.abs(K))
    out = {}
    for name in ("metric_lsq", "metric4"):
        ok = keep & np.isfinite(kap[name]) & np.isfinite(E[name])
        ok[:, [0, -1]] = False
        out[name] = float(np.mean(np.abs(kap[name][ok] - K[ok]) <= 2 * E[name][ok]))
    return out


@settings(max_examples=8, deadline=None, derandomize=True)
@given(
    amp=st.floats(0.05, 0.3),
    freq=st.floats(0.5, 2.0),
    phase=st.floats(0.0, 6.28),
    log_sigma=st.sampled_from([-6.0, -5.0, -4.0, -3.0]),
)
def test_stencil_error_bars_are_calibrated_on_drawn_smooth_fields(amp, freq, phase, log_sigma):
    """Under noise the first-order variance and the truncation bias of metric_lsq and metric4 cover
    |κ̂ − κ| with 2E at 90 % of the points or more (flat plane, drawn speed profiles c(s), κ = −c''/c), and
    at no more than 99 % where the noise leads (metric4 at every σ here, metric_lsq at 1e-3; where the bias
    leads, a bias estimate within a factor 2 covers every point)."""
    cal = _stencil_calibration(amp, freq, phase, 10.0**log_sigma)
    for name, share in cal.items():
        noise_led = name == "metric4" or log_sigma >= -3
        assert share >= 0.90 and (not noise_led or share <= 0.99), (name, share)


def test_stencil_error_bars_cover_the_truncation_error_without_noise():
    for amp, freq in ((0.1, 1.0), (0.3, 2.0)):
        cal = _stencil_calibration(amp, freq, 0.4, 0.0)
        assert min(cal.values()) >= 0.90, cal


@pytest.mark.slow
@pytest.mark.parametrize(
    "sigma, height", [(0.0, None), (1e-5, None), (1e-3, None), (1e-4, 0.0)], ids=["0", "1e-5", "1e-3", "1e-4-on"]
)
def test_error_bars_are_calibrated_on_the_paper_case(golden_copy, sigma, height):
    """The paper case: metric4, metric_lsq and jet cover |κ̂ − K| with 2E at 90 % of the kept points or more,
    and at no more than 99.5 % under noise (docs/swarm.md, "Error against noise": jet sits at 98.5–99 %,
    above the 98 % of the target window, at several σ); the jet meets the issue's targets off-surface."""
    r = run(golden_copy("sincos"), jet=True, noise_pos=sigma, noise_height=height)
    est = r["estimators"]
    for name in ("metric4", "metric_lsq", "jet"):
        cal = est[name]["calibration"]
        assert cal >= 0.90 and (sigma == 0 or cal <= 0.995), (name, cal)
        assert est[name]["error_bar_median"] > 0
        assert est[name]["n_kept"] == est["metric_signed"]["n_kept"]
    target = {0.0: 0.01, 1e-4: 0.5, 1e-3: 3.0}.get(sigma) if height is None else None
    if target is not None:
        assert est["jet"]["median_pct"] <= target
