"""geoswarm map: the planner's coverage, the exact-K grid, the mesh anchor, the error targets, noise, bad input."""

import json

import numpy as np
import pytest
from conftest import run_cli
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from geoswarm.runtime import engine
from geoswarm.runtime.backends import load
from geoswarm.runtime.folder import open_folder
from geoswarm.runtime.maps import MapConfig, Region, curvature_map, parallel
from geoswarm.runtime.maps.map import plan, run_passes
from geoswarm.runtime.maps.passes import grid_faces, mesh_curvature
from geoswarm.runtime.maps.pooled import cells, jet_map, jet_plan, pool
from geoswarm.runtime.maps.reconstruct import scaled_error
from geoswarm.runtime.sensing import jet_curvature

FAST = {"followers": 20, "d": 0.1, "ts": 0.1, "grid": 60}


@pytest.fixture(scope="module")
def sincos_map(tmp_path_factory):
    """The map of docs/maps.md: sincos, a = 2, x, y in [-4, 4], 20 followers a side, on 2 local workers."""
    from conftest import GENERATED

    out = tmp_path_factory.mktemp("maps") / "sincos"
    cfg = MapConfig(region=Region(-4, 4, -4, 4), followers=20, d=0.1, ts=0.1, params=[2.0])
    summary = curvature_map(GENERATED / "sincos", cfg, out, workers=2, progress=False)
    return out, summary.to_json()


@pytest.mark.slow
def test_the_exact_grid_is_the_generated_K_and_the_closed_form(sincos_map, golden_copy):
    out, summary = sincos_map
    z = np.load(out / "map.npz")
    X, Y = np.meshgrid(z["x"], z["y"])
    lib = load(golden_copy("sincos"))
    K = lib.call("gaussian_curvature", np.column_stack([X.ravel(), Y.ravel()]), [2.0]).reshape(X.shape)
    assert np.array_equal(z["K"], K)
    a = 2.0  # K = det Hess F / W⁴ for F = sin(x/a) + cos(y/a)
    fx, fy = np.cos(X / a) / a, -np.sin(Y / a) / a
    fxx, fyy = -np.sin(X / a) / a**2, -np.cos(Y / a) / a**2
    closed = fxx * fyy / (1 + fx**2 + fy**2) ** 2
    assert np.max(np.abs(z["K"] - closed)) < 1e-15
    assert z["x"][0] == pytest.approx(-4 + 4 / 200) and len(z["x"]) == 200
    assert summary["max_abs_K"] == pytest.approx(np.max(np.abs(closed)))


@pytest.mark.slow
def test_the_sincos_map_meets_its_targets(sincos_map):
    """Targets of docs/maps.md; the measured values (docs/maps.md) are median 1.2e-4 % (metric4), 3.2e-3 % (mesh)."""
    out, s = sincos_map
    est, amb, mesh = s["estimators"]["metric4"], s["estimators"]["ambient"], s["mesh"]
    assert s["coverage"] >= 0.95 and mesh["coverage"] >= 0.95
    assert est["median_scaled_pct"] <= 0.1
    assert est["median_scaled_pct"] * 10 <= mesh["median_scaled_pct"]
    assert amb["median_scaled_pct"] <= 1.0
    assert 3e-5 < est["median_scaled_pct"] < 5e-4 and 1e-3 < mesh["median_scaled_pct"] < 1e-2  # the measured ones
    jet = s["estimators"]["jet"]  # σ = 0: measured 0.00023 %, its bar conservative (99.9 % within 2E)
    assert jet["coverage"] == 1.0 and jet["median_scaled_pct"] < 1e-3 and jet["calibration"] >= 0.9
    assert s["jet"]["samples"] == jet["points"] and s["jet"]["model"] == "surface"
    assert (out / "map.png").stat().st_size > 10_000
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["status"] == "ok" and on_disk["config"]["passes"] == s["config"]["passes"] == 12


@pytest.mark.slow
@pytest.mark.parametrize("name, a", [("sincos", 2.0), ("elliptic", 4.0), ("hyperbolic", 4.0)])
def test_the_planner_covers_random_rectangles(name, a, golden_copy, tmp_path):
    rng = np.random.default_rng(abs(hash(name)) % 2**32)
    for k in range(2):
        x0, y0 = rng.uniform(-4, 1, size=2)
        w, h = rng.uniform(1.5, 3.0, size=2)
        cfg = MapConfig(region=Region(x0, x0 + w, y0, y0 + h), params=[a], **FAST)
        s = curvature_map(golden_copy(name), cfg, tmp_path / f"m{k}", progress=False).to_json()
        assert s["coverage"] >= 0.95, (x0, y0, w, h, s["coverage"])


def test_the_mesh_anchor_recovers_the_paraboloid_K_on_a_fine_lattice():
    a, h = 4.0, 0.02
    u = np.arange(-1, 1 + h / 2, h)
    X, Y = np.meshgrid(u, u, indexing="ij")
    surface = np.stack([X, Y, (X**2 + Y**2) / a], axis=-1)
    K = mesh_curvature(surface)[1:-1, 1:-1]
    exact = (4 / a**2) / (1 + 4 * (X**2 + Y**2) / a**2) ** 2
    assert np.max(np.abs(K - exact[1:-1, 1:-1])) / np.max(exact) < 1e-3
    assert grid_faces(3, 4).shape == (12, 3)


@pytest.mark.slow
def test_position_noise_is_seeded_and_zero_noise_changes_nothing(golden_copy, tmp_path):
    d = golden_copy("sincos")
    base = {"region": Region(-1, 1, -1, 1), "params": [2.0], **FAST}
    clean = curvature_map(d, MapConfig(**base), tmp_path / "clean", progress=False).to_json()
    zero = curvature_map(d, MapConfig(**base, noise_pos=0.0, seed=7), tmp_path / "zero", progress=False).to_json()
    noisy = [
        curvature_map(d, MapConfig(**base, noise_pos=1e-5, seed=s), tmp_path / f"n{i}", progress=False).to_json()
        for i, s in enumerate((1, 1, 2))
    ]
    z = {k: np.load(tmp_path / k / "map.npz") for k in ("clean", "zero", "n0", "n1", "n2")}
    assert np.array_equal(z["clean"]["K_metric4"], z["zero"]["K_metric4"], equal_nan=True)
    assert np.array_equal(z["n0"]["K_metric4"], z["n1"]["K_metric4"], equal_nan=True)
    assert not np.array_equal(z["n0"]["K_metric4"], z["n2"]["K_metric4"], equal_nan=True)
    assert np.array_equal(z["n0"]["K"], z["clean"]["K"])  # the exact baseline does not see the noise
    assert (
        noisy[0]["estimators"]["metric4"]["median_scaled_pct"]
        > 10 * clean["estimators"]["metric4"]["median_scaled_pct"]
    )
    assert zero["coverage"] == clean["coverage"]


@pytest.mark.slow
@pytest.mark.parametrize(
    "flags, fragment",
    [
        (["--region", "x=-4:4"], "--region: give each of x, y once"),
        (["--region", "x=4:-4,y=0:1"], "--region x: the low bound must be below the high one"),
        (["--region", "x=-4:4,q=0:1"], "--region: 'q' is not"),
        (["--region", "x=-4:four,y=0:1"], "--region x:"),
        (["--region", "x=-1:1,y=0:1", "--estimator", "magic"], "--estimator must be one of"),
        (["--region", "x=-1:1,y=0:1", "--grid", "3"], "--grid: must be at least 8"),
        (["--region", "x=-1:1,y=0:1", "--noise-pos", "-1"], "--noise-pos must be a finite number >= 0"),
        (["--region", "x=-1:1,y=0:1", "--T", "0"], "--T must be a positive finite number"),
        (["--region", "x=-1:1,y=0:1", "--jet-degree", "5"], "--jet-degree must be between 2 and 4"),
        (["--region", "x=-1:1,y=0:1", "--jet-radius", "0"], "--jet-radius must be a positive finite number"),
    ],
)
def test_bad_regions_and_flags_are_one_line_and_exit_2(flags, fragment, golden_copy, tmp_path):
    base = ["map", str(golden_copy("sincos")), "--followers", "10", "--d", "0.1", "--ts", "0.1"]
    proc = run_cli(*base, *flags, "--out", str(tmp_path / "m"))
    assert proc.returncode == 2, proc.stderr
    assert fragment in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "m").exists()


def test_a_map_refuses_a_folder_that_is_not_a_graph_surface(tmp_path, golden_copy):
    proc = run_cli(
        "map",
        str(golden_copy("wavy3")),
        "--region",
        "x=-1:1,y=-1:1",
        "--followers",
        "5",
        "--d",
        "0.1",
        "--ts",
        "0.1",
        "--out",
        str(tmp_path / "m"),
    )
    assert proc.returncode == 2 and "needs a graph potential F(x, y)" in proc.stderr


@pytest.mark.slow
def test_an_existing_map_is_replaced_only_with_force(golden_copy, tmp_path):
    d = golden_copy("sincos")
    args = [
        "map",
        str(d),
        "--region",
        "x=-1:1,y=-1:1",
        "--followers",
        "10",
        "--d",
        "0.1",
        "--ts",
        "0.1",
        "--grid",
        "20",
        "--out",
        str(tmp_path / "m"),
    ]
    assert run_cli(*args).returncode == 0
    before = (tmp_path / "m" / "map.npz").read_bytes()
    again = run_cli(*args)
    assert again.returncode == 2 and "--force" in again.stderr
    assert (tmp_path / "m" / "map.npz").read_bytes() == before
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("mine")
    refused = run_cli(*args[:-1], str(tmp_path / "mine"), "--force")
    assert refused.returncode == 2 and (tmp_path / "mine" / "notes.txt").read_text() == "mine"


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["threads", "processes"])
def test_a_map_is_the_same_serially_and_on_two_workers(golden_copy, tmp_path, monkeypatch, kind):
    monkeypatch.setenv(engine.KIND_ENV, kind)
    monkeypatch.setattr(engine, "CLUSTER_PAYS_S", 0.0)
    monkeypatch.setattr(parallel, "POOL_PAYS_S", 0.0)  # the passes and the jet's jobs on the local pool
    monkeypatch.setattr(parallel, "BUSY_LOAD", float("inf"))  # whatever the machine's load
    d = golden_copy("hyperbolic")
    cfg = MapConfig(region=Region(-1.5, 1.0, -1.0, 1.2), params=[4.0], noise_pos=1e-6, seed=5, **FAST)
    curvature_map(d, cfg, tmp_path / "serial", progress=False)
    curvature_map(d, cfg, tmp_path / "local", workers=2, progress=False)
    a, b = np.load(tmp_path / "serial" / "map.npz"), np.load(tmp_path / "local" / "map.npz")
    assert sorted(a.files) == ["E_jet", "K", "K_ambient", "K_jet", "K_mesh", "K_metric4", "covered", "x", "y"]
    for key in a.files:
        assert np.array_equal(a[key], b[key], equal_nan=True), key


@pytest.mark.slow
def test_a_tall_region_is_flown_along_y_and_mirrors_its_transpose(golden_copy, tmp_path):
    """The elliptic paraboloid is symmetric under x ↔ y: the tall region's map is the wide one's transpose."""
    d = golden_copy("elliptic")
    wide = curvature_map(
        d, MapConfig(region=Region(-3, 3, -1, 1), params=[4.0], **FAST), tmp_path / "w", progress=False
    ).to_json()
    tall = curvature_map(
        d, MapConfig(region=Region(-1, 1, -3, 3), params=[4.0], **FAST), tmp_path / "t", progress=False
    ).to_json()
    assert tall["config"]["passes"] == wide["config"]["passes"] == 4
    a, b = np.load(tmp_path / "w" / "map.npz"), np.load(tmp_path / "t" / "map.npz")
    assert np.allclose(a["K_metric4"], b["K_metric4"].T, atol=1e-12, equal_nan=True)
    assert tall["coverage"] >= 0.95


SMALL = {"region": Region(-2, 2, -2, 2), "params": [2.0], "followers": 10, "d": 0.1, "ts": 0.1, "grid": 40}


def small_map(d, tmp_path, name, **kw):
    """A small sincos map (a = 2, [−2, 2]², 10 followers a side, a 40² grid): its summary and its arrays."""
    s = curvature_map(d, MapConfig(**{**SMALL, **kw}), tmp_path / name, progress=False).to_json()
    return s, np.load(tmp_path / name / "map.npz")


@pytest.mark.slow
def test_the_maps_jet_is_the_library_on_the_pooled_samples(golden_copy, tmp_path):
    """The map's jet is a pure function of the samples: the library's plan (R, D and sharing, once over every
    cell) and one library call on every pass's measured points, pooled, at the grid cells as chart queries,
    with the declared noise (surface model)."""
    d = golden_copy("sincos")
    cfg = MapConfig(**SMALL, noise_pos=1e-4, noise_height=3e-5, seed=3)
    s, z = small_map(d, tmp_path, "m", noise_pos=1e-4, noise_height=3e-5, seed=3)
    lib = load(open_folder(d))
    results = run_passes(lib, plan(lib, cfg), cfg.pass_methods(), 0, None, False)
    pooled = pool([r.samples for r in results])
    assert len(pooled) == s["estimators"]["jet"]["points"] == s["jet"]["samples"]
    at = cells(z["x"], z["y"])
    chosen = jet_plan(pooled, at, 1e-4, 3e-5)  # the map's one global step, on every cell
    est = jet_curvature(pooled, at, 1e-4, 3e-5, chosen.radius, chosen.degree, "surface", chosen.share)
    shape = z["K"].shape
    assert np.array_equal(z["K_jet"], est.K.reshape(shape), equal_nan=True)
    assert np.array_equal(z["E_jet"], est.E.reshape(shape), equal_nan=True)
    assert s["jet"]["radius"] == est.radius[0] and s["jet"]["degree"] == est.degree[0]
    covered = np.isfinite(z["K_jet"])
    assert covered.mean() >= 0.95 and np.all(np.isfinite(z["E_jet"][covered])) and np.all(z["E_jet"][covered] > 0)
    assert np.all(np.isnan(z["E_jet"][~covered]))


@pytest.mark.slow
def test_the_jet_radius_and_degree_can_be_fixed(golden_copy, tmp_path):
    s, z = small_map(golden_copy("sincos"), tmp_path, "m", noise_pos=1e-4, jet_radius=0.8, jet_degree=3)
    assert (s["jet"]["radius"], s["jet"]["degree"]) == (0.8, 3)
    assert s["config"]["jet_radius"] == 0.8 and np.isfinite(z["K_jet"]).mean() >= 0.95


@pytest.mark.slow
def test_doubling_the_passes_lowers_the_jet_error(golden_copy, tmp_path):
    d = golden_copy("sincos")
    one, _ = small_map(d, tmp_path, "p1", passes=1, noise_pos=1e-3, seed=1)
    two, _ = small_map(d, tmp_path, "p2", passes=2, noise_pos=1e-3, seed=1)
    assert two["jet"]["samples"] == 2 * one["jet"]["samples"]
    assert two["estimators"]["jet"]["median_scaled_pct"] < one["estimators"]["jet"]["median_scaled_pct"]


@pytest.mark.slow
@pytest.mark.parametrize("sigma", [1e-5, 1e-2])
def test_the_jet_map_is_calibrated_on_sincos(sigma, golden_copy, tmp_path):
    s, _ = small_map(golden_copy("sincos"), tmp_path, "m", noise_pos=sigma)
    jet = s["estimators"]["jet"]
    # The ceiling is 98 %; the bar runs conservative at 98.4 % at 1e-2: b̂² carries its own noise, and every
    # rule that lowers it was measured to break the 90 % floor somewhere (docs/sensing.md, "Calibration: the bias
    # part of E"). Under 90 % would be an overconfident bar.
    assert 0.90 <= jet["calibration"] <= 0.99, jet
    assert jet["error_bar_median"] > 0 and s["estimators"]["metric4"]["calibration"] is None


def smooth_field(p):
    """F = a₁ sin(w₁·x + φ₁) + a₂ sin(w₂·x + φ₂) + q₁x² + q₃y², and its exact K."""

    def parts(x, y):
        F = p[8] * x * x + p[9] * y * y
        Fx, Fy, Fxx, Fxy, Fyy = 2 * p[8] * x, 2 * p[9] * y, 2 * p[8] + 0 * x, 0 * x, 2 * p[9] + 0 * x
        for a, wx, wy, ph in (p[0:4], p[4:8]):
            arg = wx * x + wy * y + ph
            sn, cs = np.sin(arg), np.cos(arg)
            F, Fx, Fy = F + a * sn, Fx + a * wx * cs, Fy + a * wy * cs
            Fxx, Fxy, Fyy = Fxx - a * wx * wx * sn, Fxy - a * wx * wy * sn, Fyy - a * wy * wy * sn
        return F, (Fxx * Fyy - Fxy**2) / (1 + Fx**2 + Fy**2) ** 2

    return (lambda x, y: parts(x, y)[0]), (lambda x, y: parts(x, y)[1])


def pooled_passes(F, sigma, rng):
    """Two overlapping lattices of spacing 0.1 over [−2, 2]² (two passes' worth, one turned by 0.3 rad), read
    as a pass reads them: the chart point with noise σ, the height F there with noise σ."""
    g = np.arange(-2.0, 2.0 + 1e-9, 0.1)
    X, Y = np.meshgrid(g, g)
    c, s = np.cos(0.3), np.sin(0.3)
    chart = np.concatenate(
        [
            np.column_stack([X.ravel(), Y.ravel()]),
            np.column_stack([c * X.ravel() - s * Y.ravel(), s * X.ravel() + c * Y.ravel()]),
        ]
    )
    chart = chart + sigma * rng.standard_normal(chart.shape)
    height = F(chart[:, 0], chart[:, 1]) + sigma * rng.standard_normal(len(chart))
    return [np.column_stack([chart, height])]


wave = [st.floats(-0.4, 0.4), st.floats(-1.2, 1.2), st.floats(-1.2, 1.2), st.floats(0, 6.3)]


@settings(
    max_examples=4,
    deadline=None,
    derandomize=True,
    phases=[Phase.explicit, Phase.generate],  # no shrinking: a draw costs a jet on 3362 samples
    suppress_health_check=[HealthCheck.too_slow],
)
@given(p=st.tuples(*wave, *wave, st.floats(-0.1, 0.1), st.floats(-0.1, 0.1)), sigma=st.sampled_from([1e-4, 1e-3, 1e-2]))
def test_the_jet_map_is_calibrated_on_random_smooth_potentials(p, sigma):
    """The map's jet and its error bar on random smooth potentials (waves and a quadric), pooled lattices
    read as a pass reads them (off-surface noise): |κ̂ − K| ≤ 2E on at least 90 % (the issue's floor) of the
    covered cells of a 16² grid; the jet's progress bar is on (silent off a terminal). No upper bound: at
    σ = 1e-2 the bar is conservative there (99.5–100 % measured), since E carries the bias estimate's own
    noise (docs/sensing.md)."""
    F, K = smooth_field(p)
    gx = gy = np.linspace(-1.5, 1.5, 16)
    X, Y = np.meshgrid(gx, gy)
    exact = K(X, Y)
    kmax = float(np.max(np.abs(exact)))
    if kmax < 1e-4:
        return  # (nearly) flat: nothing to calibrate against
    jm = jet_map(pooled_passes(F, sigma, np.random.default_rng(0)), gx, gy, (sigma, sigma), progress=True)
    stats = scaled_error(jm.K, exact, kmax, jm.E)
    assert stats["coverage"] == 1.0 and np.all(np.isfinite(jm.E))
    assert stats["calibration"] >= 0.90, (stats, jm.choice)
