"""Centre jets shared by neighbouring queries (docs/sensing.md, "Shared jets"): the centres on a square grid of
cells, each query blended bilinearly from the jets of the four centres around it, so that the part of the
off-centre bias that is linear in the offset cancels (bilinear weights reproduce linear functions)."""

from __future__ import annotations

import numpy as np

from .centres import CentreFit

CORNERS = np.array([[0, 0], [1, 0], [0, 1], [1, 1]])


def corners(at: np.ndarray, size: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For cells of side ``size`` > 0: the centres [C, 2 or 3] (the cell middles; for measured queries at the
    weighted mean height of the queries they serve), each query's four centres ``which`` [Q, 4] and its
    bilinear weights [Q, 4]; ``size`` 0: every query is its own centre, with weight 1."""
    if size <= 0:
        return at, np.arange(len(at))[:, None], np.ones((len(at), 1))
    g = at[:, :2] / size - 0.5
    base = np.floor(g)
    f = g - base
    fx, fy = f[:, 0:1], f[:, 1:2]
    w = np.hstack([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy])
    cells = base.astype(np.int64)[:, None, :] + CORNERS[None]
    uniq, which = np.unique(cells.reshape(-1, 2), axis=0, return_inverse=True)
    which = which.reshape(len(at), 4)
    xy = (uniq + 0.5) * size
    if at.shape[1] == 2:
        return xy, which, w
    tot = np.bincount(which.ravel(), weights=w.ravel(), minlength=len(uniq))
    z = np.bincount(which.ravel(), weights=(w * at[:, 2:3]).ravel(), minlength=len(uniq))
    # a centre that only queries on its far cell edge serve (weight 0) takes their plain mean height
    flat = np.bincount(which.ravel(), weights=np.repeat(at[:, 2], 4), minlength=len(uniq)) / np.maximum(
        np.bincount(which.ravel(), minlength=len(uniq)), 1
    )
    return np.column_stack([xy, np.where(tot > 1e-9, z / np.maximum(tot, 1e-300), flat)]), which, w


def concat(fits: list[CentreFit]) -> CentreFit:
    """One CentreFit over the centres of several batches, in order."""
    f0 = fits[0]
    cat = {k: np.concatenate([getattr(f, k) for f in fits]) for k in ("origin", "E", "coef", "coef_hi", "Ginv")}
    cat.update(Ginv_hi=np.concatenate([f.Ginv_hi for f in fits]), MV=np.concatenate([f.MV for f in fits]))
    return CentreFit(R=f0.R, degree=f0.degree, **cat)


def blend(parts: np.ndarray, w: np.ndarray) -> np.ndarray:
    """K and the bias estimate: the weighted mean over each query's centres (parts [4, Q, m]: K, bias, Var K,
    Var b̂) with a finite estimate (weights renormalised; NaN where none has one). The variances are those of
    the one centre that carries them (the nearest): Var(Σ w X) ≤ Σ w Var X, and over strongly overlapping
    balls that bound is about the nearest centre's variance."""
    fine = np.all(np.isfinite(parts[:2]), axis=0)
    we = np.where(fine, w, 0.0)
    tot = we.sum(axis=1)
    K, bias = np.einsum("jqm,qm->jq", np.where(fine, parts[:2], 0.0), we) / np.where(tot > 0, tot, np.nan)
    var, var_bias = np.fmax.reduce(parts[2:], axis=2)  # the one finite entry (NaN where there is none)
    return np.stack([K, bias, np.where(tot > 0, var, np.nan), np.where(tot > 0, var_bias, np.nan)])
