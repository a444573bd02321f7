"""Drawing for people: a run's formation, error bars, conjugate points, striction, DMD velocities.

Only NumPy arrays in, PNG files out, through matplotlib's object API
(``Figure`` with its own Agg canvas): no pyplot state, no global backend
switch, safe in threads and in a user's own matplotlib session.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle


def _formation_axes(ax: Any, arrays: dict[str, np.ndarray], every: int | None = None, cbar: bool = True) -> Any:
    x, K = arrays["x"], arrays["K"]
    T = x.shape[0]
    every = every or max(1, T // 10)
    lim = max(np.nanmax(np.abs(K)), 1e-12)
    ax.add_collection(LineCollection(list(x[::every]), colors="0.75", linewidths=0.6, zorder=1))
    tracks = np.unique(np.linspace(1, x.shape[1] - 1, 5).astype(int))
    for k, i in enumerate(tracks):
        ax.plot(
            x[:, i, 0],
            x[:, i, 1],
            color="tab:green",
            lw=0.8,
            alpha=0.7,
            zorder=1,
            label="follower trajectories (integral curves of S)" if k == 0 else None,
        )
    sc = ax.scatter(
        x[::every, 1:, 0],
        x[::every, 1:, 1],
        c=K[::every, 1:],
        cmap="coolwarm",
        vmin=-lim,
        vmax=lim,
        s=4,
        zorder=2,
        label="followers (colour: exact K)",
    )
    ax.plot(x[:, 0, 0], x[:, 0, 1], "k-", lw=2, zorder=3, label="head geodesic h(t)")
    ax.plot(x[0, 0, 0], x[0, 0, 1], "ko", ms=6, zorder=4)
    ax.set_xlabel("x₁ (chart)")
    ax.set_ylabel("x₂ (chart)")
    ax.set_aspect("equal", adjustable="datalim")
    if cbar:
        ax.figure.colorbar(sc, ax=ax, label="Gaussian curvature K")
    return sc


def formation_figure(arrays: dict[str, np.ndarray], path: Path, title: str = "") -> None:
    """Chart view of the lattice: head path, orthogonal geodesics every ~T/10, followers coloured by K.

    Drawn on every ``simulate``, so it is kept cheap: fixed margins and legend place (``tight_layout`` and
    ``loc="best"`` measure every artist, which cost more than the run itself).
    """
    fig = Figure(figsize=(8, 6.5))
    fig.subplots_adjust(left=0.09, right=0.97, bottom=0.08, top=0.94)
    ax = fig.subplots()
    _formation_axes(ax, arrays)
    ax.set_title(title or "swarm formation", fontsize=10)
    ax.legend(loc="upper left", fontsize=8, framealpha=0.8)
    fig.savefig(path, dpi=100)


def error_bars(rows: list[dict[str, Any]], path: Path, group: str, title: str) -> None:
    """Figs. 3–4: median percentage error with p90 whiskers and mean marker, per potential and estimator."""
    potentials = sorted({r["potential"] for r in rows})
    estimators = ["metric", "metric4", "chart"]
    groups = sorted({(r["a"], r[group]) for r in rows})
    panel = max(5.0, 0.55 * len(groups))
    fig = Figure(figsize=(panel * len(potentials), 4.8))
    axes = fig.subplots(1, len(potentials), squeeze=False)
    width = 0.8 / len(estimators)
    for ax, pot in zip(axes[0], potentials, strict=True):
        for k, est in enumerate(estimators):
            sel = [
                next(
                    (r for r in rows if r["potential"] == pot and (r["a"], r[group]) == g and r["estimator"] == est),
                    None,
                )
                for g in groups
            ]
            pos = np.arange(len(groups)) + (k - 1) * width
            med = [r["median_pct"] if r and r["median_pct"] is not None else np.nan for r in sel]
            p90 = [r["p90_pct"] if r and r["p90_pct"] is not None else np.nan for r in sel]
            mean = [r["mean_pct"] if r and r["mean_pct"] is not None else np.nan for r in sel]
            ax.bar(pos, med, width, label=f"{est} (median)", alpha=0.8)
            ax.errorbar(pos, med, yerr=[np.zeros(len(med)), np.subtract(p90, med)], fmt="none", ecolor="k", lw=0.8)
            ax.plot(pos, mean, "ks", ms=3)
        ax.set_xticks(np.arange(len(groups)))
        ax.set_xticklabels([f"a={a:g}\n{group}={v:g}" for a, v in groups], fontsize=7)
        ax.set_yscale("log")
        ax.set_ylabel("curvature error (%)")
        ax.set_title(pot)
        ax.grid(axis="y", alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(
        handles,
        labels,
        loc="lower center",
        ncol=len(estimators),
        fontsize=9,
        title="bar: median, whisker: p90, ■: mean (log scale)",
        title_fontsize=8,
    )
    fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    fig.savefig(path, dpi=110)


def _root_points(arrays: dict[str, np.ndarray], roots: dict[str, list[float]], d: float) -> np.ndarray:
    """Chart positions of the zeros of J, interpolated between the bracketing agents."""
    pts = []
    for j, ss in roots.items():
        for s in ss:
            i, frac = int(s // d), (s % d) / d
            x = arrays["x"][int(j)]
            pts.append(x[i] + frac * (x[min(i + 1, x.shape[0] - 1)] - x[i]))
    return np.array(pts).reshape(-1, 2)


def conjugate_figure(result: dict[str, Any], d: float, path: Path, title: str) -> None:
    """Formation with the zeros of J marked, an enlargement around the first one, and J(s) per geodesic."""
    arrays, roots = result["arrays"], result["roots"]
    pts = _root_points(arrays, roots, d)
    fig = Figure(figsize=(18, 6))
    ax, ins, axj = fig.subplots(1, 3, gridspec_kw={"width_ratios": [1.25, 1, 1]})
    _formation_axes(ax, arrays)
    _formation_axes(ins, arrays, every=1, cbar=False)
    if len(pts):
        for a_ in (ax, ins):
            a_.plot(pts[:, 0], pts[:, 1], "x", color="magenta", ms=7, mew=2, label="conjugate point (J = 0)", zorder=5)
        c, r = pts.mean(axis=0), max(0.5, float(np.ptp(pts, axis=0).max()) * 0.75)
        ins.set_xlim(c[0] - r, c[0] + r)
        ins.set_ylim(c[1] - r, c[1] + r)
        ins.set_aspect("equal", adjustable="box")
        ax.add_patch(Rectangle((c[0] - r, c[1] - r), 2 * r, 2 * r, fill=False, ec="magenta", lw=1.5))
    ins.set_title("enlargement of the magenta box (every communication time)", fontsize=10)
    ax.legend(loc="lower right", fontsize=8)
    s = np.arange(arrays["J"].shape[1]) * d
    for j in roots:
        axj.plot(s, arrays["J"][int(j)], lw=0.8)
    if not roots:
        axj.plot(s, arrays["J"][0], lw=0.8)
    axj.axhline(0, color="k", lw=0.8)
    axj.set_xlabel("arclength s along the orthogonal geodesic")
    axj.set_ylabel("Jacobi field J(s) = g(J, e)")
    axj.set_title("J along the geodesics that reach a zero", fontsize=10)
    axj.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def striction_figure(arrays: dict[str, np.ndarray], agent: int, names: list[str], path: Path, title: str) -> None:
    """Left: the formation; right: estimates of follower ``agent`` over time against the exact K."""
    fig = Figure(figsize=(13, 5.5))
    ax, axk = fig.subplots(1, 2)
    _formation_axes(ax, arrays)
    ax.plot(arrays["x"][:, agent, 0], arrays["x"][:, agent, 1], color="orange", lw=2, label=f"follower {agent}")
    ax.legend(loc="best", fontsize=8)
    t = arrays["t"]
    axk.plot(t, arrays["K"][:, agent], "k-", lw=3, alpha=0.4, label="exact K (generated code)")
    styles = {"jacobi": "--", "metric": ":", "ambient": "-.", "chart_vector": "-"}
    for n in names:
        axk.plot(t, arrays[f"kappa_{n}"][:, agent], styles.get(n, "-"), lw=1.4, label=f"κ {n}")
    axk.set_xlabel("time t")
    axk.set_ylabel(f"curvature at follower {agent}")
    axk.set_title("chart_vector reads 0 on the striction curve; metric-based estimators track K", fontsize=10)
    axk.legend(fontsize=8)
    axk.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def velocity_panel(
    axes: Any, t: np.ndarray, ideal: np.ndarray, series: dict[str, np.ndarray], label_prefix: str = ""
) -> None:
    """Two stacked axes (v₁, v₂) of a follower's chart velocity: ideal lattice vs predictions."""
    styles = ["--", ":", "-.", (0, (3, 1, 1, 1))]
    for c, ax in enumerate(axes):
        ax.plot(t, ideal[:, c], "k-", lw=3, alpha=0.35, label="ideal lattice velocity")
        for k, (name, y) in enumerate(series.items()):
            ax.plot(t, y[:, c], linestyle=styles[k % len(styles)], lw=1.3, label=f"{label_prefix}{name}")
        ax.set_ylabel(f"v{'₁₂'[c]} (chart)")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time t")


def velocity_figure(t: np.ndarray, ideal: np.ndarray, series: dict[str, np.ndarray], path: Path, title: str) -> None:
    """Velocity of the first follower: ideal vs each predictor (one-step predictions)."""
    fig = Figure(figsize=(9, 6))
    axes = fig.subplots(2, 1, sharex=True)
    velocity_panel(axes, t, ideal, series)
    axes[0].legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def dmd_figure(panels: list[Any], path: Path, title: str) -> None:
    """Fig. 7: one column per head IC, rows v₁ and v₂: ideal vs DMD with original and approximate data."""
    fig = Figure(figsize=(6.5 * len(panels), 6))
    axes = fig.subplots(2, len(panels), sharex=True, squeeze=False)
    for col, (label, t, ideal, series) in enumerate(panels):
        velocity_panel(axes[:, col], t, ideal, series)
        axes[0, col].set_title(f"head {label}", fontsize=10)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
