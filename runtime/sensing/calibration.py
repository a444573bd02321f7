"""How well an estimate and its error bar match the truth: errors and the calibration share."""

from __future__ import annotations

import numpy as np

from .jet import JetEstimate

K_FRACTION = 0.01  # points with |K| below 1 % of max|K| carry no relative error (as docs/swarm.md's rule iii)


def kept(estimate: JetEstimate, K_true: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Points with a finite estimate and error bar, |K| ≥ 1 % of max|K|, and inside ``mask`` when given."""
    K_true = np.asarray(K_true, dtype=float)
    ok = np.isfinite(estimate.K) & np.isfinite(estimate.E) & np.isfinite(K_true)
    ok &= np.abs(K_true) >= K_FRACTION * np.max(np.abs(K_true[np.isfinite(K_true)]), initial=0.0)
    return np.asarray(ok if mask is None else ok & mask)


def calibration(estimate: JetEstimate, K_true: np.ndarray, mask: np.ndarray | None = None) -> float:
    """The share of kept points (see :func:`kept`) with |κ̂ − K| ≤ 2E; about 0.95 for an honest error bar
    over Gaussian errors. NaN when no point is kept."""
    ok = kept(estimate, K_true, mask)
    if not ok.any():
        return float("nan")
    return float(np.mean(np.abs(estimate.K[ok] - np.asarray(K_true)[ok]) <= 2 * estimate.E[ok]))


def relative_error(estimate: JetEstimate, K_true: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """|κ̂ − K| / |K| at the kept points."""
    ok = kept(estimate, K_true, mask)
    K_true = np.asarray(K_true, dtype=float)
    return np.asarray(np.abs(estimate.K[ok] - K_true[ok]) / np.abs(K_true[ok]))


def scaled_error(estimate: JetEstimate, K_true: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """|κ̂ − K| / max|K| at the points with a finite estimate (inside ``mask``): defined where K = 0 too."""
    K_true = np.asarray(K_true, dtype=float)
    ok = np.isfinite(estimate.K) & np.isfinite(K_true)
    ok = ok if mask is None else ok & mask
    return np.asarray(np.abs(estimate.K[ok] - K_true[ok]) / np.max(np.abs(K_true[np.isfinite(K_true)]), initial=0.0))
