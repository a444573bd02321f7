"""The choice of the jet's radius R and degree D from the declared noise: the candidate with the least predicted
bias² + variance over a sample of the query points (docs/sensing.md)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .fit import n_terms

LADDER = 2.0 ** (np.arange(3, 13) / 2)  # radii in units of the sample spacing: 2.8 … 64, steps of √2
PROBES = 64  # query points the choice is made on
TRIM = 0.8  # the predicted MSE is averaged over the 80 % of probes with the smallest variance (not the edges)


@dataclass(frozen=True)
class Choice:
    """The chosen radius and degree, every candidate's predicted MSE (NaN where it has too few samples), and
    the chosen one's predicted bias² (``bias2``) and variance (``var``)."""

    radius: float
    degree: int
    radii: np.ndarray
    degrees: tuple[int, ...]
    mse: np.ndarray
    bias2: float = float("nan")
    var: float = float("nan")


def spacing(samples: np.ndarray, chart: bool) -> float:
    """The mean spacing 1/√ρ of the samples (in (x, y) for chart queries), ρ the median number of samples per
    unit area in discs of ten nearest-neighbour distances around at most 2000 evenly strided samples: pooled
    passes that overlap have close pairs, and the nearest distance alone would read them as a fine sampling."""
    from scipy.spatial import cKDTree  # SciPy's import costs more than a small run; the lattice jet never calls this

    pts = samples[:, :2] if chart else samples
    probe = pts[:: max(1, len(pts) // 2000)]
    tree = cKDTree(pts)
    d = tree.query(probe, k=2)[0][:, 1]
    r0 = 10 * float(np.median(d[d > 0])) if np.any(d > 0) else 1.0
    rho = float(np.median(tree.query_ball_point(probe, r0, return_length=True))) / (np.pi * r0**2)
    return 1.0 / np.sqrt(rho) if rho > 0 else r0


def predicted_mse(K: np.ndarray, bias: np.ndarray, var: np.ndarray, var_bias: np.ndarray) -> tuple[float, float]:
    """Mean predicted bias² and variance over the probes (their sum is the MSE). The mean bias² is unbiased
    for its own noise (the mean of b̂² − Var b̂, floored at 0, so that a noise-dominated bias estimate does
    not pass for bias); both are averaged over the TRIM share of probes with the smallest variance (edge
    points, with half a ball, would otherwise decide for the interior)."""
    ok = np.isfinite(K) & np.isfinite(var) & np.isfinite(bias)
    if ok.sum() < max(4, 0.5 * len(K)):
        return float("nan"), float("nan")
    keep = var[ok] <= np.quantile(var[ok], TRIM)
    b2 = max(float(np.mean((bias[ok] ** 2 - var_bias[ok])[keep])), 0.0)
    return b2, float(np.mean(var[ok][keep]))


def probes(n_queries: int) -> np.ndarray:
    """At most PROBES query rows, evenly strided."""
    return np.unique(np.linspace(0, n_queries - 1, min(PROBES, n_queries)).astype(int))


def usable(R: float, h: float, degree: int, n_samples: int) -> bool:
    """Whether a ball of radius R of a regular sampling at spacing h holds twice the terms of the bias jet
    (degree + 2), and no more than a quarter of all samples (a ball wider than that is mostly the edge of the
    sampled patch, where the bias estimate is weakest)."""
    area = np.pi * (R / h) ** 2
    return bool(2 * n_terms(degree + 2) <= area <= n_samples / 4)
