"""The lattice jet (geoswarm.runtime.sensing.lattice_jet, docs/sensing.md "The jet on a run's lattice"): exact
on polynomial lattices, the closed form on smooth ones, agreement with the PCA jet, the variance against Monte
Carlo, the calibration of E under noise, NaN handling, refusals and the pure-function property."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from geoswarm.codegen.errors import InputError
from geoswarm.runtime.sensing import calibration, jet_curvature, relative_error
from geoswarm.runtime.sensing.lattice_jet import MIN_HALF, choose, lattice_jet

Field = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


def chart(n: int = 61, h: float = 0.1, bend: float = 0.04) -> tuple[np.ndarray, np.ndarray]:
    """Chart positions [j, i] of a lattice that is no grid: times j, agents i, both spacings h, bent."""
    j, i = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    s, t = h * i - 1.5, h * j - 1.5
    return t + bend * s * s + 0.02 * np.sin(t) * s, s + bend * s * t


def quadric(c: tuple[float, float, float]) -> Field:
    def F(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        Fx, Fy = 2 * c[0] * x + c[1] * y, c[1] * x + 2 * c[2] * y
        return c[0] * x * x + c[1] * x * y + c[2] * y * y, (4 * c[0] * c[2] - c[1] ** 2) / (1 + Fx**2 + Fy**2) ** 2

    return F


def waves(p: tuple[float, ...]) -> Field:
    """Three plane waves and a quadric, and K = det Hess F / (1 + |∇F|²)² in closed form."""

    def F(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q1, q2, q3 = p[12:15]
        f = q1 * x * x + q2 * x * y + q3 * y * y
        fx, fy = 2 * q1 * x + q2 * y, q2 * x + 2 * q3 * y
        fxx, fxy, fyy = np.full_like(x, 2 * q1), np.full_like(x, q2), np.full_like(x, 2 * q3)
        for a, wx, wy, ph in (p[0:4], p[4:8], p[8:12]):
            arg = wx * x + wy * y + ph
            s, c = np.sin(arg), np.cos(arg)
            f, fx, fy = f + a * s, fx + a * wx * c, fy + a * wy * c
            fxx, fxy, fyy = fxx - a * wx * wx * s, fxy - a * wx * wy * s, fyy - a * wy * wy * s
        return f, (fxx * fyy - fxy**2) / (1 + fx**2 + fy**2) ** 2

    return F


def measured(F: Field, x: np.ndarray, y: np.ndarray, sigma: float, model: str, seed: int) -> np.ndarray:
    """The lattice [j, i, 3] as read: N(0, σ²) on x, y and the height; the height at the true chart point
    (ambient) or at the perturbed one (surface)."""
    n = np.random.default_rng(seed).normal(size=(*x.shape, 3)) * sigma
    if model == "surface":
        xs, ys = x + n[..., 0], y + n[..., 1]
        return np.stack([xs, ys, F(xs, ys)[0] + n[..., 2]], axis=-1)
    return np.stack([x, y, F(x, y)[0]], axis=-1) + n


def test_a_polynomial_lattice_is_exact_to_round_off() -> None:
    """x, y quadratic in the lattice parameters and F a quadric: the height is a quartic in them, so the D = 4
    fit is the surface itself at every point, edges included."""
    j, i = np.meshgrid(np.arange(41), np.arange(41), indexing="ij")
    s, t = 0.1 * i - 1.0, 0.1 * j - 1.0
    x, y = t + 0.05 * s * s, s + 0.05 * s * t
    F = quadric((0.3, -0.2, 0.5))
    est = lattice_jet(measured(F, x, y, 0.0, "ambient", 0), 0.0, radius=0.6, degree=4)
    K = F(x, y)[1]
    assert np.max(np.abs(est.K - K) / np.abs(K)) < 1e-9


@settings(max_examples=10, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(
    p=st.tuples(
        *([st.floats(-0.4, 0.4), st.floats(-1.2, 1.2), st.floats(-1.2, 1.2), st.floats(0, 6.3)] * 3),
        *([st.floats(-0.3, 0.3)] * 3),
    )
)
def test_exact_lattices_give_the_closed_form_within_the_bar(p: tuple[float, ...]) -> None:
    """On smooth potentials drawn at random (waves and a quadric) on a bent lattice without noise, K matches
    det Hess F / (1 + |∇F|²)² to 0.1 % (median) and within 2E at ≥ 90 % of the kept points."""
    F = waves(p)
    x, y = chart()
    K = F(x, y)[1]
    if np.abs(K).max() < 1e-4:
        return  # (nearly) flat: no relative error to speak of
    est = lattice_jet(measured(F, x, y, 0.0, "ambient", 0), 0.0)
    assert np.median(relative_error(est, K)) < 1e-3
    assert calibration(est, K) >= 0.90


# the three sensor models: off-surface (N(0, σ²) on x, y and the height), on-surface (x and y alone, the
# height exact: simulate's --noise-height 0) and the height read at the perturbed chart point (``surface``)
NOISES = {"off-surface": ("ambient", 1.0), "on-surface": ("ambient", 0.0), "read at the chart point": ("surface", 1.0)}


def measured_as(F: Field, x: np.ndarray, y: np.ndarray, sigma: float, noise: str, seed: int) -> np.ndarray:
    """:func:`measured` under one of NOISES."""
    model, height = NOISES[noise]
    pts = measured(F, x, y, sigma, model, seed)
    if height == 0.0:  # the same draws on x and y, none on the height
        pts[..., 2] = F(x, y)[0]
    return pts


@settings(
    max_examples=12,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
    phases=[Phase.explicit, Phase.generate],  # a shrink re-runs three jets per step: minutes
)
@given(
    p=st.tuples(
        *([st.floats(-0.4, 0.4), st.floats(-1.2, 1.2), st.floats(-1.2, 1.2), st.floats(0, 6.3)] * 3),
        *([st.floats(-0.3, 0.3)] * 3),
    ),
    sigma=st.sampled_from([1e-5, 1e-4, 1e-3, 1e-2]),
    noise=st.sampled_from(sorted(NOISES)),
)
def test_noisy_lattices_are_calibrated(p: tuple[float, ...], sigma: float, noise: str) -> None:
    """Under noise (every sensor model of NOISES) |κ̂ − K| ≤ 2E at 90–98 % of the kept points, averaged over three
    runs (noise seeds): one 61 × 61 lattice holds few independent windows of the widths chosen here (30–45
    points), so one run's share spreads by ±3 % around its expectation. The draw (σ = 1e-2) that read 88 % before
    the choice bounded a hidden bias by a larger radius's (lattice_choice._hidden_bias) reads 93 %
    (docs/sensing.md, "Calibration on hypothesis-drawn potentials")."""
    F = waves(p)
    x, y = chart()
    K = F(x, y)[1]
    if np.abs(K).max() < 1e-4:
        return
    model, height = NOISES[noise]
    runs = [lattice_jet(measured_as(F, x, y, sigma, noise, s), sigma, height * sigma, model=model) for s in (1, 2, 3)]
    cal = float(np.mean([calibration(est, K) for est in runs]))
    est = runs[0]
    assert 0.90 <= cal <= 0.98, (cal, est.radius[0, 0], est.degree[0, 0])


def test_agrees_with_the_pca_jet_within_their_bars() -> None:
    """The lattice jet and the PCA jet (jet_curvature) on the same noisy samples: the difference is within
    2·√(E_lattice² + E_pca²) at ≥ 90 % of the points."""
    F = waves((0.3, 0.8, 0.4, 1.0, -0.2, 0.3, 1.1, 2.0, 0.1, -0.9, 0.5, 4.0, 0.05, 0.0, -0.05))
    x, y = chart(51)
    pts = measured(F, x, y, 1e-4, "ambient", 2)
    lat = lattice_jet(pts, 1e-4)
    rows = pts.reshape(-1, 3)[::5]
    pca = jet_curvature(pts.reshape(-1, 3), rows, 1e-4)
    Kl, El = lat.K.ravel()[::5], lat.E.ravel()[::5]
    ok = np.isfinite(Kl) & np.isfinite(pca.K)
    assert ok.mean() > 0.95
    within = np.abs(Kl - pca.K)[ok] <= 2 * np.hypot(El, pca.E)[ok]
    assert within.mean() >= 0.90, within.mean()


@pytest.mark.slow
@pytest.mark.parametrize("model", ["ambient", "surface"])
def test_std_matches_monte_carlo(model: str) -> None:
    """At fixed R and D the predicted std (the filters' inner products through ∇K) matches the spread of K
    over 40 noise seeds within 20 % (median over the points, and at the edges alone)."""
    F = waves((0.3, 0.8, 0.4, 1.0, -0.2, 0.3, 1.1, 2.0, 0.1, -0.9, 0.5, 4.0, 0.05, 0.0, -0.05))
    x, y = chart(41)
    sigma = 1e-4
    Ks = np.array(
        [lattice_jet(measured(F, x, y, sigma, model, s), sigma, radius=0.8, degree=4, model=model).K for s in range(40)]
    )
    pred = lattice_jet(measured(F, x, y, 0.0, model, 0), sigma, radius=0.8, degree=4, model=model).std
    ratio = pred / Ks.std(axis=0, ddof=1)
    assert 0.8 <= np.median(ratio) <= 1.2, np.median(ratio)
    assert 0.8 <= np.median(ratio[:, :3]) <= 1.2  # shifted windows: one axis's edge band
    assert 0.8 <= np.median(ratio[:3, :3]) <= 1.2  # a corner


@pytest.mark.slow
def test_the_height_read_at_the_chart_point_holds_its_std_on_a_wide_window() -> None:
    """Under the ``surface`` model the height's noise moves with ∇F across the window (lattice_drift): on a
    window of 30 spacings the predicted std of K matches 24 noise seeds' spread within
    6 % (median), inside and at the edges. With ∇F frozen at the point they read 7 % low inside and 16 % at
    the edges."""
    F = waves((0.03, -0.14, 1.03, 0.26, 0.19, 0.27, -1.13, 4.53, -0.39, 0.62, 0.03, 5.85, -0.26, 0.2, -0.26))
    x, y = chart()
    fits = [
        lattice_jet(measured(F, x, y, 1e-3, "surface", s), 1e-3, radius=1.5, degree=4, model="surface")
        for s in range(24)
    ]
    std = np.sqrt(np.mean([e.std**2 for e in fits], axis=0))
    ratio = std / np.std([e.K for e in fits], axis=0, ddof=1)
    edge = np.zeros(ratio.shape, dtype=bool)
    edge[:3], edge[-3:], edge[:, :3], edge[:, -3:] = True, True, True, True
    inside = np.zeros(ratio.shape, dtype=bool)
    inside[15:-15, 15:-15] = True
    for where in (inside, edge):
        assert 0.94 <= np.median(ratio[where]) <= 1.06, np.median(ratio[where])


def test_more_noise_widens_the_window_or_lowers_the_degree() -> None:
    """The chosen (R, D): never a smaller window at the same degree as σ grows."""
    F = waves((0.3, 0.8, 0.4, 1.0, -0.2, 0.3, 1.1, 2.0, 0.1, -0.9, 0.5, 4.0, 0.05, 0.0, -0.05))
    x, y = chart()
    got = []
    for sigma in (0.0, 1e-5, 1e-3):
        c = choose(measured(F, x, y, sigma, "ambient", 3), (sigma, sigma, "ambient"))
        assert c is not None
        got.append((c.degree, c.radius))
    for (d0, r0), (d1, r1) in itertools.pairwise(got):
        assert d1 < d0 or r1 >= r0, got


def test_a_nan_point_spoils_only_the_windows_that_hold_it() -> None:
    F = quadric((0.3, -0.2, 0.5))
    x, y = chart(41)
    pts = measured(F, x, y, 0.0, "ambient", 0)
    pts[20, 20] = np.nan
    est = lattice_jet(pts, 0.0, radius=0.3, degree=2)
    assert np.all(np.isnan(est.K[18:23, 18:23]))  # half-widths ≥ MIN_HALF = 3: every window near it
    assert np.isfinite(est.K[:10, :10]).all() and np.isfinite(est.K[-10:, -10:]).all()


def test_a_lattice_too_small_for_any_window_gives_nan() -> None:
    F = quadric((0.3, -0.2, 0.5))
    x, y = chart(2 * MIN_HALF)
    est = lattice_jet(measured(F, x, y, 0.0, "ambient", 0), 1e-4)
    assert np.isnan(est.K).all() and est.K.shape == x.shape


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"points": np.zeros((5, 3))}, "(times, agents, 3)"),
        ({"sigma_pos": -1.0}, "sigma_pos"),
        ({"sigma_height": float("nan")}, "sigma_height"),
        ({"radius": 0.0}, "radius"),
        ({"degree": 5}, "degree"),
        ({"model": "chart"}, "model"),
    ],
)
def test_unusable_input_is_refused(kwargs: dict[str, object], fragment: str) -> None:
    x, y = chart(21)
    args: dict[str, object] = {"points": measured(quadric((0.1, 0, 0.1)), x, y, 0, "ambient", 0), "sigma_pos": 0.0}
    args.update(kwargs)
    with pytest.raises(InputError, match=fragment.replace("(", r"\(").replace(")", r"\)")):
        lattice_jet(**args)  # type: ignore[arg-type]


PURE = """
import json, sys
import numpy as np
from geoswarm.runtime.sensing.lattice_jet import lattice_jet
j, i = np.meshgrid(np.arange(30), np.arange(30), indexing="ij")
x, y = 0.1 * j, 0.1 * i + 0.01 * j * i * 0.01
pts = np.stack([x, y, 0.2 * x**2 - 0.1 * y**2], axis=-1)
est = lattice_jet(pts, 1e-4)
maps = open("/proc/self/maps").read() if sys.platform.startswith("linux") else ""
print(json.dumps({"modules": sorted(sys.modules), "generated": "/generated/" in maps, "K": est.K.ravel().tolist()}))
"""


@pytest.mark.slow
def test_is_a_pure_function_of_the_measured_arrays() -> None:
    """Importing and calling the lattice jet loads nothing of the generated code, its backends, the swarm,
    CasADi or SymPy."""
    out = json.loads(subprocess.run([sys.executable, "-c", PURE], capture_output=True, text=True, check=True).stdout)
    banned = ("geoswarm.runtime.backends", "geoswarm.runtime.swarm", "geoswarm.runtime.maps", "casadi", "sympy")
    assert not [m for m in out["modules"] if m.startswith(banned)]
    assert not out["generated"]
    assert np.all(np.isfinite(out["K"]))


def test_the_radius_becomes_half_widths_by_each_axis_spacing() -> None:
    """--jet-radius R in chart units: R / h half-widths per axis, h the 3-D spacings (a nearly flat quadric:
    agents h ≈ 0.1, times h ≈ 0.2); a quadric over a grid is exact at D = 2."""
    j, i = np.meshgrid(np.arange(41), np.arange(41), indexing="ij")
    x, y = 0.1 * i, 0.2 * j
    c1, c3 = 0.01, -0.005
    pts = np.stack([x, y, c1 * x * x + c3 * y * y], axis=-1)
    est = lattice_jet(pts, 0.0, radius=0.8, degree=2)
    assert np.all(est.n_samples == (2 * 8 + 1) * (2 * 4 + 1))
    K = 4 * c1 * c3 / (1 + (2 * c1 * x) ** 2 + (2 * c3 * y) ** 2) ** 2
    assert np.allclose(est.K, K, rtol=1e-9)


@pytest.mark.slow
def test_a_runs_jet_is_the_lattice_jet_on_its_measured_points(golden_copy) -> None:
    """run_swarm's kappa_jet and E_jet are lattice_jet on the run's measured lattice with its declared noise."""
    from geoswarm.runtime.backends import load
    from geoswarm.runtime.backends.source import potential_function
    from geoswarm.runtime.swarm import SwarmConfig, run_swarm
    from geoswarm.runtime.swarm.config import PAD
    from geoswarm.runtime.swarm.estimators import position_noise
    from geoswarm.runtime.swarm.sensed import measured_points

    lib = load(golden_copy("sincos"))
    cfg = SwarmConfig(head=(0, 0, 1, 0.2), followers=30, d=0.1, ts=0.1, T=4, params=[2.0], noise_pos=1e-4)
    arrays = run_swarm(lib, cfg, mask=False, jet=True).arrays
    x = arrays["x"]
    noise = position_noise((x.shape[0] + 2 * PAD, x.shape[1]), 0, 1e-4, 0, 1e-4)[PAD:-PAD]
    F = potential_function(lib.manifest, [2.0], lib)
    assert F is not None
    est = lattice_jet(measured_points(x, F, noise), 1e-4, 1e-4)
    np.testing.assert_array_equal(arrays["kappa_jet"], est.K)
    np.testing.assert_array_equal(arrays["E_jet"], est.E)


@pytest.mark.parametrize("band_points", [200, 61 * 7, 2**15])
def test_band_by_band_is_the_one_shot_call_bit_for_bit(monkeypatch, band_points: int) -> None:
    """lattice_jet_rows (a run's jet: the window chosen once, then filtered band of rows by band of rows)
    covers every row once, in order, with the one-shot lattice_jet's numbers exactly, on any number of
    threads; the bands' size only
    moves the work, not the numbers beyond round-off."""
    from geoswarm.runtime.sensing import lattice_jet as lj

    x, y = chart()
    pts = measured(
        waves((0.3, 1.1, 0.4, 0.2, 0.2, 0.3, 1.4, 1.0, 0.1, 0.9, 0.2, 0.5, 0.05, 0.02, -0.03)), x, y, 1e-3, "ambient", 3
    )
    default = lattice_jet(pts, 1e-3)
    monkeypatch.setattr(lj, "BAND_POINTS", band_points)
    whole = lattice_jet(pts, 1e-3)
    got = list(lj.lattice_jet_rows(pts, 1e-3))
    threaded = list(lj.lattice_jet_rows(pts, 1e-3, threads=3))
    assert [r for r, _ in threaded] == [r for r, _ in got]
    for (_, a), (_, b) in zip(got, threaded, strict=True):
        assert all(np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True) for f in ("K", "E", "bias", "std"))
    assert [r.start for r, _ in got] == list(range(0, pts.shape[0], max(1, band_points // pts.shape[1])))
    assert got[-1][0].stop == pts.shape[0]
    for field in ("K", "E", "bias", "std", "radius", "degree", "n_samples"):
        joined = np.concatenate([getattr(e, field) for _, e in got])
        np.testing.assert_array_equal(joined, getattr(whole, field))
        np.testing.assert_allclose(joined, getattr(default, field), rtol=1e-9, atol=1e-12)


def test_the_windows_gathered_in_chunks_give_the_same_numbers(monkeypatch) -> None:
    """The band's windows are gathered a chunk of columns at a time, the spacings' differences a block of rows
    at a time (memory); any chunk gives the same bits."""
    from geoswarm.runtime.sensing import lattice_jet as lj

    x, y = chart()
    pts = measured(
        waves((0.3, 1.1, 0.4, 0.2, 0.2, 0.3, 1.4, 1.0, 0.1, 0.9, 0.2, 0.5, 0.05, 0.02, -0.03)), x, y, 1e-3, "ambient", 5
    )
    whole = lattice_jet(pts, 1e-3, radius=0.8, degree=3)
    monkeypatch.setattr(lj, "WINDOW_VALUES", 1000)  # a few columns a chunk
    chunked = lattice_jet(pts, 1e-3, radius=0.8, degree=3)
    for field in ("K", "E", "bias", "std"):
        np.testing.assert_array_equal(getattr(chunked, field), getattr(whole, field))
    assert lj.spacings(pts) == (
        float(np.nanmedian(np.linalg.norm(np.diff(pts, axis=1), axis=-1))),
        float(np.nanmedian(np.linalg.norm(np.diff(pts, axis=0), axis=-1))),
    )  # the spacings' differences by blocks of rows too


@pytest.mark.parametrize("model, columns", [("ambient", 4096), ("surface", 4096), ("ambient", 7)])
def test_the_separable_filters_are_the_window_by_window_fit(monkeypatch, model: str, columns: int) -> None:
    """A band's centred windows (separable filters), its edge lines (one shared window each) and its corners
    (the general path) give the general window-by-window fit's numbers up to round-off, NaN included, in
    chunks of any number of agents."""
    from geoswarm.runtime.sensing import lattice_bands
    from geoswarm.runtime.sensing import lattice_jet as lj
    from geoswarm.runtime.sensing.lattice_bands import band_fit

    monkeypatch.setattr(lattice_bands, "COLUMNS", columns)

    x, y = chart(41)
    pts = measured(
        waves((0.3, 1.1, 0.4, 0.2, 0.2, 0.3, 1.4, 1.0, 0.1, 0.9, 0.2, 0.5, 0.05, 0.02, -0.03)), x, y, 1e-3, model, 3
    )
    pts[30, 12] = np.nan
    noise = (1e-3, 1e-3, model)
    for halves in ((4, 3), (6, 5)):
        jj, ii = (g.ravel() for g in np.indices(pts.shape[:2]))
        want = lj.fixed(pts, jj, ii, halves, (3,), noise)[0]
        got = band_fit(pts, 0, pts.shape[0], halves, 3, noise)
        for f in ("K", "bias", "var", "var_bias", "n"):
            np.testing.assert_allclose(getattr(got, f), getattr(want, f), rtol=1e-7, atol=1e-12)
