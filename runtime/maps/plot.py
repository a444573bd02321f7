"""``map.png``: exact K | the swarm's map | the mesh angle defect | the swarm's error, in one colour scale."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .results import MapErrors


def map_figure(arrays: dict[str, np.ndarray], estimator: str, path: Path, title: str, errors: MapErrors) -> None:
    """Four panels over the region; uncovered cells are blank; the error panel is κ̂ − K on the same scale."""
    from matplotlib.figure import Figure

    x, y, K = arrays["x"], arrays["y"], arrays["K"]
    kmax = float(np.max(np.abs(K)))
    extent = (x[0] - (x[1] - x[0]) / 2, x[-1] + (x[1] - x[0]) / 2, y[0] - (y[1] - y[0]) / 2, y[-1] + (y[1] - y[0]) / 2)
    est, mesh = errors.estimators[estimator], errors.mesh
    error = arrays[f"K_{estimator}"] - K
    gain = _gain(error, kmax)
    panels = [
        ("exact K\n(generated code)", K),
        (f"swarm, {estimator}\nmedian error {est.median_scaled_pct:.2g} % of max|K|", arrays[f"K_{estimator}"]),
        (f"mesh angle defect\nmedian error {mesh.median_scaled_pct:.2g} % of max|K|", arrays["K_mesh"]),
        (f"({estimator} − exact) × {gain:g}\n(blank: not covered)", gain * error),
    ]
    fig = Figure(figsize=(15, 4.4))
    fig.subplots_adjust(left=0.04, right=0.92, top=0.8, bottom=0.12, wspace=0.12)
    axes = fig.subplots(1, 4, sharey=True)
    for ax, (label, data) in zip(axes, panels, strict=True):
        im = ax.imshow(data, origin="lower", extent=extent, cmap="RdBu_r", vmin=-kmax, vmax=kmax)
        ax.set_title(label, fontsize=10)
        ax.set_xlabel("x")
    axes[0].set_ylabel("y")
    fig.colorbar(im, ax=list(axes), shrink=0.85, label="K")
    fig.suptitle(f"{title}   coverage {100 * errors.coverage:.1f} %", fontsize=11)
    fig.savefig(path, dpi=90)


def _gain(error: np.ndarray, kmax: float) -> float:
    """A power of ten that brings the error's 99th percentile to the colour scale of K (so that one scale
    serves all four panels and the error still shows)."""
    e = np.abs(error[np.isfinite(error)])
    if not e.size or np.percentile(e, 99) == 0:
        return 1.0
    return float(10 ** max(0, np.floor(np.log10(kmax / np.percentile(e, 99)))))
