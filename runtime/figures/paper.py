"""``geoswarm figures --out DIR``: the paper's Figs. 1 and 3–8 and Fig. 9 (error against noise; docs/cli.md) as
PNG with their data as CSV.

DIR is written atomically (a temporary sibling renamed into place) with an
index ``figures.json``; an existing DIR is replaced only when it is empty or
holds such an index, that is, when geoswarm wrote it.
"""

from __future__ import annotations

import csv
import json
import math
import shutil
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from geoswarm.codegen.atomic import atomic_output
from geoswarm.codegen.errors import SimulationError
from geoswarm.runtime.backends import Backend, load
from geoswarm.runtime.control import ControlConfig, run_control
from geoswarm.runtime.plots import conjugate_figure, dmd_figure, error_bars, formation_figure, striction_figure
from geoswarm.runtime.progress import bar as progress_bar
from geoswarm.runtime.rundir import dumps
from geoswarm.runtime.swarm import STENCIL_ESTIMATORS, EstimatorStats, SwarmConfig, SwarmResult, run_swarm

PAPER_HEAD = (0.0, 0.0, math.cos(math.pi / 18), math.sin(math.pi / 18))
CONJ_HEAD = (-5.0, -2.0, math.cos(4 / math.pi), math.sin(4 / math.pi))  # as printed; π/4 was likely meant
STRICTION_HEAD = (0.0, 0.0, math.cos(math.pi / 4), math.sin(math.pi / 4))
POTENTIALS = {"elliptic": "(x²+y²)/a", "hyperbolic": "(x²−y²)/a", "sincos": "sin(x/a)+cos(y/a)"}
A_VALUES = (2, 4, 10, 20)
ERROR_FIELDS = [
    "potential",
    "a",
    "d",
    "ts",
    "side",
    "estimator",
    "mean_pct",
    "median_pct",
    "p90_pct",
    "max_pct",
    "n_kept",
]
STATS = ERROR_FIELDS[6:]  # the statistics of each estimator a row of Figs. 3–4 gives
_PAPER = "N = 100 followers (left), d = 0.1, t_s = 0.1"
# Each figure's title names its parameters (Fig. 5's counts are the run's; Fig. 8's title is the map's).
TITLES = {
    "fig1": f"Fig. 1: swarm lattice on sin(x/a)+cos(y/a), a = 2\n{_PAPER}, T = 20, head [0, 0, cos(π/18), sin(π/18)]",
    "fig3": "Fig. 3: curvature error vs communication period t_s\n"
    "N = 100 followers (left), d = 0.1, T = 10, head [0, 0, cos(π/18), sin(π/18)]",
    "fig4": "Fig. 4: curvature error vs inter-agent distance d\n"
    "N = 100 followers (left), t_s = 0.1, T = 10, head [0, 0, cos(π/18), sin(π/18)]",
    "fig5": "Fig. 5: conjugate points on sin(x/a)+cos(y/a), a = 2, N = 100 followers on the RIGHT (--side right),\n"
    "d = t_s = 0.1, T = 10, head [−5, −2, cos(4/π), sin(4/π)] as printed (on the left no geodesic reaches one):\n"
    "{geodesics} of 101 orthogonal geodesics have a zero of J, first at s = {min_s:.2f}",
    "fig6": "Fig. 6: striction curve on the hyperbolic paraboloid (x²−y²)/a, a = 20\n"
    f"{_PAPER}, T = 10, head [0, 0, cos(π/4), sin(π/4)] (along x₁ = x₂)",
    "fig7": "Fig. 7: first follower's velocity under online-DMD control on (x²+y²)/a, a = 20\n"
    "N = 3 followers (left), k = 3, ρ = 1, d = t_s = 0.1, T = 10, no noise",
    "fig9": "Fig. 9: curvature error vs position noise σ on sin(x/a)+cos(y/a), a = 2\n"
    f"{_PAPER}, T = 10, head [0, 0, cos(π/18), sin(π/18)], seed 0",
}
PANEL_TITLES = {name: f"{name}: {expr}" for name, expr in POTENTIALS.items()}


Libs = dict[str, tuple[Path, Backend]]
INDEX = "figures.json"


def _golden(work: Path) -> Libs:
    root = Path(str(resources.files("geoswarm.generated")))
    libs: Libs = {}
    for name in POTENTIALS:
        dest = work / name
        shutil.copytree(root / name, dest, ignore=shutil.ignore_patterns("build"))
        libs[name] = (dest, load(dest))
    return libs


def _run(libs: Libs, name: str, **kw: Any) -> SwarmResult:
    _folder, lib = libs[name]
    base: dict[str, Any] = {"head": PAPER_HEAD, "followers": 100, "d": 0.1, "ts": 0.1, "T": 10.0, **kw}
    return run_swarm(lib, SwarmConfig(**base))


def _write_csv(path: Path, fields: list[str], rows: list[dict[str, Any]]) -> None:
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)


def _error_rows(
    name: str, a: float, d: float, ts: float, side: str, stats: dict[str, EstimatorStats]
) -> list[dict[str, Any]]:
    return [
        {
            "potential": name,
            "a": a,
            "d": d,
            "ts": ts,
            "side": side,
            "estimator": est,
            **{k: getattr(st, k) for k in STATS},
        }
        for est, st in stats.items()
        if est in STENCIL_ESTIMATORS  # Figs. 3–4 are the paper's estimators (jet is Fig. 9's)
    ]


def fig1(libs: Libs, out: Path, bar: Any) -> dict[str, str]:
    bar.set_postfix_str("fig1 formation")
    r = _run(libs, "sincos", T=20.0, params=[2.0])
    bar.update()
    arr = r.arrays
    rows = [
        {
            "t": float(arr["t"][j]),
            "agent": i,
            "x": float(arr["x"][j, i, 0]),
            "y": float(arr["x"][j, i, 1]),
            "K": float(arr["K"][j, i]),
        }
        for j in range(0, len(arr["t"]), 10)
        for i in range(arr["x"].shape[1])
    ]
    _write_csv(out / "fig1_formation.csv", ["t", "agent", "x", "y", "K"], rows)
    formation_figure(
        arr,
        out / "fig1_formation.png",
        TITLES["fig1"],
    )
    return {"name": "fig1_formation", "png": str(out / "fig1_formation.png"), "csv": str(out / "fig1_formation.csv")}


def paper_row(lib: Backend, cfg: SwarmConfig) -> Any:
    """A cell of Figs. 3–4 on a worker: the sweep's simulate row without the ``jet`` estimator (the figures
    show the paper's estimators; the jet's cost would multiply the grid's time)."""
    from geoswarm.runtime.sweep import SimulateRow

    r = run_swarm(lib, cfg)
    return SimulateRow(r.estimators, r.conjugate)


def fig34(
    libs: Libs, out: Path, bar: Any, which: str, workers: int = 0, scheduler: str | None = None
) -> dict[str, str]:
    """Figs. 3–4: the grid of potentials × a × (t_s or d) on the sweep engine (serial by default), the rows
    put back in the grid's order, so the CSV is the same however the runs were spread."""
    from geoswarm.runtime.engine import Run, execute
    from geoswarm.runtime.sweep import COMMANDS, SimulateRow, Spec

    grid: dict[str, Any] = {"a": [float(a) for a in A_VALUES]}
    grid.update({"ts": [0.1, 0.5]} if which == "ts" else {"d": [0.05, 0.1, 0.2]})
    fixed = {"head": list(PAPER_HEAD), "followers": 100, "T": 10.0, **({"d": 0.1} if which == "ts" else {"ts": 0.1})}
    spec = Spec.of(
        {"command": "simulate", "folder": [str(libs[n][0]) for n in POTENTIALS], "grid": grid, "fixed": fixed}
    )
    cells = list(spec.cells())
    simulate = COMMANDS["simulate"]
    loaded = {Path(f).name: libs[Path(f).name][1] for f in spec.folders}
    runs = [
        Run(lib.handle, simulate.config(lib.manifest, c.params), c)
        for c in cells
        for lib in [loaded[Path(c.folder).name]]
    ]
    results: dict[int, SimulateRow] = {}
    with execute(runs, paper_row, workers, scheduler, libs=list(loaded.values())) as done:
        for run, outcome in done:
            cell = run.tag
            if outcome.value is None:
                raise SimulationError(f"fig{3 if which == 'ts' else 4}: {outcome.error}")
            results[cell.index] = outcome.value
            bar.set_postfix_str(f"fig{3 if which == 'ts' else 4} {Path(cell.folder).name} a={cell.params['a']:g}")
            bar.update()
    rows = []
    for cell in cells:
        p = cell.params
        a = int(p["a"]) if float(p["a"]).is_integer() else p["a"]
        rows += _error_rows(Path(cell.folder).name, a, p["d"], p["ts"], "left", results[cell.index].estimators)
    stem = "fig3_error_ts" if which == "ts" else "fig4_error_d"
    _write_csv(out / f"{stem}.csv", ERROR_FIELDS, rows)
    group = "ts" if which == "ts" else "d"
    error_bars(rows, out / f"{stem}.png", group, TITLES["fig3" if which == "ts" else "fig4"], PANEL_TITLES)
    return {"name": stem, "png": str(out / f"{stem}.png"), "csv": str(out / f"{stem}.csv")}


def fig5(libs: Libs, out: Path, bar: Any) -> dict[str, str]:
    bar.set_postfix_str("fig5 conjugate points")
    r = _run(libs, "sincos", head=CONJ_HEAD, side="right", params=[2.0])
    bar.update()
    rows = [{"geodesic": int(j), "t": int(j) * 0.1, "s_root": s} for j, roots in r.roots.items() for s in roots]
    _write_csv(out / "fig5_conjugate.csv", ["geodesic", "t", "s_root"], rows)
    conjugate_figure(
        {"arrays": r.arrays, "roots": r.roots},
        0.1,
        out / "fig5_conjugate.png",
        TITLES["fig5"].format(geodesics=r.conjugate.geodesics_with_zero, min_s=r.conjugate.min_s),
    )
    return {"name": "fig5_conjugate", "png": str(out / "fig5_conjugate.png"), "csv": str(out / "fig5_conjugate.csv")}


def fig6(libs: Libs, out: Path, bar: Any) -> dict[str, str]:
    bar.set_postfix_str("fig6 striction curve")
    r = _run(libs, "hyperbolic", head=STRICTION_HEAD, params=[20.0])
    bar.update()
    arr = r.arrays
    i = 50
    names = ["jacobi", "metric", "ambient", "chart_vector"]
    rows = [
        {"t": float(arr["t"][j]), "K": float(arr["K"][j, i]), **{n: float(arr[f"kappa_{n}"][j, i]) for n in names}}
        for j in range(len(arr["t"]))
    ]
    _write_csv(out / "fig6_striction.csv", ["t", "K", *names], rows)
    striction_figure(
        arr,
        i,
        names,
        out / "fig6_striction.png",
        TITLES["fig6"],
    )
    return {"name": "fig6_striction", "png": str(out / "fig6_striction.png"), "csv": str(out / "fig6_striction.csv")}


def fig7(libs: Libs, out: Path, bar: Any) -> dict[str, str]:
    _folder, lib = libs["elliptic"]
    panels, rows = [], []
    heads = {
        "[0, 0, 1, 0]": (0.0, 0.0, 1.0, 0.0),
        "[−5, 0, cos(6/π), sin(6/π)]": (-5.0, 0.0, math.cos(6 / math.pi), math.sin(6 / math.pi)),
    }
    for label, head in heads.items():
        cfg = SwarmConfig(head=head, followers=3, d=0.1, ts=0.1, T=10.0, params=[20.0])
        bar.set_postfix_str(f"fig7 DMD {label}")
        runs = {data: run_control(lib, cfg, ControlConfig(data=data)) for data in ("original", "approximate")}
        bar.update()
        t, ideal = runs["original"].t, runs["original"].ideal
        series = {f"DMD, {data} data": runs[data].series["odmd"] for data in runs}
        panels.append((label, t, ideal, series))
        for j in range(len(t)):
            rows.append(
                {
                    "head": label,
                    "t": float(t[j]),
                    "ideal_v1": ideal[j, 0],
                    "ideal_v2": ideal[j, 1],
                    **{f"{d}_v{c + 1}": float(runs[d].series["odmd"][j, c]) for d in runs for c in (0, 1)},
                }
            )
    fields = ["head", "t", "ideal_v1", "ideal_v2", "original_v1", "original_v2", "approximate_v1", "approximate_v2"]
    _write_csv(out / "fig7_dmd_velocity.csv", fields, rows)
    dmd_figure(
        panels,
        out / "fig7_dmd_velocity.png",
        TITLES["fig7"],
    )
    return {
        "name": "fig7_dmd_velocity",
        "png": str(out / "fig7_dmd_velocity.png"),
        "csv": str(out / "fig7_dmd_velocity.csv"),
    }


def fig8(libs: Libs, out: Path, bar: Any, workers: int, scheduler: str | None) -> dict[str, str]:
    """Fig. 8 (geoswarm's, not the paper's): the curvature map of sincos, a = 2, on x, y ∈ [−4, 4] from the
    planned passes (20 followers a side, d = t_s = 0.1), against the mesh angle defect (docs/maps.md)."""
    from geoswarm.runtime.maps import MapConfig, Region, curvature_map

    bar.set_postfix_str("fig8 curvature map")
    cfg = MapConfig(region=Region(-4.0, 4.0, -4.0, 4.0), followers=20, d=0.1, ts=0.1, params=[2.0])
    work = out / ".work" / "fig8"
    summary = curvature_map(libs["sincos"][0], cfg, work, workers=workers, scheduler=scheduler, progress=False)
    shutil.copyfile(work / "map.png", out / "fig8_curvature_map.png")
    if summary.errors is None:
        raise SimulationError(f"fig8: {summary.error}")
    methods = {**summary.errors.estimators, "mesh": summary.errors.mesh}
    rows = [{"method": name, **{k: getattr(st, k) for k in MAP_FIELDS[1:]}} for name, st in methods.items()]
    _write_csv(out / "fig8_curvature_map.csv", MAP_FIELDS, rows)
    bar.update()
    return {
        "name": "fig8_curvature_map",
        "png": str(out / "fig8_curvature_map.png"),
        "csv": str(out / "fig8_curvature_map.csv"),
    }


MAP_FIELDS = ["method", "median_scaled_pct", "p90_scaled_pct", "coverage", "points"]


def fig9(libs: Libs, out: Path, bar: Any, workers: int, scheduler: str | None) -> dict[str, str]:
    """Fig. 9: error against position noise on the paper case (sincos a = 2), both noise models."""
    from .noise import FIELDS, noise_figure, noise_rows

    bar.set_postfix_str("fig9 error against noise")
    exact = _run(libs, "sincos", params=[2.0])
    kept = np.isfinite(exact.arrays["kappa_metric_signed"])
    K_median = float(np.median(np.abs(exact.arrays["K"][kept])))
    fixed = {"head": list(PAPER_HEAD), "followers": 100, "d": 0.1, "ts": 0.1, "T": 10.0, "a": 2.0}
    rows = noise_rows(libs["sincos"][1], fixed, K_median, workers, scheduler)
    bar.update()
    _write_csv(out / "fig9_noise.csv", FIELDS, rows)
    noise_figure(
        rows,
        out / "fig9_noise.png",
        TITLES["fig9"],
    )
    return {"name": "fig9_noise", "png": str(out / "fig9_noise.png"), "csv": str(out / "fig9_noise.csv")}


def is_figures_folder(path: Path) -> bool:
    """True when ``path`` holds the ``figures.json`` index that ``geoswarm figures`` writes."""
    try:
        return "figures" in json.loads((path / INDEX).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, TypeError):
        return False


@dataclass(frozen=True)
class FiguresIndex:
    """The figures written, each ``{"name", "png", "csv"}`` (paths in the output folder)."""

    figures: tuple[dict[str, str], ...]

    def to_json(self) -> dict[str, Any]:
        """``figures.json`` and the ``figures --json`` record: ``{"figures": [...]}``."""
        return {"figures": [dict(f) for f in self.figures]}


def make_figures(
    out: str | Path, progress: bool = True, force: bool = False, workers: int = 0, scheduler: str | None = None
) -> FiguresIndex:
    """Regenerate every figure into ``out``; returns the index of the figures. On local ``workers`` (0: in
    this process) every figure is a job of its own (:mod:`.jobs`); with a ``scheduler``, the figures are
    made here and the runs of Figs. 3–4, 8 and 9 go to that cluster.

    The working copies of the generated folders live inside the temporary
    output folder, so a killed run leaves nothing elsewhere.
    """
    from .jobs import ORDER, make_one, on_workers

    out = Path(out)
    total = 1 + 3 * 4 * 2 + 3 * 4 * 3 + 2 + 2 + 1 + 1
    with (
        atomic_output(out, is_figures_folder, "a geoswarm figures folder", force=force) as tmp,
        progress_bar(total, "figures", progress) as bar,
    ):
        work = tmp / ".work"
        work.mkdir()
        libs = _golden(work)
        if workers != 0 and scheduler is None:  # local workers: whole figures on them, longest first
            figs = on_workers(libs, tmp, work, bar, workers)
        else:  # here, or here with the runs on the running cluster
            figs = [make_one(name, libs, tmp, bar, workers, scheduler) for name in ORDER]
        figs = [{k: (str(out / Path(v).name) if k != "name" else v) for k, v in f.items()} for f in figs]
        shutil.rmtree(work)
        index = FiguresIndex(tuple(figs))
        (tmp / INDEX).write_text(dumps(index.to_json()), encoding="utf-8")
    return index
