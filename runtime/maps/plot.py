"""``map.png``: two rows over the region, each with its colour bars underneath. Top: exact K | the swarm's map
| the mesh angle defect | the jet's map, on K's colour scale. Bottom: the swarm's and the jet's signed error,
each on a colour scale of its own, then the jet's |κ̂ − K| and its error bar E on one logarithmic scale."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from geoswarm.runtime.plots import SUPTITLE_PT, TICK_PT, print_figure, save

from .config import JET, MapConfig
from .results import MapErrors

if TYPE_CHECKING:
    from matplotlib.colors import LogNorm
    from matplotlib.figure import Figure


def map_title(name: str, expression: str, cfg: MapConfig, param_names: list[str]) -> str:
    """The title of ``map.png``: the potential and the parameters of the map (its runtime parameters, the
    region, the lattice of each pass, the passes, the noise and the grid)."""
    r = cfg.region
    values = ", ".join(f"{n} = {v:g}" for n, v in zip(param_names, cfg.params, strict=False))
    passes = "planned passes" if cfg.passes is None else f"{cfg.passes} passes a side"
    noise = f"σ = {cfg.noise_pos:g}" + ("" if cfg.noise_height is None else f", σ_h = {cfg.noise_height:g}")
    return (
        f"{name}: {expression}"
        + (f", {values}" if values else "")
        + f" on [{r.x0:g}, {r.x1:g}] × [{r.y0:g}, {r.y1:g}]\n"
        f"{passes}, N = {cfg.followers} a side, d = {cfg.d:g}, t_s = {cfg.ts:g}, {noise}, "
        f"{cfg.grid}² cells ({cfg.method})"
    )


def map_figure(arrays: dict[str, np.ndarray], estimator: str, path: Path, title: str, errors: MapErrors) -> Figure:
    """Eight panels; uncovered cells are blank. The error bar's panel shares its scale with the jet's actual
    error, so a calibrated bar looks like the error beside it."""
    x, y, K = arrays["x"], arrays["y"], arrays["K"]
    kmax = float(np.max(np.abs(K)))
    extent = (x[0] - (x[1] - x[0]) / 2, x[-1] + (x[1] - x[0]) / 2, y[0] - (y[1] - y[0]) / 2, y[-1] + (y[1] - y[0]) / 2)
    est, jet, mesh = errors.estimators[estimator], errors.estimators[JET], errors.mesh
    signed = [
        ("exact K\n(generated code)", arrays["K"]),
        (f"swarm, {estimator}\nmedian {_pct(est.median_scaled_pct)}", arrays[f"K_{estimator}"]),
        (f"mesh angle defect\nmedian {_pct(mesh.median_scaled_pct)}", arrays["K_mesh"]),
        (f"jet, pooled samples\nmedian {_pct(jet.median_scaled_pct)}", arrays[f"K_{JET}"]),
    ]
    errs = [(f"{estimator} − exact", arrays[f"K_{estimator}"] - K), ("jet − exact", arrays[f"K_{JET}"] - K)]
    scaled = 100 * np.abs(arrays[f"K_{JET}"] - K) / kmax
    bar = 100 * arrays[f"E_{JET}"] / kmax
    calibration = "" if jet.calibration is None else f"\n{100 * jet.calibration:.1f} % within 2E"
    logs = [
        (f"|jet − exact|\nmedian {_num(jet.median_scaled_pct)}", scaled),
        (f"jet's error bar E\nmedian {_num(jet.error_bar_median)}{calibration}", bar),
    ]
    fig = print_figure(6.2)
    axes = fig.subplots(2, 4, sharex=True, sharey=True)
    show: dict[str, Any] = {"origin": "lower", "extent": extent, "interpolation": "nearest"}
    for ax, (label, data) in zip(axes[0], signed, strict=True):
        im = ax.imshow(data, cmap="RdBu_r", vmin=-kmax, vmax=kmax, **show)
        ax.set_title(label)
    _bar(fig, im, axes[0], "K, on every panel of this row")
    for ax, (label, data) in zip(axes[1, :2], errs, strict=True):
        lim = _limit(data)
        p = int(np.floor(np.log10(lim)))  # in the bar's label: an offset text would crowd it
        image = ax.imshow(data / 10.0**p, cmap="PuOr_r", vmin=-lim / 10.0**p, vmax=lim / 10.0**p, **show)
        _bar(fig, image, [ax], f"error, × 1e{p}")
        ax.set_title(label)
    norm = _log_norm(scaled, bar)
    floor = float(norm.vmin or 0.0)  # zeros (an exact cell) show at the scale's foot, not blank
    for ax, (label, data) in zip(axes[1, 2:], logs, strict=True):
        shown = np.where(np.isfinite(data), np.maximum(data, floor), np.nan)
        lo = ax.imshow(shown, cmap="viridis", norm=norm, **show)
        ax.set_title(label)
    _bar(fig, lo, axes[1, 2:], "% of max|K| (both panels)")
    for ax in axes[1]:
        ax.set_xlabel("x (chart units)")
    for ax in axes[:, 0]:
        ax.set_ylabel("y (chart units)")
    for ax in axes.ravel():
        ax.label_outer()
    fig.suptitle(f"{title}\ncoverage {100 * errors.coverage:.1f} %  (blank: not covered)", fontsize=SUPTITLE_PT)
    return save(fig, path)


def _bar(fig: Figure, image: Any, axes: Any, label: str) -> None:
    """A horizontal colour bar under ``axes`` with few ticks (a narrow bar crowds its labels otherwise)."""
    from matplotlib.ticker import LogLocator, MaxNLocator

    cb = fig.colorbar(image, ax=list(np.ravel(axes)), location="bottom", shrink=0.9, aspect=30, pad=0.02)
    if image.norm.__class__.__name__ == "LogNorm":
        cb.ax.xaxis.set_major_locator(LogLocator(numticks=4))
    else:
        cb.ax.xaxis.set_major_locator(MaxNLocator(3, symmetric=True))
    cb.ax.tick_params(labelsize=TICK_PT)
    cb.set_label(label, fontsize=TICK_PT)


def _limit(error: np.ndarray) -> float:
    """The symmetric colour limit of a signed error: the 99th percentile of |error| (a few cells at K's zero
    crossing would otherwise wash the rest out)."""
    e = np.abs(error[np.isfinite(error)])
    lim = float(np.percentile(e, 99)) if e.size else 0.0
    return lim if lim > 0 else 1.0


def _pct(value: float | None) -> str:
    """A scaled error for a title."""
    return "—" if value is None else f"{value:.2g} % of max|K|"


def _num(value: float | None) -> str:
    """A number for a title."""
    return "—" if value is None else f"{value:.2g} %"


def _log_norm(*data: np.ndarray) -> LogNorm:
    """One logarithmic scale over the finite positive values of every array: their 1st to 99.9th
    percentiles (a cell at K's zero would otherwise stretch it over decades of nothing)."""
    from matplotlib.colors import LogNorm

    values = np.concatenate([d[np.isfinite(d) & (d > 0)] for d in data])
    if not values.size:
        return LogNorm(vmin=1e-6, vmax=1.0)
    lo, hi = np.percentile(values, [1, 99.9])
    return LogNorm(vmin=float(lo), vmax=float(max(hi, lo * 10)))
