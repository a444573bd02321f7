"""Error bars of the stencil estimators ``metric_lsq`` and ``metric4`` under the declared position noise
(docs/swarm.md, "Error bars"): E = √(bias² + variance), each estimate a linear stencil in the measured speeds.

``κ_i = −(Wσ)_i / (d² σ_i)`` with W the estimator's second difference across agents and
``σ_k = s·|v_k|_g``, ``v_k = Σ_q c_q x_{k,q} / t_s`` its time stencil. Linearised in the noisy positions:
``∂σ_k/∂x_{k,q} = (c_q/t_s)·g v_k / |v_k|_g`` (the metric's own change with the noisy position is not
amplified by 1/t_s and is left out), so ``Var σ_k = S² (Σ_q c_q²/t_s²) ‖g v_k‖² / |v_k|_g²``; the speeds of
different agents are independent, and
``Var κ_i = Σ_k (∂κ_i/∂σ_k)² Var σ_k`` with ``∂κ_i/∂σ_k = −W_ik/(d² σ_i) − δ_ik κ_i/σ_i``.
The bias is the stencil's truncation error: for ``metric_lsq`` the difference to the higher-order
``metric4``, for ``metric4`` its next term across agents, δ⁶σ/(90 d² σ) (the 5-point second difference's
h⁴f⁽⁶⁾/90). Each bias estimate is averaged over a window of the lattice (the bias is smooth, its estimate's
noise is not), and its noise left after the average is subtracted from its square (floored at 0).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from geoswarm.runtime.backends import Backend

from .config import PAD
from .estimators import CENTRE4, EDGE4, LSQ_HALF, SG_CURVE, SG_EDGE, SG_SLOPE5, second_difference
from .lattice import Lattice

TIME_STENCIL = {"metric_lsq": SG_SLOPE5, "metric4": np.array([1.0, -8.0, 0.0, 8.0, -1.0]) / 12.0}
ORDER = {"metric_lsq": 0, "metric4": 4}
PROBE = 11  # columns of one residue class mod 11 never share a stencil row (supports span at most 11 agents)
SMOOTH = (9, 9)  # times × agents over which a bias estimate is averaged
SG4_HALF = 10  # metric_lsq's bias: σ'''' from a quartic through 21 agents
DELTA6 = np.array([1.0, -6.0, 15.0, -20.0, 15.0, -6.0, 1.0])


def _squared(V: np.ndarray, order: int) -> np.ndarray:
    """Σ_k W_ik² V_k across the last axis for the second difference W of :func:`second_difference` ``order``
    (0 or 4): the same stencils with their weights squared."""
    out = np.full(V.shape, np.nan)
    N = V.shape[-1] - 1
    if order == 0:
        m = LSQ_HALF
        if 2 * m <= N:
            win = np.lib.stride_tricks.sliding_window_view(V, 2 * m + 1, axis=-1)
            out[..., m : N - m + 1] = win @ SG_CURVE**2
            out[..., 1:m] = V[..., : 2 * m + 1] @ (SG_EDGE**2).T
            out[..., N - m + 1 : N] = (V[..., N - 2 * m :][..., ::-1] @ (SG_EDGE**2).T)[..., ::-1]
        return out
    if N < 6:
        return out
    out[..., 2 : N - 1] = sum(
        c**2 * V[..., 2 + off : N - 1 + off] for off, c in zip(range(-2, 3), CENTRE4, strict=True)
    )
    out[..., 1] = V[..., 0:6] @ EDGE4**2
    out[..., N - 1] = V[..., N - 5 : N + 1][..., ::-1] @ EDGE4**2
    return out


def _diagonal(n: int, order: int) -> np.ndarray:
    """W_ii of the second difference ``order`` over n agents, by probing with one residue class of agents
    at a time (no matrix is built; a stencil spans at most PROBE agents)."""
    diag = np.zeros(n)
    for r in range(min(PROBE, n)):
        mask = (np.arange(n) % PROBE == r).astype(float)
        diag[r::PROBE] = second_difference(mask, order)[r::PROBE]
    return diag


def _metric(lib: Backend, lat: Lattice, p: Any) -> np.ndarray:
    """g at the measured positions of t_0..t_J [j, agent, n, n]: one evaluation serves every term."""
    xs = lat.x
    x = xs[PAD : xs.shape[0] - PAD]
    n = xs.shape[-1]
    return np.asarray(lib.call("metric", x.reshape(-1, n), p).reshape(*x.shape[:2], n, n))


def _gv(g: np.ndarray, v: np.ndarray) -> np.ndarray:
    """g v per point (g symmetric), as elementwise products: einsum is slow on 2 × 2 blocks."""
    return np.asarray(np.sum(g * v[..., None, :], axis=-1))


def _speeds(lat: Lattice, ts: float, g: np.ndarray, name: str) -> tuple[np.ndarray, ...]:
    """The signed speeds σ [j, agent] of the estimator, their variance per unit S², and the velocities v and
    g v they came from (the bias terms reuse them: the same numbers)."""
    xs = lat.x
    T = xs.shape[0]
    c = TIME_STENCIL[name]
    v = sum(cq * xs[q : T - 2 * PAD + q] for q, cq in enumerate(c)) / ts
    e = lat.e[PAD : T - PAD]
    gv = _gv(g, v)
    speed2 = np.maximum(np.sum(v * gv, axis=-1), 0)
    sig = np.sign(np.sum(gv * e, axis=-1)) * np.sqrt(speed2)
    with np.errstate(divide="ignore", invalid="ignore"):
        var = np.sum(c**2) / ts**2 * np.sum(gv * gv, axis=-1) / speed2
    return sig, var, v, gv


def _variance(sig: np.ndarray, var_sig: np.ndarray, kappa: np.ndarray, d: float, order: int) -> np.ndarray:
    """First-order Var κ from the speeds' variances (module docstring)."""
    sq, diag = _squared(var_sig, order), _diagonal(var_sig.shape[-1], order)
    with np.errstate(divide="ignore", invalid="ignore"):
        a_ii = -diag / (d**2 * sig)
        b = -kappa / sig
        return np.asarray(sq / (d**4 * sig**2) + (2 * a_ii * b + b**2) * var_sig)


def _box_mean(a: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """The mean over a window of ``size`` centred on each point, the edges repeated (SciPy's
    uniform filter in mode "nearest", in NumPy: a run imports no SciPy for its error bars)."""
    out = a
    for axis, w in enumerate(size):
        lo, hi = w // 2, w - 1 - w // 2
        pad = [(0, 0)] * a.ndim
        pad[axis] = (lo + 1, hi)
        c = np.cumsum(np.pad(out, pad, mode="edge"), axis=axis)
        n = out.shape[axis]
        out = (np.take(c, np.arange(w, w + n), axis=axis) - np.take(c, np.arange(n), axis=axis)) / w
    return out


def _smoothed_square(b: np.ndarray, var_b: np.ndarray) -> np.ndarray:
    """The bias² from a pointwise estimate b of variance var_b: the window mean of b² less the window mean of
    var_b (b² over-estimates the bias² by var_b on average), floored at 0. A mean of squares, not the square
    of a mean: where the bias changes sign the bar keeps the size of the bias around the zero."""
    ok = np.isfinite(b) & np.isfinite(var_b)
    w = _box_mean(ok.astype(float), SMOOTH)
    with np.errstate(divide="ignore", invalid="ignore"):
        msq = _box_mean(np.where(ok, b**2, 0.0), SMOOTH) / w
        mvar = _box_mean(np.where(ok, var_b, 0.0), SMOOTH) / w
    return np.where(ok, np.maximum(msq - mvar, 0.0), np.nan)


def stencil_error_bars(
    lib: Backend, lat: Lattice, ts: float, d: float, p: Any, kappa: dict[str, np.ndarray], sigma: float
) -> dict[str, np.ndarray]:
    """E [j, agent] of ``metric_lsq`` and ``metric4`` on the measured lattice ``lat`` (padded), from their
    estimates ``kappa`` (of this lattice) and the declared chart noise ``sigma`` (module docstring)."""
    parts: dict[str, tuple[np.ndarray, ...]] = {}
    g = _metric(lib, lat, p)
    for name in ("metric_lsq", "metric4"):
        sig, var_unit, v, gv = _speeds(lat, ts, g, name)
        parts[name] = (sig, var_unit, _variance(sig, var_unit, kappa[name], d, ORDER[name]), v, gv)
    sig4, var4_unit, var4, v4, gv4 = parts["metric4"]
    out = {}
    sig_ls, var_ls_unit, var_lsq, v_ls, gv_ls = parts["metric_lsq"]
    b_lsq, var_b_lsq = _lsq_bias(lat, ts, d, (v_ls, gv_ls), sig_ls, kappa["metric_lsq"], var_ls_unit, var_lsq)
    out["metric_lsq"] = np.sqrt(_smoothed_square(b_lsq, sigma**2 * var_b_lsq) + sigma**2 * var_lsq)
    b4, var_b4 = _metric4_bias(lat, ts, d, (v4, gv4), sig4, kappa["metric4"], var4_unit)
    out["metric4"] = np.sqrt(_smoothed_square(b4, sigma**2 * var_b4) + sigma**2 * var4)
    return out


def _metric4_bias(
    lat: Lattice,
    ts: float,
    d: float,
    vgv: tuple[np.ndarray, np.ndarray],
    sig: np.ndarray,
    kappa: np.ndarray,
    var_sig: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The next terms of metric4's stencils and the estimate's variance per unit S²: across agents
    δ⁶σ/(90 d² σ); in time, the velocity's −t_s⁴ x⁽⁵⁾/30, x⁽⁵⁾ from the second time difference of the
    third (x at t_{j±2}), carried to κ as a change of the speeds."""
    N = sig.shape[-1]
    d6 = np.full(sig.shape, np.nan)
    if N >= 7:
        win = np.lib.stride_tricks.sliding_window_view(sig, 7, axis=-1)
        d6[:, 3 : N - 3] = win @ DELTA6
        d6[:, :3], d6[:, N - 3 :] = d6[:, 3:4], d6[:, N - 4 : N - 3]
    xs = lat.x
    d3 = (xs[PAD + 2 :] - 2 * xs[PAD + 1 : -1] + 2 * xs[PAD - 1 : -3] - xs[PAD - 2 : -4]) / 2  # t_s³ x⁽³⁾
    d5 = np.zeros(d3.shape)
    if len(d3) >= 3:
        d5[1:-1] = d3[2:] - 2 * d3[1:-1] + d3[:-2]
        d5[0], d5[-1] = d5[1], d5[-2]
    gv = vgv[1]  # g v of metric4's velocities (_speeds)
    with np.errstate(divide="ignore", invalid="ignore"):
        dsig = np.sum(gv * (-d5 / (30 * ts)), axis=-1) / sig  # g(v, δv)/σ
        b_time = -second_difference(dsig, 4) / (d**2 * sig) - kappa * dsig / sig
        b4 = d6 / (90 * d**2 * sig) + b_time
        gvn = np.sum(gv**2, axis=-1) / sig**2
        # d5 sums x at 7 times with coefficients of squared sum 21 (per unit S²)
        var_time = gvn * 21.0 / (30 * ts) ** 2 * (kappa / sig) ** 2
        var_b4 = np.sum(DELTA6**2) * var_sig / (90 * d**2 * sig) ** 2 + var_time
    return b4, var_b4


def _fourth_moments(n: int) -> np.ndarray:
    """m4_i = Σ_k W_ik (k − i)⁴ / 24 of metric_lsq's second difference W over n agents: its truncation error
    is m4_i·σ''''·d⁴ (exact for cubics). The edge rows see only the first or last 2m + 1 agents, so a short
    row of agents gives them; the interior is one number."""
    m = LSQ_HALF
    small = min(n, 4 * m + 2)
    k = np.arange(small, dtype=float)
    rows = np.array([second_difference((k - i) ** 4, 0)[i] for i in range(small)]) / 24
    out = np.full(n, rows[m] if small > 2 * m else np.nan)  # row m: the interior stencil
    head = rows[: min(m, small)]
    out[: len(head)] = head
    out[n - len(head) :] = head[::-1]
    return out


def _sg_fourth(sig: np.ndarray) -> np.ndarray:
    """σ''''·d⁴ across agents from the least-squares quartic through 2·SG4_HALF + 1 agents (the first or last
    ones near the ends): the derivative itself is smooth, its plain 4th difference is not."""
    n = sig.shape[-1]
    M = min(SG4_HALF, (n - 1) // 2)
    if M < 2:
        return np.full(sig.shape, np.nan)
    k = np.arange(-M, M + 1.0)
    w = 24 * np.linalg.pinv(np.vander(k, 5, increasing=True))[4]
    out = np.empty(sig.shape)
    win = np.lib.stride_tricks.sliding_window_view(sig, 2 * M + 1, axis=-1)
    out[..., M : n - M] = win @ w
    edge = _edge_fourth(M)  # near the ends the 4th derivative still varies: a sextic through the first or last 2M + 1
    out[..., :M] = sig[..., : 2 * M + 1] @ edge.T
    out[..., n - M :] = (sig[..., n - 2 * M - 1 :][..., ::-1] @ edge.T)[..., ::-1]
    return out


def _edge_fourth(M: int) -> np.ndarray:
    """Weights [M, 2M + 1]: the 4th derivative at agents 0..M−1 of the least-squares polynomial of degree
    min(6, 2M) through agents 0..2M (the 4th derivative is even, so the far end is the mirror)."""
    deg = min(6, 2 * M)
    u = np.arange(2 * M + 1.0) - M
    P = np.linalg.pinv(np.vander(u, deg + 1, increasing=True))
    rows = np.zeros((M, deg + 1))
    for i in range(M):
        for q in range(4, deg + 1):
            rows[i, q] = q * (q - 1) * (q - 2) * (q - 3) * (i - M) ** (q - 4)
    return np.asarray(rows @ P)


def _lsq_bias(
    lat: Lattice,
    ts: float,
    d: float,
    vgv: tuple[np.ndarray, np.ndarray],
    sig: np.ndarray,
    kappa: np.ndarray,
    var_sig: np.ndarray,
    var_lsq: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """metric_lsq's truncation error and its estimate's variance per unit S²: across agents m4_i·σ''''d⁴/(d²σ)
    (σ'''' from a wide quartic fit); in time, the 5-point slope's (Σ c_q q³/6)·t_s² x⁽³⁾ carried to κ as a
    change of the speeds (x⁽³⁾ from x at t_{j±2})."""
    n_agents = sig.shape[-1]
    m4 = _fourth_moments(n_agents)
    sg4 = _sg_fourth(sig)
    xs = lat.x
    c = TIME_STENCIL["metric_lsq"]
    c3 = float(np.sum(c * (np.arange(5) - 2.0) ** 3) / 6)
    d3 = (xs[PAD + 2 :] - 2 * xs[PAD + 1 : -1] + 2 * xs[PAD - 1 : -3] - xs[PAD - 2 : -4]) / 2  # t_s³ x⁽³⁾
    M = min(SG4_HALF, (n_agents - 1) // 2)
    k = np.arange(-M, M + 1.0)
    w4 = float(np.linalg.norm(24 * np.linalg.pinv(np.vander(k, 5, increasing=True))[4])) if M >= 2 else np.nan
    with np.errstate(divide="ignore", invalid="ignore"):
        dsig = np.sum(vgv[1] * (c3 * d3 / ts), axis=-1) / sig  # g v of metric_lsq's velocities (_speeds)
        b_time = -second_difference(dsig, 0) / (d**2 * sig) - kappa * dsig / sig
        b = m4 * sg4 / (d**2 * sig) + b_time
        # d3's coefficients have squared sum 2.5: the time term is metric_lsq's own noise, scaled
        var_b = var_lsq * (c3**2 * 2.5 / np.sum(c**2)) + (m4 * w4) ** 2 * var_sig / (d**2 * sig) ** 2
    return b, var_b
