"""The `jet` curvature estimator (geoswarm.runtime.sensing, docs/sensing.md): exactness, the pure-function
property, the noise model and its variance, the choice of radius and degree, and the calibration of the error
bar on potentials drawn at random."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from geoswarm.codegen.errors import InputError
from geoswarm.runtime.sensing import anchor, calibration, choose, jet_curvature, relative_error
from geoswarm.runtime.sensing.jet import fixed_fit
from geoswarm.runtime.sensing.neighbours import Neighbours


def grid_points(h: float, half: float) -> tuple[np.ndarray, np.ndarray]:
    g = np.arange(-half, half + h / 2, h)
    X, Y = np.meshgrid(g, g)
    return X.ravel(), Y.ravel()


def test_even_polynomial_graph_is_exact() -> None:
    """A graph z = P(x, y) of degree ≤ D, even in (x, y), on a grid symmetric about the query: the PCA frame is
    the chart's and the jet is the polynomial itself, so K at the origin is exact to round-off."""
    rng = np.random.default_rng(3)
    x, y = grid_points(0.1, 1.5)
    for D in (2, 4):
        c = rng.normal(size=8) * 0.3
        z = c[0] * x * x + c[1] * x * y + c[2] * y * y
        if D == 4:
            z = z + c[3] * x**4 + c[4] * x**3 * y + c[5] * x * x * y * y + c[6] * x * y**3 + c[7] * y**4
        pts = np.column_stack([x, y, z]) + 5.0  # off the origin: the frame is found, not given
        est = jet_curvature(pts, np.array([[5.0, 5.0, 5.0]]), 0.0, radius=1.0, degree=D)
        K = 4 * c[0] * c[2] - c[1] ** 2
        assert abs(est.K[0] - K) <= 1e-10 * max(1.0, abs(K))


def test_sphere_cap_gives_inverse_square_radius() -> None:
    """A cap of the sphere of radius 3 (no polynomial graph): K = 1/9 to 2e-5, within the error bar (the
    bias estimate K_D − K_{D+2} is the error to within a few %)."""
    r = 3.0
    x, y = grid_points(0.05, 1.2)
    pts = np.column_stack([x, y, np.sqrt(r * r - x * x - y * y)])
    inner = pts[(x**2 + y**2) < 0.3]
    est = jet_curvature(pts, inner, 0.0)
    err = np.abs(est.K - 1 / r**2)
    assert np.all(np.isfinite(est.K))
    assert np.max(err) < 2e-5 / r**2
    assert np.all(err <= 2 * est.E)
    assert np.all(np.abs(est.bias - err) <= 0.05 * err)


def test_chart_queries_read_the_surface_above() -> None:
    """(Q, 2) queries between the samples: K of the fitted surface above each (x, y), its error (the bias of
    a degree-4 jet at R = 0.6, ~1e-6) within the error bar."""
    F, K = anchor.sincos()
    x, y = grid_points(0.1, 3.0)
    pts = np.column_stack([x, y, F(x, y)])
    q = np.random.default_rng(0).uniform(-2, 2, size=(200, 2))
    est = jet_curvature(pts, q, 0.0, radius=0.6, degree=4)
    Kq = K(q[:, 0], q[:, 1])
    err = np.abs(est.K - Kq)
    assert np.median(err) <= 3e-5 * np.abs(K(x, y)).max()
    assert np.mean(err <= 2 * est.E) >= 0.98


def test_too_few_samples_give_nan() -> None:
    """A query whose ball cannot hold the jet and its bias jet reads NaN (and counts its samples)."""
    x, y = grid_points(0.1, 1.0)
    pts = np.column_stack([x, y, 0.1 * x * x])
    est = jet_curvature(pts, np.array([[0.0, 0.0, 0.0], [50.0, 50.0, 0.0]]), 0.0, radius=0.5, degree=2)
    assert np.isfinite(est.K[0]) and np.isfinite(est.E[0])
    assert np.isnan(est.K[1]) and np.isnan(est.E[1]) and est.n_samples[1] == 0


@pytest.mark.parametrize(
    "kwargs",
    [
        {"samples": np.zeros((5, 2))},
        {"at": np.zeros((5, 4))},
        {"degree": 5},
        {"radius": -1.0},
        {"sigma_pos": -1.0},
        {"model": "sideways"},
    ],
)
def test_unusable_input_is_refused(kwargs: dict[str, object]) -> None:
    args: dict[str, object] = {"samples": np.zeros((30, 3)), "at": np.zeros((2, 3)), "sigma_pos": 0.0}
    args.update(kwargs)
    with pytest.raises(InputError):
        jet_curvature(**args)  # type: ignore[arg-type]


PURE = """
import json, sys
import numpy as np
from geoswarm.runtime.sensing import jet_curvature
g = np.arange(-1, 1.05, 0.1)
X, Y = np.meshgrid(g, g)
pts = np.column_stack([X.ravel(), Y.ravel(), 0.2 * X.ravel() ** 2 - 0.1 * Y.ravel() ** 2])
est = jet_curvature(pts, pts[:5], 1e-4)
maps = open("/proc/self/maps").read() if sys.platform.startswith("linux") else ""
print(json.dumps({"modules": sorted(sys.modules), "generated": "/generated/" in maps, "K": est.K.tolist()}))
"""


def test_is_a_pure_function_of_the_samples() -> None:
    """Importing and calling the estimator loads nothing of the generated code, its backends, CasADi or SymPy."""
    out = json.loads(subprocess.run([sys.executable, "-c", PURE], capture_output=True, text=True, check=True).stdout)
    banned = ("geoswarm.runtime.backends", "geoswarm.runtime.swarm", "geoswarm.runtime.maps", "casadi", "sympy")
    assert not [m for m in out["modules"] if m.startswith(banned)]
    assert not out["generated"]
    assert np.all(np.isfinite(out["K"]))


def sincos_grid(h: float = 0.1, half: float = 2.5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    _, K = anchor.sincos()
    x, y = grid_points(h, half)
    return x, y, K(x, y)


def test_std_scales_with_the_noise() -> None:
    """At fixed R and D the predicted std is linear in σ (first order) and the error follows it."""
    F, _ = anchor.sincos()
    x, y, K = sincos_grid()
    rng = np.random.default_rng(1)
    stds, errs = [], []
    for s in (1e-3, 1e-2):
        pts = anchor.measured(F, x, y, s, s, "ambient", rng)
        est = jet_curvature(pts, pts, s, radius=1.0, degree=4)
        stds.append(np.nanmedian(est.std))
        errs.append(np.median(np.abs(est.K - K)))
    assert stds[1] / stds[0] == pytest.approx(10, rel=0.05)
    assert 7 < errs[1] / errs[0] < 13


@pytest.mark.parametrize("model", ["ambient", "surface"])
def test_variance_matches_monte_carlo(model: str) -> None:
    """The first-order std of K (LS covariance propagated by ∇K, tangential noise included) against the
    spread of K over 150 noise seeds, at a few points of a tilted, curved patch."""
    F, _ = anchor.sincos()
    x, y = grid_points(0.1, 1.6)
    x, y = x + 1.0, y - 0.5  # slopes of F up to 0.5: the chart noise has a normal component
    at = np.array([[1.0, -0.5], [1.4, -0.1], [0.6, -0.9]])
    idx = [int(np.argmin((x - a) ** 2 + (y - b) ** 2)) for a, b in at]
    s = 1e-3
    Ks, stds = [], []
    for seed in range(150):
        pts = anchor.measured(F, x, y, s, 0.5 * s, model, np.random.default_rng(seed))
        est = jet_curvature(pts, pts[idx], s, 0.5 * s, radius=0.8, degree=3, model=model)
        Ks.append(est.K)
        stds.append(est.std)
    ratio = np.std(Ks, axis=0) / np.mean(stds, axis=0)
    assert np.all(np.abs(ratio - 1) < 0.15), ratio


def test_selection_widens_or_lowers_with_noise() -> None:
    """Bigger σ: a bigger radius or a lower degree (less variance for more bias)."""
    F, _ = anchor.sincos()
    x, y, _ = sincos_grid(half=3.0)
    rng = np.random.default_rng(2)
    picks = []
    for s in (0.0, 1e-4, 1e-2):
        pts = anchor.measured(F, x, y, s, s, "ambient", rng)
        c = choose(Neighbours(pts, chart=False), pts, (s, s, "ambient"), 1e-14)
        picks.append((c.radius, c.degree))
    for (r0, d0), (r1, d1) in itertools.pairwise(picks):
        assert r1 > r0 or d1 < d0, picks


def test_fixed_fit_parts_are_consistent() -> None:
    """E² = bias² + std², and K is the degree-D fit that fixed_fit reports."""
    F, _ = anchor.sincos()
    x, y, _ = sincos_grid(half=1.5)
    pts = anchor.measured(F, x, y, 1e-4, 1e-4, "ambient", np.random.default_rng(0))
    est = jet_curvature(pts, pts, 1e-4, radius=0.7, degree=4)
    assert np.allclose(est.E**2, est.bias**2 + est.std**2, equal_nan=True)
    f = fixed_fit(Neighbours(pts, chart=False), pts, 0.7, 4, (1e-4, 1e-4, "ambient"), 0.0)
    assert np.allclose(f.K, est.K, rtol=1e-6, equal_nan=True)


def trig_field(p: list[float]) -> tuple[anchor.Field, anchor.Field]:
    """F = Σ_k a_k sin(w_k·x + φ_k) + q₁x² + q₂xy + q₃y², with its exact K."""
    waves = [(p[4 * k], p[4 * k + 1], p[4 * k + 2], p[4 * k + 3]) for k in range(3)]
    q1, q2, q3 = p[12:15]

    def parts(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, ...]:
        F = q1 * x * x + q2 * x * y + q3 * y * y
        Fx, Fy = 2 * q1 * x + q2 * y, q2 * x + 2 * q3 * y
        Fxx, Fxy, Fyy = np.full_like(x, 2 * q1), np.full_like(x, q2), np.full_like(x, 2 * q3)
        for a, wx, wy, ph in waves:
            arg = wx * x + wy * y + ph
            s, c = np.sin(arg), np.cos(arg)
            F = F + a * s
            Fx, Fy = Fx + a * wx * c, Fy + a * wy * c
            Fxx, Fxy, Fyy = Fxx - a * wx * wx * s, Fxy - a * wx * wy * s, Fyy - a * wy * wy * s
        return F, (Fxx * Fyy - Fxy**2) / (1 + Fx**2 + Fy**2) ** 2

    return (lambda x, y: parts(x, y)[0]), (lambda x, y: parts(x, y)[1])


wave = [st.floats(-0.4, 0.4), st.floats(-1.2, 1.2), st.floats(-1.2, 1.2), st.floats(0, 6.3)]
field = st.tuples(*(wave * 3), st.floats(-0.1, 0.1), st.floats(-0.1, 0.1), st.floats(-0.1, 0.1))


@settings(max_examples=8, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(p=field, sigma=st.sampled_from([0.0, 1e-5, 1e-3]), model=st.sampled_from(["ambient", "surface"]))
def test_error_bar_is_calibrated_on_random_potentials(p: tuple[float, ...], sigma: float, model: str) -> None:
    """On smooth potentials the issue never names (random waves and a quadric, slopes below ~1.5), sampled on
    a grid: |κ̂ − K| ≤ 2E at 90–99.5 % of the kept points (σ = 0: at least 90 %, the bias estimate covers).
    The 90 % floor is the issue's; the ceiling is 99.5 %, not 98 %: b̂² carries its own noise, and no rule of
    one point's b̂ and Var b̂ lowers it without breaking the floor (test_bias_rule_holds_the_floor_...)."""
    F, K = trig_field(list(p))
    x, y = grid_points(0.1, 2.0)
    if np.abs(K(x, y)).max() < 1e-4:
        return  # (nearly) flat: no relative error to speak of
    pts = anchor.measured(F, x, y, sigma, sigma, model, np.random.default_rng(0))
    est = jet_curvature(pts, pts, sigma, model=model)
    cal = calibration(est, K(x, y))
    assert relative_error(est, K(x, y)).size > 100
    assert cal >= 0.90, (cal, est.radius[0], est.degree[0])
    if sigma > 0:
        assert cal <= 0.995, (cal, est.radius[0], est.degree[0])


@pytest.mark.slow
def test_shared_jets_cost_no_accuracy() -> None:
    """Queries that blend the jets of the four cell centres around them (bilinear weights cancel the part of
    the off-centre bias linear in the offset) are about as accurate as queries with balls of their own."""
    F, _ = anchor.sincos()
    x, y, K = sincos_grid(half=2.5)
    pts = anchor.measured(F, x, y, 1e-4, 1e-4, "ambient", np.random.default_rng(4))
    shared = jet_curvature(pts, pts, 1e-4, radius=1.2, degree=4, share=0.25)
    own = jet_curvature(pts, pts, 1e-4, radius=1.2, degree=4, share=0.0)
    inner = (np.abs(x) < 1.2) & (np.abs(y) < 1.2)
    e_shared, e_own = (np.median(np.abs(e.K - K)[inner]) for e in (shared, own))
    assert e_shared <= 1.15 * e_own, (e_shared, e_own)
    assert calibration(shared, K) >= 0.85


def test_progress_reports_the_fits_to_the_end() -> None:
    """``progress(done, total)`` is called as the fits advance, never backwards, and ends at done == total,
    on shared centre jets and on queries with balls of their own alike; the estimate is the same without it."""
    F, _ = anchor.sincos()
    x, y, _ = sincos_grid(half=1.5)
    pts = anchor.measured(F, x, y, 1e-4, 1e-4, "ambient", np.random.default_rng(1))
    for share in (0.25, 0.0):
        calls: list[tuple[int, int]] = []

        def record(done: int, total: int, calls: list[tuple[int, int]] = calls) -> None:
            calls.append((done, total))

        est = jet_curvature(pts, pts, 1e-4, radius=0.6, degree=4, share=share, progress=record)
        assert calls and calls[-1][0] == calls[-1][1]
        assert all(b[0] >= a[0] and a[1] == b[1] for a, b in itertools.pairwise(calls))
        plain = jet_curvature(pts, pts, 1e-4, radius=0.6, degree=4, share=share)
        assert np.array_equal(est.K, plain.K, equal_nan=True)


def test_bias_rule_holds_the_floor_under_the_error_model() -> None:
    """The error model behind :func:`bias_squared`: err = b + n, b̂ = b + m, n ~ N(0, v) and m ~ N(0, w)
    independent, w = 5v (a D + 2 jet's noise). Over true biases of 0–20 noise units the squared bias estimate
    keeps the coverage at 2E within 0.8–1 (its dip, where the bias is 3–5 noise units, is what no rule of one
    point's b̂ and w avoids); the noise-corrected b̂² − w and Wiener's b̂⁴/(b̂² + w) fall below 0.75."""
    from geoswarm.runtime.sensing.jet import bias_squared

    rng = np.random.default_rng(0)
    n, m = rng.standard_normal(100_000), np.sqrt(5.0) * rng.standard_normal(100_000)
    w = np.full(n.shape, 5.0)

    def coverage(rule: object, z: float) -> float:
        b2 = rule(z + m, w)  # type: ignore[operator]
        return float(np.mean(np.abs(z + n) <= 2 * np.sqrt(b2 + 1.0)))

    zs = (0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 7.0, 10.0, 20.0)
    ours = [coverage(bias_squared, z) for z in zs]
    assert min(ours) >= 0.8 and coverage(bias_squared, 0.0) <= 0.995, ours
    for other in (lambda b, w: np.maximum(b**2 - w, 0), lambda b, w: b**4 / (b**2 + w)):
        assert min(coverage(other, z) for z in zs) < 0.75
