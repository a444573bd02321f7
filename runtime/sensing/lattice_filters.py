"""The lattice jet's filters on the centred windows (docs/sensing.md, "The jet on a run's lattice").

Away from the lattice's edges every point's window is centred on it, so a derivative of the degree-D fit at
the window's centre is one fixed 2-D filter: Σ_{k+l≤D} P_k^{(α)}(0) Q_l^{(β)}(0) P_k(u) Q_l(v). It is a sum
of a few separable terms (P_k^{(α)}(0) vanishes unless k + α is even): correlate each coordinate along the
agents with P_k, then along the times with h_{k,β,D}(v) = Σ_{l≤D−k} Q_l^{(β)}(0) Q_l(v). Each 1-D
correlation is a banded Toeplitz product, done as one matrix product per block of outputs (BLAS: the band's
zeros cost less than the strided per-point products they replace). O(W) per point per axis instead of the
O(W²) window products of the general path, which the edge bands (shifted windows) keep.
"""

from __future__ import annotations

import numpy as np

# (α, β): ∂^α/∂u^α ∂^β/∂v^β of the derivatives K needs: r_u, r_v, r_uu, r_uv, r_vv (as lattice_jet.ORDERS)
ORDERS = ((1, 0), (0, 1), (2, 0), (1, 1), (0, 2))
AGENT_BLOCK = 8  # outputs per Toeplitz block along the agents: the band's zeros against BLAS's efficiency (measured)
TIME_BLOCK = 4  # and along the times (measured at windows of 7 to 95 points: 4 to 8 were best)
COLUMNS = 1024  # agents filtered per chunk of a band: its temporaries stay near 60 MB at 45 × 3 (measured)
ZERO = 1e-12  # a basis derivative at the centre below this (relative) is zero by parity, not a term


def toeplitz_correlate(X: np.ndarray, F: np.ndarray, block: int = AGENT_BLOCK) -> np.ndarray:
    """Y[i, f, m] = Σ_s Σ_q F[f, s, q] X[i + s, q, m] for i = 0 … L − W (X [L, q, M], the filters F [f, W, q]):
    correlations along the first axis summed over q, ``block`` outputs at a time as one product of the banded
    Toeplitz matrix with the rows they read (contiguous: no window is gathered)."""
    nf, W, nq = F.shape
    L, M = X.shape[0], X.shape[-1]
    n_out = L - W + 1
    T = np.zeros((block, nf, block + W - 1, nq))
    for b in range(block):
        T[b, :, b : b + W] = F
    out = np.empty((n_out, nf, M))
    for i0 in range(0, n_out, block):
        nb = min(block, n_out - i0)
        Tb = T[:nb, :, : nb + W - 1].reshape(nb * nf, (nb + W - 1) * nq)
        out[i0 : i0 + nb] = (Tb @ X[i0 : i0 + nb + W - 1].reshape(-1, M)).reshape(nb, nf, M)
    return out


def time_filters(Q: np.ndarray, Qd: np.ndarray, Pd: np.ndarray, ks: list[int], degrees: tuple[int, ...]) -> np.ndarray:
    """The time filters [(D, m), Wb, k] of the agent terms ``ks``: Pd_k^{(α)} h_{k,β,D}(v) for each degree D and
    each derivative m = (α, β) of ORDERS, h_{k,β,D}(v) = Σ_{l≤D−k} Q_l^{(β)}(0) Q_l(v) (Q [Wb, l], Qd and
    Pd [3, ·] the bases' derivatives at the centre); the terms that vanish by parity left out."""
    qs, ps = float(np.max(np.abs(Qd))), float(np.max(np.abs(Pd)))
    F = np.zeros((len(degrees), len(ORDERS), Q.shape[0], len(ks)))
    for di, D in enumerate(degrees):
        for m, (al, be) in enumerate(ORDERS):
            for c, k in enumerate(ks):
                ls = [q for q in range(min(D - k, Q.shape[1] - 1) + 1) if abs(Qd[be, q]) > ZERO * qs]
                if ls and abs(Pd[al, k]) > ZERO * ps:
                    F[di, m, :, c] = Pd[al, k] * (Q[:, ls] @ Qd[be, ls])
    return F.reshape(-1, Q.shape[0], len(ks))


def centred_derivatives(
    seg: np.ndarray, P: np.ndarray, Pd: np.ndarray, Q: np.ndarray, Qd: np.ndarray, degrees: tuple[int, ...]
) -> dict[int, np.ndarray]:
    """r_u, r_v, r_uu, r_uv, r_vv [5, 3, n] of the degree-D fits (each D of ``degrees``) at the points whose
    windows are centred in ``seg`` [rows, agents, 3] (the output rows and agents, row-major; seg holds the
    window's half-widths around them), from the bases P [Wa, k], Q [Wb, l] and their derivatives at the
    centre Pd [3, k], Qd [3, l]. Every value must be finite (:func:`nonfinite_windows` marks the rest)."""
    Wa, Wb = P.shape[0], Q.shape[0]
    rows, agents = seg.shape[0] - Wb + 1, seg.shape[1] - Wa + 1
    out = np.empty((len(degrees), len(ORDERS), 3, rows, agents))
    # P_k^{(α)}(0) vanishes unless k + α is even: the even and the odd k each feed their own derivatives
    groups = [list(range(0, P.shape[1], 2)), list(range(1, P.shape[1], 2))]
    part = np.ascontiguousarray(seg.transpose(1, 2, 0))  # [agents + Wa − 1, 3, R]
    along = toeplitz_correlate(part.reshape(part.shape[0], 1, -1), P.T[:, :, None])  # [agents, k, 3·R]
    along = along.reshape(agents, P.shape[1], 3, seg.shape[0])
    for ks in groups:
        F = time_filters(Q, Qd, Pd, ks, degrees)
        used = np.flatnonzero(np.any(F != 0, axis=(1, 2)))
        A = np.ascontiguousarray(along[:, ks].transpose(3, 1, 2, 0))  # [R, k, 3, agents]
        Y = toeplitz_correlate(A.reshape(seg.shape[0], len(ks), -1), F[used], TIME_BLOCK)
        Y = Y.reshape(rows, len(used), 3, agents)
        for o, f in enumerate(used):
            out[f // len(ORDERS), f % len(ORDERS)] = Y[:, o].transpose(1, 0, 2)
    flat = out.reshape(len(degrees), len(ORDERS), 3, rows * agents)
    return {D: flat[di] for di, D in enumerate(degrees)}


def shifted_derivatives(
    seg: np.ndarray, P: np.ndarray, Pd: np.ndarray, Q: np.ndarray, Qds: np.ndarray, degrees: tuple[int, ...]
) -> dict[int, np.ndarray]:
    """:func:`centred_derivatives` [q, agents, 5, 3] for the rows of an edge band: their windows share the
    rows of ``seg`` [Wb, agents + Wa − 1, 3] (shifted inwards), each row q has its own offset, so its own
    basis derivatives Qds[q] [3, l]; the agents' windows are centred. One correlation along the agents, then
    one product over the window's rows for every offset."""
    Wa, Wb = P.shape[0], Q.shape[0]
    agents = seg.shape[1] - Wa + 1
    part = np.ascontiguousarray(seg.transpose(1, 0, 2))
    along = toeplitz_correlate(part.reshape(part.shape[0], 1, -1), P.T[:, :, None])  # [agents, k, Wb·3]
    A = np.ascontiguousarray(along.reshape(agents, P.shape[1], Wb, 3).transpose(2, 1, 0, 3)).reshape(
        Wb * P.shape[1], -1
    )
    ks = list(range(P.shape[1]))
    F = np.stack([time_filters(Q, Qd, Pd, ks, degrees) for Qd in Qds])  # [q, (D, m), Wb, k]
    Y = (F.reshape(-1, Wb * P.shape[1]) @ A).reshape(len(Qds), len(degrees), len(ORDERS), agents, 3)
    return {D: np.moveaxis(Y[:, di], 1, 2) for di, D in enumerate(degrees)}


def nonfinite_windows(seg: np.ndarray, Wa: int, Wb: int) -> np.ndarray:
    """Whether each centred window of ``seg`` [rows, agents, 3] (output rows × agents, row-major) holds a
    non-finite point: a box count of them (exact, in integers), so a bad point spoils only its windows."""
    bad = ~np.isfinite(seg).all(axis=-1)
    if not bad.any():
        return np.zeros((seg.shape[0] - Wb + 1) * (seg.shape[1] - Wa + 1), dtype=bool)
    c = np.pad(np.cumsum(np.cumsum(bad, axis=0, dtype=np.int64), axis=1), ((1, 0), (1, 0)))
    box = c[Wb:, Wa:] - c[:-Wb, Wa:] - c[Wb:, :-Wa] + c[:-Wb, :-Wa]
    return np.asarray(box.ravel() > 0)
