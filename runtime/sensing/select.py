"""The choice of the jet's radius R and degree D from the declared noise: the candidate with the least predicted
bias² + variance over a sample of the query points (docs/sensing.md)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .fit import n_terms

LADDER = 2.0 ** (np.arange(3, 11) / 2)  # radii in units of the sample spacing: 2.8 … 32, steps of √2
PROBES = 64  # query points the choice is made on
TRIM = 0.8  # the predicted MSE is averaged over the 80 % of probes with the smallest variance (not the edges)


@dataclass(frozen=True)
class Choice:
    """The chosen radius and degree, and every candidate's predicted MSE (NaN where it has too few samples)."""

    radius: float
    degree: int
    radii: np.ndarray
    degrees: tuple[int, ...]
    mse: np.ndarray


def spacing(samples: np.ndarray, chart: bool) -> float:
    """The median distance from a sample to its nearest neighbour (in (x, y) for chart queries), from at most
    2000 evenly strided samples."""
    pts = samples[:, :2] if chart else samples
    probe = pts[:: max(1, len(pts) // 2000)]
    d = cKDTree(pts).query(probe, k=2)[0][:, 1]
    return float(np.median(d[d > 0])) if np.any(d > 0) else 1.0


def predicted_mse(K: np.ndarray, bias: np.ndarray, var: np.ndarray, var_bias: np.ndarray) -> float:
    """Mean predicted bias² + variance over the probes, the mean bias² unbiased for its own noise (the mean of
    b̂² − Var b̂, floored at 0, so that a noise-dominated bias estimate does not pass for bias), over the TRIM
    share of probes with the smallest variance (edge points, with half a ball, would otherwise decide for the
    interior)."""
    ok = np.isfinite(K) & np.isfinite(var) & np.isfinite(bias)
    if ok.sum() < max(4, 0.5 * len(K)):
        return float("nan")
    keep = var[ok] <= np.quantile(var[ok], TRIM)
    b2 = max(float(np.mean((bias[ok] ** 2 - var_bias[ok])[keep])), 0.0)
    return b2 + float(np.mean(var[ok][keep]))


def probes(n_queries: int) -> np.ndarray:
    """At most PROBES query rows, evenly strided."""
    return np.unique(np.linspace(0, n_queries - 1, min(PROBES, n_queries)).astype(int))


def usable(R: float, h: float, degree: int, n_samples: int) -> bool:
    """Whether a ball of radius R of a regular sampling at spacing h holds twice the terms of the bias jet
    (degree + 2), and no more than a quarter of all samples (a ball wider than that is mostly the edge of the
    sampled patch, where the bias estimate is weakest)."""
    area = np.pi * (R / h) ** 2
    return bool(2 * n_terms(degree + 2) <= area <= n_samples / 4)
