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


# The refinement of a map's choice (docs/sensing.md, "Refining R across radii"): the coarse choice's degree, on
# radii R0·2^(k/4) around its R0, on more probes, each with a ball of its own.
FINE = 2.0 ** (np.arange(-4, 4) / 4)  # 0.5 … 1.68 × the coarse radius, steps of 2^(1/4)
FINE_PROBES = 128
FINE_GAP = 2  # pairs of radii at least two fine steps (√2) apart estimate the bias


def bias_power(degree: int) -> int:
    """The power p of R in the leading bias of K from a degree-D jet on a ball symmetric about the point:
    the even terms of degree D + 2 (D even) or D + 1 (D odd) bias the second derivatives by O(R^p),
    p = 2⌊D/2⌋."""
    return 2 * (degree // 2)


def cross_radius_bias(radii: np.ndarray, K: np.ndarray, var: np.ndarray, power: int) -> float:
    """β² in the mean bias² β²·R^(2p) of K at the probes, from the jets of one degree at several radii
    (``K``, ``var`` [radii, probes], own balls, NaN where a ball is too small): for R_i < R_j the
    difference K_j − K_i is (b_j − b_i) plus noise of variance Var K_i − Var K_j (the larger ball's fit is
    the efficient one, so the difference is uncorrelated with it), and b_i = b_j·(R_i/R_j)^p. Each pair
    FINE_GAP or more steps apart gives mean (K_j − K_i)² − mean(Var K_i − Var K_j) over the probes fine at
    both, divided by (1 − (R_i/R_j)^p)²·R_j^(2p); β² is their mean, floored at 0. The noise enters as a
    difference of variances, which an own ball predicts well, and not as the D + 2 jet's bias estimate,
    whose own noise is 3–8 times Var K. The pairs are averaged weighted by their precision (the pairs of
    small balls, where the noise hides the bias, count little)."""
    est, weight = [], []
    for j in range(len(radii)):
        for i in range(j - FINE_GAP + 1):
            ok = np.isfinite(K[i]) & np.isfinite(K[j]) & np.isfinite(var[i]) & np.isfinite(var[j])
            if ok.sum() < 8:
                continue
            noise = float(np.mean(var[i, ok] - var[j, ok]))
            scale = (1.0 - (radii[i] / radii[j]) ** power) ** 2 * radii[j] ** (2 * power)
            est.append((float(np.mean((K[j, ok] - K[i, ok]) ** 2)) - noise) / scale)
            # the estimate's own noise: a mean of squared differences over n probes, √(2/n)·noise
            weight.append(ok.sum() * scale**2 / max(2 * noise**2, 1e-300))
    if not est:
        return float("nan")
    return max(float(np.average(est, weights=weight)), 0.0)
