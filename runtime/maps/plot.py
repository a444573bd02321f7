"""``map.png``: two rows over the region. Top: exact K | the swarm's map | the mesh angle defect | the jet's
map, in K's colour scale. Bottom: the swarm's and the jet's error (× a power of ten, K's scale), then the jet's
|κ̂ − K| and its error bar E on one logarithmic scale of their own."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .config import JET
from .results import MapErrors

if TYPE_CHECKING:
    from matplotlib.colors import LogNorm


def map_figure(arrays: dict[str, np.ndarray], estimator: str, path: Path, title: str, errors: MapErrors) -> None:
    """Eight panels; uncovered cells are blank. The error bar's panel shares its scale with the jet's actual
    error, so a calibrated bar looks like the error beside it."""
    from matplotlib.figure import Figure

    x, y, K = arrays["x"], arrays["y"], arrays["K"]
    kmax = float(np.max(np.abs(K)))
    extent = (x[0] - (x[1] - x[0]) / 2, x[-1] + (x[1] - x[0]) / 2, y[0] - (y[1] - y[0]) / 2, y[-1] + (y[1] - y[0]) / 2)
    est, jet, mesh = errors.estimators[estimator], errors.estimators[JET], errors.mesh
    error, jet_error = arrays[f"K_{estimator}"] - K, arrays[f"K_{JET}"] - K
    gain, jet_gain = _gain(error, kmax), _gain(jet_error, kmax)
    signed = [
        ("exact K\n(generated code)", K),
        (f"swarm, {estimator}\nmedian error {_pct(est.median_scaled_pct)}", arrays[f"K_{estimator}"]),
        (f"mesh angle defect\nmedian error {_pct(mesh.median_scaled_pct)}", arrays["K_mesh"]),
        (f"jet, pooled samples\nmedian error {_pct(jet.median_scaled_pct)}", arrays[f"K_{JET}"]),
        (f"({estimator} − exact) × {gain:g}", gain * error),
        (f"(jet − exact) × {jet_gain:g}", jet_gain * jet_error),
    ]
    scaled = 100 * np.abs(jet_error) / kmax
    bar = 100 * arrays[f"E_{JET}"] / kmax
    calibration = "" if jet.calibration is None else f", {100 * jet.calibration:.1f} % within 2E"
    logs = [
        (f"|jet − exact|, % of max|K|\nmedian {_num(jet.median_scaled_pct)}", scaled),
        (f"jet's error bar E, % of max|K|\nmedian {_num(jet.error_bar_median)}{calibration}", bar),
    ]
    fig = Figure(figsize=(15, 8.2))
    grid = fig.add_gridspec(2, 5, width_ratios=[1, 1, 1, 1, 0.05], left=0.045, right=0.95, top=0.88, bottom=0.06)
    grid.update(wspace=0.12, hspace=0.3)
    axes = np.array([[fig.add_subplot(grid[r, c]) for c in range(4)] for r in range(2)])
    flat = list(axes.ravel())
    for ax, (label, data) in zip(flat[:6], signed, strict=True):
        im = ax.imshow(data, origin="lower", extent=extent, cmap="RdBu_r", vmin=-kmax, vmax=kmax)
        ax.set_title(label, fontsize=10)
    fig.colorbar(im, cax=fig.add_subplot(grid[0, 4]), label="K (errors × their factor)")
    norm = _log_norm(scaled, bar)
    floor = float(norm.vmin or 0.0)  # zeros (an exact cell) show at the scale's foot, not blank
    for ax, (label, data) in zip(flat[6:], logs, strict=True):
        shown = np.where(np.isfinite(data), np.maximum(data, floor), np.nan)
        lo = ax.imshow(shown, origin="lower", extent=extent, cmap="viridis", norm=norm)
        ax.set_title(label, fontsize=10)
    fig.colorbar(lo, cax=fig.add_subplot(grid[1, 4]), label="% of max|K|")
    for ax in axes[1]:
        ax.set_xlabel("x")
    for ax in axes[:, 0]:
        ax.set_ylabel("y")
    for ax in flat:
        ax.label_outer()
    fig.suptitle(f"{title}   coverage {100 * errors.coverage:.1f} %   (blank: not covered)", fontsize=11)
    fig.savefig(path, dpi=90)


def _pct(value: float | None) -> str:
    """A scaled error for a title."""
    return "—" if value is None else f"{value:.2g} % of max|K|"


def _num(value: float | None) -> str:
    """A number for a title."""
    return "—" if value is None else f"{value:.2g}"


def _log_norm(*data: np.ndarray) -> LogNorm:
    """One logarithmic scale over the finite positive values of every array: their 1st to 99.9th
    percentiles (a cell at K's zero would otherwise stretch it over decades of nothing)."""
    from matplotlib.colors import LogNorm

    values = np.concatenate([d[np.isfinite(d) & (d > 0)] for d in data])
    if not values.size:
        return LogNorm(vmin=1e-6, vmax=1.0)
    lo, hi = np.percentile(values, [1, 99.9])
    return LogNorm(vmin=float(lo), vmax=float(max(hi, lo * 10)))


def _gain(error: np.ndarray, kmax: float) -> float:
    """A power of ten that brings the error's 99th percentile to the colour scale of K (so that one scale
    serves the signed panels and the error still shows)."""
    e = np.abs(error[np.isfinite(error)])
    if not e.size or np.percentile(e, 99) == 0:
        return 1.0
    return float(10 ** max(0, np.floor(np.log10(kmax / np.percentile(e, 99)))))
