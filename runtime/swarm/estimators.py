"""Curvature from the formation (paper eq. Wfinalfinal, W = −κ S), its exclusion rule and statistics (docs/swarm.md).

Every estimator is ``κ_i = −σ''_i / σ_i`` on the follower index, with σ the
signed speed of follower i measured at t_j from positions at t_{j±1}:

- ``jacobi``: σ = exact J (isolates the O(d²) stencil error);
- ``metric``: σ = sgn(g(v, e))·|v|_g — the paper's recipe, which ends at the
  first conjugate point of each orthogonal geodesic;
- ``metric_signed``: the same σ, trusted through a zero of J (the signed J
  keeps W = −κS valid), so only the stencils that contain the zero are lost;
- ``ambient``: chord length in R^{n+1}, sign from g(v, e);
- ``chart``: Euclidean chart length, sign from g(v, e);
- ``chart_vector``: κ = −W·v_i/|v_i|² with W the chart second difference of v;
- ``metric4``: fourth-order time difference (t_{j±1}, t_{j±2}) and the
  fourth-order second difference across neighbours (one-sided 6-point at i = 1, N−1).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from geoswarm.runtime.backends import Backend
from geoswarm.runtime.backends.source import RowFunction

from .config import PAD
from .lattice import Lattice

ESTIMATORS = ("jacobi", "metric", "ambient", "chart", "chart_vector", "metric4", "metric_signed")
J_MIN, K_FRACTION = 0.1, 0.01
# f''(x_1) from f(x_0..x_5) to O(h⁴); mirrored at the far end.
EDGE4 = np.array([10.0, -15.0, -4.0, 14.0, -6.0, 1.0]) / 12.0
CENTRE4 = np.array([-1.0, 16.0, -30.0, 16.0, -1.0]) / 12.0


def measured(x: np.ndarray, k0: int, sigma: float, seed: int) -> np.ndarray:
    """Positions as the agents measure them: ``x`` (padded times k0, k0+1, …; [k, agent, coord]) plus i.i.d.
    N(0, σ²) per coordinate. The noise of padded time k comes from its own generator ``(seed, k)``, so a time
    shared by two blocks of a run reads the same noise in both, and the noise does not depend on the blocks."""
    if sigma == 0:
        return x
    noise = np.stack([np.random.default_rng([seed, k0 + k]).standard_normal(x.shape[1:]) for k in range(len(x))])
    return x + sigma * noise


def usable(J: np.ndarray, name: str) -> np.ndarray:
    """Rules (i)–(ii) of docs/swarm.md without rule (iii), which needs the exact K: |J_i| ≥ 0.1 and no zero of
    J inside the estimator's stencil (nor before it, for the paper's estimators). What a map may pool."""
    width = 2 if name == "metric4" else 1
    ok = _rule_i(J) & _same_sign(J, width)
    return ok if name == "metric_signed" else ok & ~_past_zero(J, width)


def second_difference(sig: np.ndarray, order: int = 2) -> np.ndarray:
    """σ''·d² across the agent axis (last): 3-point (order 2) or 5-point with 6-point edges (order 4).

    NaN at agents 0 and N (and everywhere for order 4 with fewer than 6 followers).
    """
    out = np.full(sig.shape, np.nan)
    N = sig.shape[-1] - 1
    if order == 2:
        out[..., 1:-1] = sig[..., 2:] - 2 * sig[..., 1:-1] + sig[..., :-2]
        return out
    if N < 6:
        return out
    centre = zip(range(-2, 3), CENTRE4, strict=True)
    out[..., 2 : N - 1] = sum(c * sig[..., 2 + off : N - 1 + off] for off, c in centre)
    out[..., 1] = sig[..., 0:6] @ EDGE4
    out[..., N - 1] = sig[..., N - 5 : N + 1][..., ::-1] @ EDGE4
    return out


def _signed_speeds(lib: Backend, lat: Lattice, ts: float, p: Any, F: RowFunction | None) -> dict[str, np.ndarray]:
    """σ per estimator at t_0..t_J, shape [j, agent] (chart_vector returns its velocities instead)."""
    n, T = lat.x.shape[-1], lat.x.shape[0]
    central = lambda a: (a[PAD + 1 : T - PAD + 1] - a[PAD - 1 : T - PAD - 1]) / (2 * ts)  # noqa: E731
    xs = lat.x
    v2 = central(xs)
    v4 = (-xs[PAD + 2 :] + 8 * xs[PAD + 1 : -1] - 8 * xs[PAD - 1 : -3] + xs[PAD - 2 : -4]) / (12 * ts)
    x, e = xs[PAD : T - PAD], lat.e[PAD : T - PAD]
    g = lib.call("metric", x.reshape(-1, n), p).reshape(*x.shape[:2], n, n)  # one metric evaluation for all
    dot = lambda a, b: np.einsum("...i,...ij,...j->...", a, g, b)  # noqa: E731
    speed2, speed4 = np.sqrt(np.maximum(dot(v2, v2), 0)), np.sqrt(np.maximum(dot(v4, v4), 0))
    sign, sign4 = np.sign(dot(v2, e)), np.sign(dot(v4, e))
    sig = {
        "jacobi": lat.J[PAD : T - PAD],
        "metric": sign * speed2,
        "metric_signed": sign * speed2,
        "metric4": sign4 * speed4,
        "chart": sign * np.linalg.norm(v2, axis=-1),
        "chart_vector": v2,
    }
    if F is not None:
        lifted = np.concatenate([xs, F(xs.reshape(-1, n)).reshape(*xs.shape[:-1], 1)], axis=-1)
        sig["ambient"] = sign * np.linalg.norm(central(lifted), axis=-1)
    else:
        sig["ambient"] = np.full(x.shape[:2], np.nan)
    return sig


def estimates(
    lib: Backend, lat: Lattice, ts: float, d: float, p: Any, F: RowFunction | None = None
) -> dict[str, np.ndarray]:
    """κ_est per estimator at t_0..t_J, shape [j, agent], NaN at agents 0 and N."""
    sig = _signed_speeds(lib, lat, ts, p, F)
    out = {}
    for name, s in sig.items():
        if name == "chart_vector":
            v = s
            W = np.full(v.shape, np.nan)
            W[:, 1:-1] = (v[:, 2:] - 2 * v[:, 1:-1] + v[:, :-2]) / d**2
            out[name] = -np.sum(W * v, axis=-1) / np.sum(v * v, axis=-1)
        else:
            out[name] = -second_difference(s, 4 if name == "metric4" else 2) / (d**2 * s)
    return {k: out[k] for k in ESTIMATORS}


def _same_sign(J: np.ndarray, width: int) -> np.ndarray:
    """Rule (ii): J keeps one sign over the estimator's stencil at agent i (no conjugate point inside)."""
    N = J.shape[1] - 1
    sg = np.sign(J)
    ok = np.zeros(J.shape, bool)
    if width == 1:
        ok[:, 1:-1] = (sg[:, :-2] == sg[:, 1:-1]) & (sg[:, 2:] == sg[:, 1:-1]) & (sg[:, 1:-1] != 0)
        return ok
    if N < 6:
        return ok
    win = np.lib.stride_tricks.sliding_window_view(sg, 5, axis=1)  # windows i-2..i+2 for i = 2..N-2
    ok[:, 2 : N - 1] = np.all(win == win[..., 2:3], axis=-1) & (win[..., 2] != 0)
    for i, (lo, hi) in ((1, (0, 5)), (N - 1, (N - 5, N))):
        seg = sg[:, lo : hi + 1]
        ok[:, i] = np.all(seg == sg[:, i : i + 1], axis=1) & (sg[:, i] != 0)
    return ok


def _past_zero(J: np.ndarray, width: int) -> np.ndarray:
    """True where a zero of J lies at or before the far end of agent i's stencil, min(i+w, N) (J_0 = 1 > 0)."""
    nonpos = np.cumsum(J <= 0, axis=1) > 0
    far = np.minimum(np.arange(J.shape[1]) + width, J.shape[1] - 1)  # the edge stencils end at agent N
    return nonpos[:, far]


STAT_BLOCK = 2**16  # agent-steps per block of rows in the masks of :func:`statistics`


def _row_blocks(J: np.ndarray) -> list[slice]:
    step = max(1, STAT_BLOCK // J.shape[1])
    return [slice(r, min(r + step, J.shape[0])) for r in range(0, J.shape[0], step)]


def _rule_i(J: np.ndarray) -> np.ndarray:
    ok = np.abs(J) >= J_MIN
    ok[:, 0] = ok[:, -1] = False
    return ok


def statistics(
    kappa: dict[str, np.ndarray], K: np.ndarray, J: np.ndarray
) -> tuple[dict[str, dict[str, Any]], dict[str, np.ndarray]]:
    """Exclusion rule (i)–(iii) of docs/swarm.md and the statistics; returns (stats, kept masks).

    ``metric_signed`` applies rule (ii) as docs/swarm.md states it: only stencils that
    contain the zero are lost. The paper's estimators stop at the first
    conjugate point of each orthogonal geodesic (the paper: the algorithm
    fails there), so they also lose every point beyond it.
    ``n_lost_conjugate`` counts points that pass (i) and (iii) but are lost to
    a conjugate point. The masks are built in blocks of rows (the rules look along a geodesic only), so
    their temporaries stay small next to a long run's arrays.
    """
    blocks = _row_blocks(J)
    kmax = 0.0
    for sl in blocks:  # rule (iii) needs the largest |K| among the points that pass (i) and (ii) first
        base = _rule_i(J[sl]) & _same_sign(J[sl], 1)
        if base.any():
            kmax = max(kmax, float(np.max(np.abs(K[sl][base]))))
    masks = {name: np.zeros(J.shape, bool) for name in kappa}
    lost = dict.fromkeys(kappa, 0)
    for sl in blocks:
        Jb, Kb = J[sl], np.abs(K[sl])
        candidates = _rule_i(Jb) & (Kb >= K_FRACTION * kmax) & (Kb > 0)
        same = {w: _same_sign(Jb, w) for w in (1, 2)}
        beyond = {w: _past_zero(Jb, w) for w in (1, 2)}
        for name, kap in kappa.items():
            width = 2 if name == "metric4" else 1
            usable = same[width] if name == "metric_signed" else same[width] & ~beyond[width]
            masks[name][sl] = candidates & usable & np.isfinite(kap[sl])
            lost[name] += int((candidates & ~usable).sum())
    stats = {}
    for name, kap in kappa.items():
        keep = masks[name]
        err = kap[keep]  # one kept-size array at a time, worked in place: |κ − K|, then 100 |κ − K| / |K|
        err -= K[keep]
        np.abs(err, out=err)
        stat = lambda f, a: float(f(a)) if a.size else None  # noqa: E731
        scaled = stat(np.mean, (100 * err) / kmax) if kmax > 0 else None
        err *= 100
        err /= np.abs(K[keep])
        stats[name] = {
            "mean_pct": stat(np.mean, err),
            "median_pct": stat(np.median, err),
            "p90_pct": stat(lambda a: np.percentile(a, 90), err),
            "max_pct": stat(np.max, err),
            "scaled_mean_pct": scaled,
            "n_kept": int(keep.sum()),
            "n_lost_conjugate": lost[name],
        }
        del err
    return stats, masks
