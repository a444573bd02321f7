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
  fourth-order second difference across neighbours (one-sided 6-point at i = 1, N−1);
- ``metric_lsq``: for noisy positions, least squares (Savitzky–Golay): the velocity is the slope of a
  parabola through t_{j−2..j+2}, σ'' the curvature of a parabola through 11 neighbours (near the ends
  of the formation, of a cubic through the first or last 11, at the agent); about 25× less noise
  amplification than ``metric4``, for a bias of about 0.5 % of K at d = t_s = 0.1 (docs/swarm.md);
- ``jet``: the field unknown: K of osculating jets fitted to the measured lattice points, pooled over agents
  and times (geoswarm.runtime.sensing; swarm/sensed.py).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from geoswarm.runtime.backends import Backend
from geoswarm.runtime.backends.source import RowFunction

from .config import PAD
from .lattice import Lattice
from .rowfiles import Rows, kept

STENCIL_ESTIMATORS = ("jacobi", "metric", "ambient", "chart", "chart_vector", "metric4", "metric_signed", "metric_lsq")
ESTIMATORS = (*STENCIL_ESTIMATORS, "jet")  # jet: the sampled surface's osculating jets (swarm/sensed.py)
LITERAL_RULE = ("metric_signed", "jet")  # rule (ii) as stated: only the stencils that contain a zero of J are lost
WITH_ERROR_BAR = ("metric_lsq", "metric4", "jet")  # the estimators that carry an error bar E (agents.npz E_<name>)
LSQ_HALF = 5  # metric_lsq fits a parabola to σ over 2·5 + 1 agents
WIDTH = {"metric4": 2, "metric_lsq": LSQ_HALF}  # the half-width of each estimator's stencil across agents
J_MIN, K_FRACTION = 0.1, 0.01
# Least squares: the slope of a parabola through x at times −2..2, and the curvature 2a of a parabola a·k² + …
# through σ at agents i−m..i+m (Savitzky–Golay).
SG_SLOPE5 = np.array([-2.0, -1.0, 0.0, 1.0, 2.0]) / 10.0
_k2 = np.arange(-LSQ_HALF, LSQ_HALF + 1) ** 2 - np.mean(np.arange(-LSQ_HALF, LSQ_HALF + 1) ** 2)
SG_CURVE = 2 * _k2 / np.sum(_k2**2)
# Near the ends: p''(i) of the least-squares cubic through agents 0..2m, at agents i = 1..m−1 (a parabola's
# curvature is one number over its window; off the centre, a cubic's follows σ'' to first order).
_V = np.vander(np.arange(2 * LSQ_HALF + 1.0), 4, increasing=True)
SG_EDGE = np.array([[0.0, 0.0, 2.0, 6.0 * i] for i in range(1, LSQ_HALF)]) @ np.linalg.pinv(_V)
# f''(x_1) from f(x_0..x_5) to O(h⁴); mirrored at the far end.
EDGE4 = np.array([10.0, -15.0, -4.0, 14.0, -6.0, 1.0]) / 12.0
CENTRE4 = np.array([-1.0, 16.0, -30.0, 16.0, -1.0]) / 12.0


def position_noise(
    shape: tuple[int, ...], k0: int, sigma: float, seed: int, sigma_height: float | None = None
) -> np.ndarray:
    """Independent N(0, σ²) on the chart x and y and N(0, σ_h²) on the height (σ_h = σ unless given) of every
    measured position, shape [k, agent, 3] for padded times k0, k0+1, …. Padded time k has its own generator
    ``(seed, k)``, so a time shared by two blocks of a run reads the same noise in both, and the noise does not
    depend on the blocks; σ_h only scales the height's draws (the same draws whatever it is)."""
    times, agents = shape[:2]
    sigma_h = sigma if sigma_height is None else sigma_height
    if sigma == 0 and sigma_h == 0:
        return np.zeros((times, agents, 3))
    draws = np.stack([np.random.default_rng([seed, k0 + k]).standard_normal((agents, 3)) for k in range(times)])
    if sigma_h == sigma:
        return sigma * draws
    return np.asarray(draws * np.array([sigma, sigma, sigma_h]))


def usable(J: np.ndarray, name: str) -> np.ndarray:
    """Rules (i)–(ii) of docs/swarm.md without rule (iii), which needs the exact K: |J_i| ≥ 0.1 and no zero of
    J inside the estimator's stencil (nor before it, for the paper's estimators). What a map may pool."""
    width = WIDTH.get(name, 1)
    ok = _rule_i(J) & _same_sign(J, width)
    return np.asarray(ok if name in LITERAL_RULE else ok & ~_past_zero(J, width))


def second_difference(sig: np.ndarray, order: int = 2) -> np.ndarray:
    """σ''·d² across the agent axis (last): 3-point (order 2), 5-point with 6-point edges (order 4), or the
    least-squares parabola over 2·LSQ_HALF + 1 agents (order 0, ``metric_lsq``; the first or last ones near
    the ends).

    NaN at agents 0 and N (and everywhere for order 4 with fewer than 6 followers).
    """
    out = np.full(sig.shape, np.nan)
    N = sig.shape[-1] - 1
    if order == 0:  # least squares over 2m + 1 agents; near the ends, the first or last 2m + 1 agents
        m = LSQ_HALF
        if 2 * m <= N:
            win = np.lib.stride_tricks.sliding_window_view(sig, 2 * m + 1, axis=-1)
            out[..., m : N - m + 1] = win @ SG_CURVE
            out[..., 1:m] = sig[..., : 2 * m + 1] @ SG_EDGE.T
            out[..., N - m + 1 : N] = (sig[..., N - 2 * m :][..., ::-1] @ SG_EDGE.T)[..., ::-1]
        return out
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


def _signed_speeds(
    lib: Backend, lat: Lattice, ts: float, p: Any, F: RowFunction | None, height_noise: np.ndarray | None = None
) -> dict[str, np.ndarray]:
    """σ per stencil estimator at t_0..t_J, shape [j, agent] (chart_vector returns its velocities instead)."""
    n, T = lat.x.shape[-1], lat.x.shape[0]

    def central(a: np.ndarray) -> np.ndarray:
        return np.asarray((a[PAD + 1 : T - PAD + 1] - a[PAD - 1 : T - PAD - 1]) / (2 * ts))

    xs = lat.x
    v2 = central(xs)
    v4 = (-xs[PAD + 2 :] + 8 * xs[PAD + 1 : -1] - 8 * xs[PAD - 1 : -3] + xs[PAD - 2 : -4]) / (12 * ts)
    vls = sum(c * xs[q : T - 2 * PAD + q] for q, c in enumerate(SG_SLOPE5)) / ts
    x, e = xs[PAD : T - PAD], lat.e[PAD : T - PAD]
    g = lib.call("metric", x.reshape(-1, n), p).reshape(*x.shape[:2], n, n)  # one metric evaluation for all

    def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.asarray(np.einsum("...i,...ij,...j->...", a, g, b))

    speed2, speed4 = np.sqrt(np.maximum(dot(v2, v2), 0)), np.sqrt(np.maximum(dot(v4, v4), 0))
    speed_ls = np.sqrt(np.maximum(dot(vls, vls), 0))
    sign, sign4 = np.sign(dot(v2, e)), np.sign(dot(v4, e))
    sig = {
        "jacobi": lat.J[PAD : T - PAD],
        "metric": sign * speed2,
        "metric_signed": sign * speed2,
        "metric4": sign4 * speed4,
        "metric_lsq": np.sign(dot(vls, e)) * speed_ls,
        "chart": sign * np.linalg.norm(v2, axis=-1),
        "chart_vector": v2,
    }
    if F is not None:
        height = F(xs.reshape(-1, n)).reshape(*xs.shape[:-1], 1)
        if height_noise is not None:
            height = height + height_noise[..., None]
        lifted = np.concatenate([xs, height], axis=-1)
        sig["ambient"] = sign * np.linalg.norm(central(lifted), axis=-1)
    else:
        sig["ambient"] = np.full(x.shape[:2], np.nan)
    return sig


def estimates(
    lib: Backend,
    lat: Lattice,
    ts: float,
    d: float,
    p: Any,
    F: RowFunction | None = None,
    height_noise: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """κ_est per stencil estimator (all but ``jet``) at t_0..t_J, shape [j, agent], NaN at agents 0 and N.
    ``height_noise`` [k, agent] is added to the measured height F(x) of the ``ambient`` estimator."""
    sig = _signed_speeds(lib, lat, ts, p, F, height_noise)
    out = {}
    for name, s in sig.items():
        if name == "chart_vector":
            v = s
            W = np.full(v.shape, np.nan)
            W[:, 1:-1] = (v[:, 2:] - 2 * v[:, 1:-1] + v[:, :-2]) / d**2
            out[name] = -np.sum(W * v, axis=-1) / np.sum(v * v, axis=-1)
        else:
            order = {"metric4": 4, "metric_lsq": 0}.get(name, 2)
            out[name] = -second_difference(s, order) / (d**2 * s)
    return {k: out[k] for k in STENCIL_ESTIMATORS}


def _same_sign(J: np.ndarray, width: int) -> np.ndarray:
    """Rule (ii): J keeps one sign over the estimator's stencil at agent i (no conjugate point inside)."""
    N = J.shape[1] - 1
    sg = np.sign(J)
    ok = np.zeros(J.shape, bool)
    if width == 1:
        ok[:, 1:-1] = (sg[:, :-2] == sg[:, 1:-1]) & (sg[:, 2:] == sg[:, 1:-1]) & (sg[:, 1:-1] != 0)
        return ok
    if width > 2:  # metric_lsq: windows i-w..i+w for i = w..N-w, the first or last 2w + 1 agents nearer the ends
        if 2 * width <= N:
            win = np.lib.stride_tricks.sliding_window_view(sg, 2 * width + 1, axis=1)
            ok[:, width : N - width + 1] = np.all(win == win[..., width : width + 1], axis=-1) & (win[..., width] != 0)
            for lo, idx in ((0, range(1, width)), (N - 2 * width, range(N - width + 1, N))):
                seg = sg[:, lo : lo + 2 * width + 1]
                for i in idx:
                    ok[:, i] = np.all(seg == sg[:, i : i + 1], axis=1) & (sg[:, i] != 0)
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
    far = np.arange(J.shape[1]) + width
    if width > 2:  # metric_lsq's first stencils reach agent 2w
        far = np.maximum(far, 2 * width)
    far = np.minimum(far, J.shape[1] - 1)  # the edge stencils end at agent N
    return nonpos[:, far]


@dataclass(frozen=True)
class EstimatorStats:
    """One estimator's relative error |κ − K| / |K| in % over its kept points (None when it kept none),
    ``scaled_mean_pct`` the mean of 100 |κ − K| / max|K|, and the points kept and lost to conjugate points;
    for an estimator with an error bar E, its median over the kept points and ``calibration``, the share of
    them with |κ − K| ≤ 2E (None for the others)."""

    mean_pct: float | None
    median_pct: float | None
    p90_pct: float | None
    max_pct: float | None
    scaled_mean_pct: float | None
    n_kept: int
    n_lost_conjugate: int
    error_bar_median: float | None = None
    calibration: float | None = None

    def to_json(self) -> dict[str, Any]:
        """The estimator's record in ``summary.json`` (docs/swarm.md)."""
        return asdict(self)


STAT_BLOCK = 2**16  # agent-steps per block of rows in the masks of :func:`statistics`


def _row_blocks(J: np.ndarray) -> list[slice]:
    step = max(1, STAT_BLOCK // J.shape[1])
    return [slice(r, min(r + step, J.shape[0])) for r in range(0, J.shape[0], step)]


def _rule_i(J: np.ndarray) -> np.ndarray:
    ok = np.asarray(np.abs(J) >= J_MIN)
    ok[:, 0] = ok[:, -1] = False
    return ok


def statistics(
    kappa: Mapping[str, Rows], K: np.ndarray, J: np.ndarray, errors: Mapping[str, Rows] | None = None
) -> tuple[dict[str, EstimatorStats], dict[str, np.ndarray]]:
    """Exclusion rule (i)–(iii) of docs/swarm.md and the statistics; returns (stats, kept masks).

    ``metric_signed`` applies rule (ii) as docs/swarm.md states it: only stencils that
    contain the zero are lost. The paper's estimators stop at the first
    conjugate point of each orthogonal geodesic (the paper: the algorithm
    fails there), so they also lose every point beyond it.
    ``n_lost_conjugate`` counts points that pass (i) and (iii) but are lost to
    a conjugate point. ``jet`` (no stencil along the geodesic) applies the rules as ``metric_signed``.
    ``errors`` holds the error bars E of the estimators that have one; either may hold RowFiles (a run on
    disk, swarm/rowfiles.py), read a block of rows at a time. The masks are built in blocks of
    rows (the rules look along a geodesic only), so their temporaries stay small next to a long run's arrays.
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
        same = {w: _same_sign(Jb, w) for w in (1, *WIDTH.values())}
        beyond = {w: _past_zero(Jb, w) for w in (1, *WIDTH.values())}
        for name, kap in kappa.items():
            width = WIDTH.get(name, 1)
            usable = same[width] if name in LITERAL_RULE else same[width] & ~beyond[width]
            masks[name][sl] = candidates & usable & np.isfinite(kap[sl])
            lost[name] += int((candidates & ~usable).sum())
    stats: dict[str, EstimatorStats] = {}
    step = blocks[0].stop - blocks[0].start if blocks else 1
    for name, kap in kappa.items():
        keep = masks[name]
        err = kept(kap, keep, step)  # one kept-size array at a time, worked in place: |κ − K|, then 100 |κ − K| / |K|
        err -= K[keep]
        np.abs(err, out=err)

        def stat(f: Callable[[np.ndarray], Any], a: np.ndarray) -> float | None:
            return float(f(a)) if a.size else None

        scaled = stat(np.mean, (100 * err) / kmax) if kmax > 0 else None
        bar = _error_bar_stats(err, (errors or {}).get(name), keep, step)
        err *= 100
        err /= np.abs(K[keep])
        stats[name] = EstimatorStats(
            mean_pct=stat(np.mean, err),
            median_pct=stat(np.median, err),
            p90_pct=stat(lambda a: np.percentile(a, 90), err),
            max_pct=stat(np.max, err),
            scaled_mean_pct=scaled,
            n_kept=int(keep.sum()),
            n_lost_conjugate=lost[name],
            error_bar_median=bar[0],
            calibration=bar[1],
        )
        del err
    return stats, masks


def _error_bar_stats(
    err: np.ndarray, E: Any, keep: np.ndarray, step: int = STAT_BLOCK
) -> tuple[float | None, float | None]:
    """(median E, share with |κ − K| ≤ 2E) over the kept points; ``err`` holds their |κ − K|; ``E`` an array
    or a RowFile read ``step`` rows at a time."""
    if E is None or not err.size:
        return None, None
    e = kept(E, keep, step)
    return float(np.median(e)), float(np.mean(err <= 2 * e))


# The followers an estimator's stencil needs (fewer: it is not applicable to the run, not a run without estimate)
MIN_FOLLOWERS = {"metric4": 6, "metric_lsq": 2 * LSQ_HALF}


def applicable(name: str, followers: int) -> bool:
    """Whether ``name``'s stencil fits a formation of ``followers`` (metric4 needs 6, metric_lsq 10)."""
    return followers >= MIN_FOLLOWERS.get(name, 2)


def _largest(kap: Any, rule: np.ndarray) -> float:
    """max |κ| over the finite estimates where ``rule`` holds, a block of rows at a time (an array or a RowFile)."""
    top = 0.0
    for sl in _row_blocks(rule):
        k = kap[sl]
        top = max(top, float(np.max(np.abs(k[rule[sl] & np.isfinite(k)]), initial=0.0)))
    return top


def no_estimate_reason(
    stats: dict[str, EstimatorStats],
    kappa: Mapping[str, Rows],
    K: np.ndarray,
    J: np.ndarray,
    computed: list[str],
    notes: dict[str, str] | None = None,
) -> str | None:
    """Why estimators of ``computed`` (those the run evaluated, and whose stencil fits it) kept no point, in
    one line, or None when each kept some: K ≡ 0 (a flat surface: no relative error exists; the line gives the
    largest |κ| instead), an estimator's own reason in ``notes`` (a lattice too narrow for any jet), every
    point past a conjugate point, or |J| < J_MIN or a non-finite estimate everywhere."""
    empty = [k for k in computed if stats[k].n_kept == 0]
    if not empty:
        return None
    if not np.any(K):
        rule = _rule_i(J)
        largest = {k: _largest(kappa[k], rule) for k in computed}
        name = max(largest, key=lambda k: largest[k])
        return (
            "K = 0 at every point of the run (a flat surface): the relative error is undefined; the largest "
            f"|κ| estimated is {largest[name]:.2g} ({name})"
        )
    why = []
    for name in empty:
        if notes and name in notes:
            why.append(f"{name} ({notes[name]})")
        elif stats[name].n_lost_conjugate:
            why.append(f"{name} (every point lies past a conjugate point)")
        elif not np.any(_rule_i(J)):
            why.append(f"{name} (|J| < {J_MIN:g} everywhere)")
        else:
            why.append(f"{name} (no finite estimate where |J| >= {J_MIN:g} and |K| >= {K_FRACTION:g} max |K|)")
    return "no point kept by " + ", ".join(why)
