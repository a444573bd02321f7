"""Fig. 9: curvature error against position noise σ for every estimator on the paper case, with each error
bar's prediction (docs/swarm.md, "Error against noise"). The runs go on the engine as Figs. 3–4's grid."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from geoswarm.codegen.errors import SimulationError
from geoswarm.runtime.backends import Backend
from geoswarm.runtime.plots import SUPTITLE_PT, legend_below, print_figure, save

SIGMAS = (0.0, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2)
MODELS = {"off-surface": None, "on-surface": 0.0}  # --noise-height: the height's noise (None: σ)
SHOWN = ("metric", "ambient", "chart", "metric4", "metric_lsq", "jet")
FIELDS = ["model", "sigma", "estimator", "median_pct", "p90_pct", "error_bar_median", "error_bar_pct", "calibration"]
ZERO_AT = 1e-7  # where σ = 0 sits on the log axis


def _runs(lib: Backend, fixed: dict[str, Any]) -> list[Any]:
    from geoswarm.runtime.engine import Run
    from geoswarm.runtime.sweep import COMMANDS

    simulate = COMMANDS["simulate"]
    runs = []
    for model, height in MODELS.items():
        for s in SIGMAS:
            if model == "on-surface" and s == 0:
                continue  # the same run as off-surface σ = 0
            params = {**fixed, "noise_pos": s, "noise_height": height}
            runs.append(Run(lib.handle, simulate.config(lib.manifest, params), (model, s)))
    return runs


def noise_rows(
    lib: Backend, fixed: dict[str, Any], K_median: float, workers: int = 0, scheduler: str | None = None
) -> list[dict[str, Any]]:
    """One row per (noise model, σ, estimator): the median and p90 relative error (%), the median error bar E,
    E as a percentage of the median |K| over the kept points (``K_median``, from the exact run) and the
    calibration; in the order of MODELS × SIGMAS × SHOWN, however the runs were spread."""
    from geoswarm.runtime.engine import execute
    from geoswarm.runtime.sweep import COMMANDS

    runs = _runs(lib, fixed)
    got: dict[tuple[str, float], Any] = {}
    with execute(runs, COMMANDS["simulate"].task, workers, scheduler, libs=[lib]) as done:
        for run, outcome in done:
            if outcome.value is None:
                raise SimulationError(f"fig9: {outcome.error}")
            got[run.tag] = outcome.value.estimators
    rows = []
    for run in runs:
        model, s = run.tag
        for name in SHOWN:
            st = got[run.tag][name]
            E = st.error_bar_median
            rows.append(
                {
                    "model": model,
                    "sigma": s,
                    "estimator": name,
                    "median_pct": st.median_pct,
                    "p90_pct": st.p90_pct,
                    "error_bar_median": E,
                    "error_bar_pct": None if E is None else 100 * E / K_median,
                    "calibration": st.calibration,
                }
            )
    return rows


MARKERS = ("o", "s", "^", "D", "v", "P")  # one per estimator of SHOWN: coinciding curves still show


def noise_figure(rows: list[dict[str, Any]], path: Path, title: str) -> Figure:
    """Median relative error (solid) and the median error bar E / median |K| (dashed, same colour) against σ,
    log–log, one panel per noise model; σ = 0 drawn at ZERO_AT."""
    models = list(dict.fromkeys(r["model"] for r in rows))
    fig = print_figure(4.2)
    axes = fig.subplots(1, len(models), squeeze=False, sharey=True)[0]
    colours = {n: f"C{k}" for k, n in enumerate(SHOWN)}
    for ax, model in zip(axes, models, strict=True):
        for k, name in enumerate(SHOWN):
            sel = [r for r in rows if r["estimator"] == name and (r["model"] == model or r["sigma"] == 0)]
            sel.sort(key=lambda r: r["sigma"])
            s = np.array([r["sigma"] or ZERO_AT for r in sel])
            med = np.array([np.nan if r["median_pct"] is None else r["median_pct"] for r in sel])
            z = 2 + len(SHOWN) - k  # the first on top: metric and ambient coincide at small σ
            ax.plot(
                s, med, "-", marker=MARKERS[k], mfc="none", color=colours[name], lw=1.1, ms=3.5, zorder=z, label=name
            )
            if any(r["error_bar_pct"] is not None for r in sel):
                bar = np.array([np.nan if r["error_bar_pct"] is None else r["error_bar_pct"] for r in sel])
                ax.plot(s, bar, "--", color=colours[name], lw=0.9, label=f"{name}: median E / median |K|")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ticks = [ZERO_AT, *SIGMAS[1:]]
        ax.set_xticks(ticks, ["0", *(f"{v:g}" for v in SIGMAS[1:])])
        ax.set_xlabel("position noise σ (chart units)")
        ax.set_title(f"{model} noise" + (" (height exact)" if model == "on-surface" else " (x, y and height)"))
        ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("median relative error |κ̂ − K| / |K| (%)")
    legend_below(fig, axes, ncol=4)
    fig.suptitle(title, fontsize=SUPTITLE_PT)
    return save(fig, path)
