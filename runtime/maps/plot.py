"""``map.png``: exact K | the swarm's map | the mesh angle defect | the swarm's error, in one colour scale."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def map_figure(arrays: dict[str, np.ndarray], estimator: str, path: Path, title: str, summary: dict[str, Any]) -> None:
    """Four panels over the region; uncovered cells are blank; the error panel is κ̂ − K on the same scale."""
    from matplotlib.figure import Figure

    x, y, K = arrays["x"], arrays["y"], arrays["K"]
    kmax = float(np.max(np.abs(K)))
    extent = (x[0] - (x[1] - x[0]) / 2, x[-1] + (x[1] - x[0]) / 2, y[0] - (y[1] - y[0]) / 2, y[-1] + (y[1] - y[0]) / 2)
    est, mesh = summary["estimators"][estimator], summary["mesh"]
    panels = [
        ("exact K (generated code)", K),
        (f"swarm, {estimator}: median {est['median_scaled_pct']:.2g} %", arrays[f"K_{estimator}"]),
        (f"mesh angle defect: median {mesh['median_scaled_pct']:.2g} %", arrays["K_mesh"]),
        (f"{estimator} − exact", arrays[f"K_{estimator}"] - K),
    ]
    fig = Figure(figsize=(16, 4.4))
    axes = fig.subplots(1, 4, sharey=True)
    for ax, (label, data) in zip(axes, panels, strict=True):
        im = ax.imshow(data, origin="lower", extent=extent, cmap="RdBu_r", vmin=-kmax, vmax=kmax)
        ax.set_title(label, fontsize=10)
        ax.set_xlabel("x")
    axes[0].set_ylabel("y")
    fig.colorbar(im, ax=list(axes), shrink=0.85, label="K (scaled errors are of max|K|)")
    fig.suptitle(f"{title}   coverage {100 * summary['coverage']:.1f} %", fontsize=11)
    fig.savefig(path, dpi=90)
