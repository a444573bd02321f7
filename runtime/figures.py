"""``geoswarm figures --out DIR``: the paper's Figs. 1 and 3–6 (DESIGN §6.5) as PNG with their data as CSV."""

from __future__ import annotations

import csv
import math
import shutil
import sys
import tempfile
import time
from importlib import resources
from pathlib import Path

from .backend import load
from .run import run_swarm
from .swarm import SwarmConfig

PAPER_HEAD = (0.0, 0.0, math.cos(math.pi / 18), math.sin(math.pi / 18))
CONJ_HEAD = (-5.0, -2.0, math.cos(4 / math.pi), math.sin(4 / math.pi))  # as printed; π/4 was likely meant
STRICTION_HEAD = (0.0, 0.0, math.cos(math.pi / 4), math.sin(math.pi / 4))
POTENTIALS = {"elliptic": "(x²+y²)/a", "hyperbolic": "(x²−y²)/a", "sincos": "sin(x/a)+cos(y/a)"}
A_VALUES = (2, 4, 10, 20)
ERROR_FIELDS = ["potential", "a", "d", "ts", "side", "estimator", "mean_pct", "median_pct", "p90_pct", "max_pct",
                "n_kept"]


class Progress:
    """A one-line progress bar on stderr (figures take a few seconds each)."""

    def __init__(self, total: int, enabled: bool = True):
        self.total, self.done, self.enabled, self.t0 = total, 0, enabled, time.perf_counter()

    def step(self, label: str) -> None:
        self.done += 1
        if self.enabled:
            filled = int(30 * self.done / self.total)
            sys.stderr.write(f"\r[{'#' * filled}{'.' * (30 - filled)}] {self.done}/{self.total} "
                             f"{time.perf_counter() - self.t0:5.1f}s {label[:40]:40}")
            sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


def _golden(work: Path) -> dict[str, object]:
    root = Path(str(resources.files("geoswarm.generated")))
    libs = {}
    for name in POTENTIALS:
        dest = work / name
        shutil.copytree(root / name, dest, ignore=shutil.ignore_patterns("build"))
        libs[name] = (dest, load(dest))
    return libs


def _run(libs, name, **kw):
    folder, lib = libs[name]
    base = dict(head=PAPER_HEAD, followers=100, d=0.1, ts=0.1, T=10.0)
    base.update(kw)
    return run_swarm(folder, SwarmConfig(**base), lib=lib)


def _write_csv(path: Path, fields: list[str], rows: list[dict]) -> None:
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)


def _error_rows(name, a, d, ts, side, stats) -> list[dict]:
    return [{"potential": name, "a": a, "d": d, "ts": ts, "side": side, "estimator": est,
             **{k: st[k] for k in ("mean_pct", "median_pct", "p90_pct", "max_pct", "n_kept")}}
            for est, st in stats.items()]


def fig1(libs, out: Path, bar: Progress) -> dict:
    from .plots import formation_figure
    r = _run(libs, "sincos", T=20.0, params=[2.0])
    bar.step("fig1 formation")
    arr = r["arrays"]
    rows = [{"t": float(arr["t"][j]), "agent": i, "x": float(arr["x"][j, i, 0]), "y": float(arr["x"][j, i, 1]),
             "K": float(arr["K"][j, i])} for j in range(0, len(arr["t"]), 10) for i in range(arr["x"].shape[1])]
    _write_csv(out / "fig1_formation.csv", ["t", "agent", "x", "y", "K"], rows)
    formation_figure(arr, out / "fig1_formation.png",
                     "Fig. 1: swarm lattice on sin(x/a)+cos(y/a), a = 2\n"
                     "T = 20, N = 100 followers, d = 0.1, t_s = 0.1, head [0, 0, cos(π/18), sin(π/18)]")
    return {"name": "fig1_formation", "png": str(out / "fig1_formation.png"), "csv": str(out / "fig1_formation.csv")}


def fig34(libs, out: Path, bar: Progress, which: str) -> dict:
    from .plots import error_bars
    rows = []
    for name in POTENTIALS:
        for a in A_VALUES:
            grid = [(0.1, ts) for ts in (0.1, 0.5)] if which == "ts" else [(d, 0.1) for d in (0.05, 0.1, 0.2)]
            for d, ts in grid:
                r = _run(libs, name, d=d, ts=ts, params=[float(a)])
                rows += _error_rows(name, a, d, ts, "left", r["estimators"])
                bar.step(f"fig{3 if which == 'ts' else 4} {name} a={a} d={d} ts={ts}")
    stem = "fig3_error_ts" if which == "ts" else "fig4_error_d"
    _write_csv(out / f"{stem}.csv", ERROR_FIELDS, rows)
    group = "ts" if which == "ts" else "d"
    title = ("Fig. 3: curvature error vs communication period t_s (d = 0.1)" if which == "ts" else
             "Fig. 4: curvature error vs inter-agent distance d (t_s = 0.1)")
    error_bars(rows, out / f"{stem}.png", group, title)
    return {"name": stem, "png": str(out / f"{stem}.png"), "csv": str(out / f"{stem}.csv")}


def fig5(libs, out: Path, bar: Progress) -> dict:
    from .plots import conjugate_figure
    r = _run(libs, "sincos", head=CONJ_HEAD, side="right", params=[2.0])
    bar.step("fig5 conjugate points")
    rows = [{"geodesic": int(j), "t": int(j) * 0.1, "s_root": s} for j, roots in r["roots"].items() for s in roots]
    _write_csv(out / "fig5_conjugate.csv", ["geodesic", "t", "s_root"], rows)
    conjugate_figure(r, 0.1, out / "fig5_conjugate.png",
                     "Fig. 5: conjugate points on sin(x/a)+cos(y/a), a = 2, head [−5, −2, cos(4/π), sin(4/π)] as "
                     f"printed,\nfollowers on the RIGHT (--side right; on the left no geodesic reaches one at d = 0.1): "
                     f"{r['conjugate']['geodesics_with_zero']} of 101 orthogonal geodesics have a zero of J, "
                     f"first at s = {r['conjugate']['min_s']:.2f}")
    return {"name": "fig5_conjugate", "png": str(out / "fig5_conjugate.png"), "csv": str(out / "fig5_conjugate.csv")}


def fig6(libs, out: Path, bar: Progress) -> dict:
    from .plots import striction_figure
    r = _run(libs, "hyperbolic", head=STRICTION_HEAD, params=[20.0])
    bar.step("fig6 striction curve")
    arr = r["arrays"]
    i = 50
    names = ["jacobi", "metric", "ambient", "chart_vector"]
    rows = [{"t": float(arr["t"][j]), "K": float(arr["K"][j, i]),
             **{n: float(arr[f"kappa_{n}"][j, i]) for n in names}} for j in range(len(arr["t"]))]
    _write_csv(out / "fig6_striction.csv", ["t", "K", *names], rows)
    striction_figure(arr, i, names, out / "fig6_striction.png",
                     "Fig. 6: striction curve, hyperbolic paraboloid a = 20, head along x₁ = x₂")
    return {"name": "fig6_striction", "png": str(out / "fig6_striction.png"), "csv": str(out / "fig6_striction.csv")}


def fig7(libs, out: Path, bar: Progress) -> dict:
    from .control import ControlConfig, run_control
    from .plots import dmd_figure
    folder, lib = libs["elliptic"]
    panels, rows = [], []
    heads = {"[0, 0, 1, 0]": (0.0, 0.0, 1.0, 0.0), "[−5, 0, cos(6/π), sin(6/π)]":
             (-5.0, 0.0, math.cos(6 / math.pi), math.sin(6 / math.pi))}
    for label, head in heads.items():
        cfg = SwarmConfig(head=head, followers=3, d=0.1, ts=0.1, T=10.0, params=[20.0])
        runs = {data: run_control(lib, cfg, ControlConfig(data=data)) for data in ("original", "approximate")}
        bar.step(f"fig7 DMD {label}")
        t, ideal = runs["original"]["t"], runs["original"]["ideal"]
        series = {f"DMD, {data} data": runs[data]["series"]["odmd"] for data in runs}
        panels.append((label, t, ideal, series))
        for j in range(len(t)):
            rows.append({"head": label, "t": float(t[j]), "ideal_v1": ideal[j, 0], "ideal_v2": ideal[j, 1],
                         **{f"{d}_v{c + 1}": float(runs[d]["series"]["odmd"][j, c]) for d in runs for c in (0, 1)}})
    fields = ["head", "t", "ideal_v1", "ideal_v2", "original_v1", "original_v2", "approximate_v1", "approximate_v2"]
    _write_csv(out / "fig7_dmd_velocity.csv", fields, rows)
    dmd_figure(panels, out / "fig7_dmd_velocity.png",
               "Fig. 7: first follower's velocity under online-DMD control, elliptic paraboloid a = 20, k = 3, "
               "t_s = d = 0.1")
    return {"name": "fig7_dmd_velocity", "png": str(out / "fig7_dmd_velocity.png"),
            "csv": str(out / "fig7_dmd_velocity.csv")}


def make_figures(out, progress: bool = True) -> dict:
    """Regenerate every figure into ``out``; returns ``{"figures": [{"name", "png", "csv"}]}``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    total = 1 + 3 * 4 * 2 + 3 * 4 * 3 + 2 + 2
    bar = Progress(total, progress)
    with tempfile.TemporaryDirectory() as tmp:
        libs = _golden(Path(tmp))
        figs = [fig1(libs, out, bar), fig34(libs, out, bar, "ts"), fig34(libs, out, bar, "d"),
                fig5(libs, out, bar), fig6(libs, out, bar), fig7(libs, out, bar)]
    bar.close()
    return {"figures": figs}
