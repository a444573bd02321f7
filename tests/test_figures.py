"""`geoswarm figures`: every figure of docs/cli.md as PNG and CSV, the error CSVs long-form; and every figure
the runtime draws checked at its printed size (:func:`layout_problems`)."""

import csv
import itertools
import json

import numpy as np
import pytest
from conftest import cli_json
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.text import Text

from geoswarm.runtime.figures import ERROR_FIELDS

NAMES = [
    "fig1_formation",
    "fig3_error_ts",
    "fig4_error_d",
    "fig5_conjugate",
    "fig6_striction",
    "fig7_dmd_velocity",
    "fig8_curvature_map",
    "fig9_noise",
]


@pytest.mark.slow  # every paper figure
def test_figures_cli(tmp_path):
    figs = cli_json("figures", "--out", str(tmp_path), "--json")["figures"]
    assert [f["name"] for f in figs] == NAMES
    assert json.loads((tmp_path / "figures.json").read_text())["figures"] == figs
    for f in figs:
        assert (tmp_path / f"{f['name']}.png").stat().st_size > 20_000
        assert (tmp_path / f"{f['name']}.csv").is_file()
    with open(tmp_path / "fig3_error_ts.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ERROR_FIELDS
    assert {r["potential"] for r in rows} == {"elliptic", "hyperbolic", "sincos"}
    assert {float(r["a"]) for r in rows} == {2, 4, 10, 20} and {float(r["ts"]) for r in rows} == {0.1, 0.5}
    assert {r["estimator"] for r in rows} >= {"metric", "metric4", "chart"}
    with open(tmp_path / "fig4_error_d.csv") as fh:
        assert {float(r["d"]) for r in csv.DictReader(fh)} == {0.05, 0.1, 0.2}
    with open(tmp_path / "fig5_conjugate.csv") as fh:
        roots = list(csv.DictReader(fh))
    assert len({r["geodesic"] for r in roots}) == 14
    with open(tmp_path / "fig6_striction.csv") as fh:
        s = list(csv.DictReader(fh))
    # On the striction curve chart_vector reads exactly 0 while K does not: check it on the points it kept,
    # and that it kept most of them (an all-NaN column must not pass), and that metric tracks K there.
    kept = [r for r in s if r["chart_vector"] != "nan"]
    assert len(kept) >= 0.8 * len(s)
    assert all(abs(float(r["chart_vector"])) < 1e-12 for r in kept)
    assert max(abs(float(r["K"])) for r in kept) > 1e-4
    tracked = [r for r in s if r["metric"] != "nan"]
    assert len(tracked) >= 0.8 * len(s)
    assert all(abs(float(r["metric"]) - float(r["K"])) <= 1e-2 * abs(float(r["K"])) for r in tracked)
    with open(tmp_path / "fig9_noise.csv") as fh:
        noise = list(csv.DictReader(fh))
    assert {r["model"] for r in noise} == {"off-surface", "on-surface"}
    assert {float(r["sigma"]) for r in noise} == {0.0, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2}
    jet = {float(r["sigma"]): r for r in noise if r["estimator"] == "jet" and r["model"] == "off-surface"}
    assert float(jet[1e-4]["median_pct"]) <= 0.5 and float(jet[1e-3]["median_pct"]) <= 3.0
    assert all(float(r["calibration"]) >= 0.9 for r in noise if r["calibration"])
    assert all(r["calibration"] == "" for r in noise if r["estimator"] == "metric")


@pytest.mark.slow  # a LocalCluster
def test_the_grid_of_figs_3_and_4_gives_the_same_csv_on_two_local_workers(tmp_path, monkeypatch):
    """Fig. 3 runs on the sweep engine: its CSV is byte for byte the same serially and on a LocalCluster of
    two processes (the engine's too-little-work rule off, so that the cluster really runs), and each row
    matches a direct run_swarm of its cell."""
    import math

    from geoswarm.runtime import engine

    monkeypatch.setattr(engine, "CLUSTER_PAYS_S", 0.0)

    from geoswarm.runtime.figures.paper import PAPER_HEAD, _golden, fig34
    from geoswarm.runtime.swarm import SwarmConfig, run_swarm

    class Quiet:
        def set_postfix_str(self, s):
            pass

        def update(self):
            pass

    libs = _golden(tmp_path / "work")
    (tmp_path / "serial").mkdir()
    (tmp_path / "local").mkdir()
    fig34(libs, tmp_path / "serial", Quiet(), "ts", workers=0)
    fig34(libs, tmp_path / "local", Quiet(), "ts", workers=2)
    serial = (tmp_path / "serial" / "fig3_error_ts.csv").read_bytes()
    assert serial == (tmp_path / "local" / "fig3_error_ts.csv").read_bytes()
    with open(tmp_path / "serial" / "fig3_error_ts.csv") as fh:
        row = next(
            r for r in csv.DictReader(fh) if r["potential"] == "hyperbolic" and r["a"] == "10" and r["ts"] == "0.5"
        )
    _folder, lib = libs["hyperbolic"]
    cfg = SwarmConfig(head=PAPER_HEAD, followers=100, d=0.1, ts=0.5, T=10.0, params=[10.0])
    direct = run_swarm(lib, cfg).estimators[row["estimator"]]
    assert math.isclose(float(row["median_pct"]), direct.median_pct, rel_tol=0, abs_tol=0)


# --- Every figure at its printed size ---------------------------------------------------------------------

MIN_PT = 6.0  # the smallest text a printed figure may carry
GAP_PT = 2.0  # two texts closer than this (or overlapping) crowd each other
MIN_AXES_SHARE = 0.4  # the panels (colour bars aside) cover at least this share of the canvas
MAX_HEIGHT = 9.0  # inches: a page's text height


def _drawn_texts(fig, renderer):
    """Every visible, non-empty text of ``fig`` as drawn: a tick label only when its tick is inside the view
    (matplotlib keeps the labels of the others, undrawn)."""
    ticklabels, drawn = set(), []
    for ax in fig.get_axes():
        for axis in ax._axis_map.values():  # no public walk over an axes' axes
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                ticklabels |= {id(tick.label1), id(tick.label2)}
            for tick in axis._update_ticks():  # the ticks drawn
                drawn += [(f"tick {lab.get_text()!r}", lab) for lab in (tick.label1, tick.label2) if lab.get_visible()]
    drawn += [(repr(t.get_text()[:40]), t) for t in fig.findobj(Text) if id(t) not in ticklabels and t.get_visible()]
    return [(name, t, t.get_window_extent(renderer)) for name, t in drawn if t.get_text().strip()]


def layout_problems(fig):
    """What keeps ``fig`` from reading well at its printed size (its own size, at most PRINT_WIDTH wide and
    MAX_HEIGHT tall): text under MIN_PT, two texts (tick labels, titles, axis and colour-bar labels, legends)
    within GAP_PT of each other, text outside the canvas, panels covering under MIN_AXES_SHARE of it."""
    from geoswarm.runtime.plots import PRINT_WIDTH

    fig.set_layout_engine("none")  # laid out when it was saved: the same layout, drawn again
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    width, height = fig.get_size_inches()
    out = [] if width <= PRINT_WIDTH + 1e-9 else [f"{width:g} in wide: wider than a page ({PRINT_WIDTH} in)"]
    out += [] if height <= MAX_HEIGHT else [f"{height:g} in tall: taller than a page ({MAX_HEIGHT} in)"]
    texts = _drawn_texts(fig, renderer)
    W, H = fig.bbox.width, fig.bbox.height
    for name, t, bb in texts:
        if t.get_fontsize() < MIN_PT:
            out.append(f"{name}: {t.get_fontsize():.1f} pt, under {MIN_PT} pt")
        if bb.x0 < -1 or bb.y0 < -1 or bb.x1 > W + 1 or bb.y1 > H + 1:
            out.append(f"{name}: outside the canvas")
    gap = GAP_PT * fig.dpi / 72
    for (na, _, a), (nb, _, b) in itertools.combinations(texts, 2):
        if min(a.x1, b.x1) - max(a.x0, b.x0) + gap > 0 and min(a.y1, b.y1) - max(a.y0, b.y0) + gap > 0:
            out.append(f"{na} crowds {nb}")
    panels = [ax for ax in fig.get_axes() if not hasattr(ax, "_colorbar")]
    share = sum(ax.get_position().width * ax.get_position().height for ax in panels)
    if share < MIN_AXES_SHARE:
        out.append(f"the panels cover {100 * share:.0f} % of the canvas, under {100 * MIN_AXES_SHARE:.0f} %")
    return out


def _formation(T=101, N=21):
    """The arrays of a run, cheap: a sheared lattice with a curvature that changes sign."""
    t, s = np.arange(T) * 0.1, np.arange(N + 1) * 0.1
    x = np.stack(np.broadcast_arrays(t[:, None] + 0.3 * np.sin(s), s + 0.2 * np.sin(t)[:, None]), axis=-1)
    K = 0.05 * np.sin(x[..., 0]) * np.cos(x[..., 1])
    arrays = {"t": t, "x": x, "K": K, "J": np.cos(s) * np.ones((T, 1))}
    arrays.update({f"kappa_{n}": K * (1 + 1e-3) for n in ("jacobi", "metric", "ambient")})
    return {**arrays, "kappa_chart_vector": 0 * K}


def _error_rows(group):
    values = [0.1, 0.5] if group == "ts" else [0.05, 0.1, 0.2]
    return [
        {"potential": pot, "a": a, "d": 0.1, "ts": 0.1, group: v, "estimator": est}
        | {"mean_pct": 2 * m, "median_pct": m, "p90_pct": 3 * m}
        for pot in ("elliptic", "hyperbolic", "sincos")
        for a in (2, 4, 10, 20)
        for v in values
        for k, est in enumerate(("metric", "metric4", "chart"))
        for m in [10.0 ** (-k - a / 10)]
    ]


def _dmd_panels():
    t = np.arange(101) * 0.1
    ideal = np.stack([np.cos(t / 5), 1e-7 * np.sin(t / 3)], axis=1)
    series = {"DMD, original data": ideal * (1 + 1e-4), "DMD, approximate data": ideal * (1 - 1e-4)}
    return [("[0, 0, 1, 0]", t, ideal, series), ("[−5, 0, cos(6/π), sin(6/π)]", t, ideal, series)]


def _noise_rows():
    from geoswarm.runtime.figures.noise import SHOWN, SIGMAS

    return [
        {"model": m, "sigma": s, "estimator": n, "median_pct": 1.0 + 1e4 * s}
        | {"error_bar_pct": 2.0 + 1e4 * s if n == "jet" else None}
        for m in ("off-surface", "on-surface")
        for s in SIGMAS
        for n in SHOWN
    ]


def _map(path):
    from geoswarm.runtime.maps import MapConfig, Region
    from geoswarm.runtime.maps.plot import map_figure, map_title
    from geoswarm.runtime.maps.results import MapErrors, MethodError

    x = np.linspace(-4, 4, 40)
    X, Y = np.meshgrid(x, x)
    K = 0.06 * np.sin(X / 2) * np.cos(Y / 2)
    noise = np.random.default_rng(0).standard_normal(K.shape)
    arrays = {"x": x, "y": x, "K": K, "K_metric4": K + 1e-6 * noise, "K_jet": K + 1e-7 * noise[::-1]}
    arrays |= {"K_mesh": K + 1e-5, "E_jet": np.full_like(K, 1e-7)}
    me = MethodError(1.0, 1e-4, 3e-4, 1000, 1e-4, 0.99)
    errors = MapErrors({"metric4": me, "jet": me}, me, 1.0, float(np.abs(K).max()))
    cfg = MapConfig(region=Region(-4.0, 4.0, -4.0, 4.0), followers=20, d=0.1, ts=0.1, params=[2.0])
    return map_figure(arrays, "metric4", path, map_title("sincos", "sin(x/a) + cos(y/a)", cfg, ["a"]), errors)


def _figures():
    """Each figure the runtime draws, from cheap inputs and with its real title (name → draw(path))."""
    from geoswarm.runtime import plots
    from geoswarm.runtime.figures.noise import noise_figure
    from geoswarm.runtime.figures.paper import PANEL_TITLES, TITLES

    arr = _formation()
    conj = {"arrays": arr, "roots": {"40": [1.23], "41": [1.31]}}
    kappas = ["jacobi", "metric", "ambient", "chart_vector"]
    velocity = _dmd_panels()[0][1:]
    return {
        "fig1 and formation.png": lambda p: plots.formation_figure(arr, p, TITLES["fig1"]),
        "fig3": lambda p: plots.error_bars(_error_rows("ts"), p, "ts", TITLES["fig3"], PANEL_TITLES),
        "fig4": lambda p: plots.error_bars(_error_rows("d"), p, "d", TITLES["fig4"], PANEL_TITLES),
        "fig5": lambda p: plots.conjugate_figure(conj, 0.1, p, TITLES["fig5"].format(geodesics=14, min_s=8.71)),
        "fig6": lambda p: plots.striction_figure(arr, 10, kappas, p, TITLES["fig6"]),
        "fig7": lambda p: plots.dmd_figure(_dmd_panels(), p, TITLES["fig7"]),
        "velocity.png": lambda p: plots.velocity_figure(*velocity, p, "first follower, sincos, data = original"),
        "fig8 and map.png": _map,
        "fig9": lambda p: noise_figure(_noise_rows(), p, TITLES["fig9"]),
    }


SLOW = {"fig8 and map.png"}  # over 2 s (eight images and four colour bars)


@pytest.mark.parametrize("name", [pytest.param(n, marks=[pytest.mark.slow] if n in SLOW else []) for n in _figures()])
def test_every_figure_reads_at_its_printed_size(name, tmp_path):
    """Each figure as drawn for its PNG: no problem :func:`layout_problems` finds."""
    fig = _figures()[name](tmp_path / "f.png")
    assert (tmp_path / "f.png").stat().st_size > 20_000
    assert layout_problems(fig) == []
    if name == "fig7":  # each DMD line over the ideal band, with markers that show where they coincide
        for ax in fig.axes:
            ideal, *dmd = ax.get_lines()
            assert dmd and all(line.get_zorder() > ideal.get_zorder() and line.get_marker() != "None" for line in dmd)
    if name.startswith("fig8"):  # the signed errors each on a scale of their own, not K's
        limits = [ax.get_images()[0].get_clim() for ax in fig.axes if ax.get_images()]
        assert len(set(limits[:4])) == 1 and len(set(limits[:6])) == 3


def test_the_print_check_catches_a_crowded_figure():
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 2))
    ax = fig.subplots()
    ax.set_xticks(range(40), [f"tick{i}" for i in range(40)], fontsize=5)
    ax.set_title("a title far too long for its figure " * 4)
    problems = layout_problems(fig)
    assert any("wider than a page" in p for p in problems)
    assert any("under 6.0 pt" in p for p in problems) and any("crowds" in p for p in problems)
    assert any("outside the canvas" in p for p in problems)


@pytest.mark.slow  # every paper figure, twice
def test_figures_on_two_local_workers_are_the_same_bytes(tmp_path, capsys, monkeypatch):
    """Each figure a job of its own on two forked workers, the longest first: the same index (in the order
    of docs/cli.md) and byte-identical CSVs and PNGs as serially; no note (the work is known to pay)."""
    from geoswarm.runtime.figures import make_figures
    from geoswarm.runtime.maps import parallel

    monkeypatch.setattr(parallel, "BUSY_LOAD", float("inf"))  # on the workers whatever the machine's load
    serial = make_figures(tmp_path / "serial", progress=False)
    capsys.readouterr()
    local = make_figures(tmp_path / "local", progress=False, workers=2)
    assert "serially" not in capsys.readouterr().err
    assert [f["name"] for f in local.figures] == [f["name"] for f in serial.figures] == NAMES
    for f in NAMES:
        for ext in ("csv", "png"):
            name = f"{f}.{ext}"
            assert (tmp_path / "local" / name).read_bytes() == (tmp_path / "serial" / name).read_bytes(), name
