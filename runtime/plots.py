"""Figures for people: the formation of one run, and the paper's figures (with their CSV)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _formation_axes(ax, arrays: dict, every: int | None = None, cbar=True):
    x, K = arrays["x"], arrays["K"]
    T = x.shape[0]
    every = every or max(1, T // 10)
    lim = max(np.nanmax(np.abs(K)), 1e-12)
    for j in range(0, T, every):
        ax.plot(x[j, :, 0], x[j, :, 1], color="0.75", lw=0.6, zorder=1)
    tracks = np.unique(np.linspace(1, x.shape[1] - 1, 5).astype(int))
    for k, i in enumerate(tracks):
        ax.plot(x[:, i, 0], x[:, i, 1], color="tab:green", lw=0.8, alpha=0.7, zorder=1,
                label="follower trajectories (integral curves of S)" if k == 0 else None)
    sc = ax.scatter(x[::every, 1:, 0], x[::every, 1:, 1], c=K[::every, 1:], cmap="coolwarm", vmin=-lim, vmax=lim,
                    s=4, zorder=2, label="followers (colour: exact K)")
    ax.plot(x[:, 0, 0], x[:, 0, 1], "k-", lw=2, zorder=3, label="head geodesic h(t)")
    ax.plot(x[0, 0, 0], x[0, 0, 1], "ko", ms=6, zorder=4)
    ax.set_xlabel("x₁ (chart)")
    ax.set_ylabel("x₂ (chart)")
    ax.set_aspect("equal", adjustable="datalim")
    if cbar:
        plt.colorbar(sc, ax=ax, label="Gaussian curvature K")
    return sc


def formation_plot(arrays: dict, lat, path: Path, title: str = "") -> None:
    """Chart view of the lattice: head path, orthogonal geodesics every ~T/10, followers coloured by K."""
    fig, ax = plt.subplots(figsize=(7, 6))
    _formation_axes(ax, arrays)
    ax.set_title(title or "swarm formation")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def error_bars(rows: list[dict], path: Path, group: str, title: str) -> None:
    """Figs. 3–4: median percentage error with p90 whiskers and mean marker, per potential and estimator."""
    potentials = sorted({r["potential"] for r in rows})
    estimators = ["metric", "metric4", "chart"]
    groups = sorted({(r["a"], r[group]) for r in rows})
    fig, axes = plt.subplots(1, len(potentials), figsize=(5 * len(potentials), 4.5), squeeze=False)
    width = 0.8 / len(estimators)
    for ax, pot in zip(axes[0], potentials):
        for k, est in enumerate(estimators):
            sel = [next((r for r in rows if r["potential"] == pot and (r["a"], r[group]) == g
                         and r["estimator"] == est), None) for g in groups]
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
    axes[0][0].legend(fontsize=7, title="bar: median, whisker: p90, ■: mean", title_fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
