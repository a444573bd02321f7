"""Curvature estimators from the formation: orders of accuracy, the paper's failure modes, conjugate points."""

import math

import numpy as np
import pytest

from geoswarm.runtime import load
from geoswarm.runtime.swarm import SwarmConfig, run_swarm
from geoswarm.runtime.swarm.estimators import second_difference

HEAD = (0.0, 0.0, math.cos(math.pi / 18), math.sin(math.pi / 18))
CONJ_HEAD = (-5.0, -2.0, math.cos(4 / math.pi), math.sin(4 / math.pi))


def run(folder, **kw):
    base = {"head": HEAD, "followers": 100, "d": 0.1, "ts": 0.1, "T": 10.0, "params": [2.0]}
    base.update(kw)
    return run_swarm(folder, SwarmConfig(**base))


def test_stencils_have_their_order():
    def errors(m):
        s = np.linspace(0, 2, m)
        h = s[1] - s[0]
        f = np.sin(1.3 * s)[None, :]
        exact = -1.69 * np.sin(1.3 * s)
        return [np.nanmax(np.abs(second_difference(f, k) / h**2 - exact)) for k in (2, 4)]

    (a2, a4), (b2, b4) = errors(41), errors(81)
    assert 3.5 < a2 / b2 < 4.5 and 14 < a4 / b4 < 18


def test_jacobi_stencil_error_falls_by_four(golden_copy):
    d = golden_copy("sincos")
    a = run(d, T=4.0)["estimators"]["jacobi"]["median_pct"]
    b = run(d, T=4.0, d=0.05, followers=200)["estimators"]["jacobi"]["median_pct"]
    assert 3.2 < a / b < 4.8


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
    a = run_swarm(d, SwarmConfig(head=HEAD, followers=10, d=0.1, ts=0.1, T=1.0, params=[2.0]))
    b = run_swarm(d, SwarmConfig(head=HEAD, followers=10, d=0.1, ts=0.1, T=1.0, params=[2.0]), lib=load(d, "casadi"))
    assert np.allclose(a["arrays"]["x"], b["arrays"]["x"], atol=1e-10, rtol=0)


def test_metric4_keeps_the_edge_stencils_without_conjugate_points(golden_copy):
    est = run(golden_copy("sincos"), T=2.0)["estimators"]
    assert est["metric4"]["n_lost_conjugate"] == 0
    assert est["metric4"]["n_kept"] == est["metric"]["n_kept"]
