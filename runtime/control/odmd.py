"""Online dynamic mode decomposition (Zhang et al. 2019), a superset of the ``odmd`` package's ``OnlineDMD``.

With weighting ρ = 1 each update is exact recursive least squares: A = Y X⁺
over all snapshot pairs so far. With ρ ∈ (0, 1) it minimises
Σ ρ^{k−i} |y_i − A x_i|² and stores P = (ρ Σ ρ^{k−i} x_i x_iᵀ)⁻¹ (docs/online_dmd.md).

P is kept exactly symmetric. Without that, the two products P x xᵀ P of an
update round differently in (i, j) and (j, i), the division by ρ < 1 amplifies
the difference every step, and A drifts away from the weighted least-squares
solution. The update runs in place through BLAS: ``dsymv`` for P x and
``dsyr`` for the rank-1 change, both on the upper triangle only (so P is
symmetric by construction), and ``dger`` for A; at every n this is faster
than NumPy's outer products. From n = ``SINGLE_THREAD_N`` on, the update runs on one BLAS thread
(:mod:`.blas_threads`): OpenBLAS would spread these calls over its threads, whose wake-up costs more than
the O(n²) work they share.
``InputError`` is a ``ValueError``, as ``odmd`` raises.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.linalg import blas

from geoswarm.codegen.errors import InputError

from .blas_threads import blas_switch

# OpenBLAS threads dger from m·n > 8192 (n = 91) and dgemv from 9216: below, the update is single-threaded
# by itself and the 4-12 µs of a switch would be lost; from n = 91 on the default 2 threads took 1.5-5 ms an
# update on a busy 2-core machine, one thread 30-60 µs (docs/online_dmd.md).
SINGLE_THREAD_N = 91


class OnlineDMD:
    """``OnlineDMD(n, weighting=1.0)``: ``.initialize(Xp, Yp)``, ``.update(x, y)``, ``.predict(x)``, ``.A``,
    ``.P``, ``.cond()``, ``.ready``, ``.computemodes()``, ``.timestep``.

    Unlike ``odmd`` (default weighting 0.9) the default is exact least squares.
    Without ``initialize`` the model starts from ghost snapshots of size 1e-15
    (P = 1e15·I), as ``odmd`` does, and is ``ready`` after 2n pairs.
    """

    def __init__(self, n: int, weighting: float = 1.0) -> None:
        if not isinstance(n, (int, np.integer)) or n < 1:
            raise InputError(f"state size n must be a positive integer, got {n!r}")
        weighting = float(weighting)
        if not 0 < weighting <= 1:
            raise InputError(f"weighting must be in (0, 1], got {weighting}")
        self.n, self.weighting = int(n), weighting
        self.A = np.zeros((self.n, self.n), order="F")
        self._P = np.asfortranarray(np.eye(self.n) * 1e15)  # upper triangle is the truth; see ``P``
        self._upper = np.triu(np.ones((self.n, self.n), dtype=bool))
        self.timestep = 0

    @property
    def ready(self) -> bool:
        """True once the model has seen 2n snapshot pairs (as ``odmd`` defines it)."""
        return self.timestep >= 2 * self.n

    @property
    def P(self) -> np.ndarray:
        """The stored inverse (weighted) covariance (ρ Σ ρ^{k−i} x_i x_iᵀ)⁻¹, exactly symmetric."""
        upper = np.triu(self._P)  # the updates maintain the upper triangle only
        return upper + np.triu(upper, 1).T

    def _check(self, *arrays: np.ndarray) -> None:
        for a in arrays:
            if not np.all(np.isfinite(a)):
                raise InputError("online DMD got non-finite data (NaN or Inf)")

    def initialize(self, Xp: Any, Yp: Any, ridge: float = 0.0) -> OnlineDMD:
        """Batch start from snapshot columns: P₀ = (X Λ Xᵀ + ridge·I)⁻¹ / ρ, A₀ = Y Λ Xᵀ (X Λ Xᵀ + ridge·I)⁻¹.

        Λ = diag(ρ^{k−1}, …, 1). A singular X Λ Xᵀ raises ``InputError`` saying how
        many informative snapshots are needed, unless ``ridge > 0`` regularises it.
        """
        X, Y = np.atleast_2d(np.asarray(Xp, float)), np.atleast_2d(np.asarray(Yp, float))
        if X.shape != Y.shape or X.shape[0] != self.n:
            raise InputError(f"X and Y must both be {self.n} x k snapshot matrices, got {X.shape} and {Y.shape}")
        self._check(X, Y)
        k = X.shape[1]
        lam = self.weighting ** np.arange(k - 1, -1, -1)
        C = (X * lam) @ X.T + ridge * np.eye(self.n)
        rank = np.linalg.matrix_rank(X)
        if ridge == 0 and rank < self.n:
            raise InputError(
                f"the initial window X Xᵀ is singular (rank {rank} < n = {self.n}): online DMD needs "
                f"at least {self.n} linearly independent snapshots, got {k} spanning only {rank} "
                "dimension(s)"
            )
        Cinv = np.linalg.inv(C)
        Cinv = (Cinv + Cinv.T) / 2
        self.A = np.asfortranarray(((Y * lam) @ X.T) @ Cinv)
        self._P = np.asfortranarray(Cinv / self.weighting)
        self.timestep = k
        return self

    def update(self, x: Any, y: Any) -> OnlineDMD:
        """Rank-1 update: γ = 1/(1 + xᵀPx), A ← A + γ(y − Ax)xᵀP, P ← (P − γ P x xᵀ P)/ρ."""
        x = x if type(x) is np.ndarray and x.dtype == float else np.asarray(x, float)
        y = y if type(y) is np.ndarray and y.dtype == float else np.asarray(y, float)
        if x.shape != (self.n,) or y.shape != (self.n,):
            x, y = x.reshape(self.n), y.reshape(self.n)
        total = x.sum() + y.sum()
        if total != total or abs(total) == np.inf:  # cheap screen; the exact check only when it trips
            self._check(x, y)
        switch = blas_switch() if self.n >= SINGLE_THREAD_N else None
        if switch is None:
            self._update_blas(x, y)
        else:
            before = switch.single()
            try:
                self._update_blas(x, y)
            finally:
                switch.restore(before)
        self.timestep += 1
        return self

    def _update_blas(self, x: np.ndarray, y: np.ndarray) -> None:
        Px = blas.dsymv(1.0, self._P, x, lower=0)
        gamma = 1.0 / (1.0 + x @ Px)
        resid = y - blas.dgemv(1.0, self.A, x)
        self.A = blas.dger(gamma, resid, Px, a=self.A, overwrite_a=1)
        self._P = blas.dsyr(-gamma, Px, a=self._P, lower=0, overwrite_a=1)
        if self.weighting != 1.0:  # only the maintained triangle: the other one is never read
            np.multiply(self._P, 1.0 / self.weighting, out=self._P, where=self._upper)

    def predict(self, x: Any) -> np.ndarray:
        """ŷ = A x."""
        y: np.ndarray = self.A @ np.asarray(x, float)
        return y

    def computemodes(self) -> tuple[np.ndarray, np.ndarray]:
        """DMD eigenvalues and modes of the current A (``np.linalg.eig``); the model must be ``ready``."""
        if not self.ready:
            raise InputError(f"online DMD is not ready: it has seen {self.timestep} snapshot pairs, needs {2 * self.n}")
        return np.linalg.eig(self.A)

    def cond(self) -> float:
        """2-norm condition number of the symmetric P (ratio of extreme |eigenvalues|)."""
        ev = np.abs(np.linalg.eigvalsh(self._P, UPLO="U"))
        return float(ev.max() / ev.min()) if ev.min() > 0 else float("inf")


class BatchedOnlineDMD:
    """``m`` independent online-DMD models of size ``n``, updated together: ``A`` and ``P`` are (m, n, n).

    The same recursion as :class:`OnlineDMD`, one NumPy operation per step for all models instead of a
    Python call per model: γ = 1/(1 + xᵀPx), A ← A + γ(y − Ax)(Px)ᵀ, P ← (P − γ (Px)(Px)ᵀ)/ρ. The outer
    product (Px)(Px)ᵀ is formed once, so it is exactly symmetric and P stays exactly symmetric.
    """

    def __init__(self, m: int, n: int, weighting: float = 1.0) -> None:
        if not isinstance(m, (int, np.integer)) or m < 1:
            raise InputError(f"the number of models m must be a positive integer, got {m!r}")
        single = OnlineDMD(n, weighting)  # validates n and the weighting
        self.m, self.n, self.weighting = int(m), single.n, single.weighting
        self.A = np.zeros((self.m, self.n, self.n))
        self.P = np.tile(np.eye(self.n) * 1e15, (self.m, 1, 1))
        self.timestep = 0

    @staticmethod
    def singular(X: np.ndarray) -> np.ndarray:
        """Which of the (m, n, k) snapshot windows span fewer than n dimensions (rank of each X)."""
        low: np.ndarray = np.linalg.matrix_rank(X) < X.shape[1]
        return low

    def initialize(self, X: Any, Y: Any, ridge: Any = 0.0) -> BatchedOnlineDMD:
        """Batch start of every model from its (n, k) window: as :meth:`OnlineDMD.initialize`, with ``ridge``
        a number or one per model; a singular window with no ridge raises ``InputError`` naming the model."""
        X, Y = np.asarray(X, float), np.asarray(Y, float)
        if X.shape != Y.shape or X.ndim != 3 or X.shape[:2] != (self.m, self.n):
            raise InputError(f"X and Y must both be {self.m} x {self.n} x k windows, got {X.shape} and {Y.shape}")
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(Y))):
            raise InputError("online DMD got non-finite data (NaN or Inf)")
        ridge = np.broadcast_to(np.asarray(ridge, float), (self.m,))
        bad = np.nonzero(self.singular(X) & (ridge == 0))[0]
        if bad.size:
            raise InputError(
                f"the initial window X Xᵀ of model {int(bad[0])} is singular: online DMD needs at least "
                f"{self.n} linearly independent snapshots"
            )
        k = X.shape[2]
        lam = self.weighting ** np.arange(k - 1, -1, -1)
        C = (X * lam) @ X.transpose(0, 2, 1) + ridge[:, None, None] * np.eye(self.n)
        Cinv = np.linalg.inv(C)
        Cinv = (Cinv + Cinv.transpose(0, 2, 1)) / 2
        self.A = ((Y * lam) @ X.transpose(0, 2, 1)) @ Cinv
        self.P = Cinv / self.weighting
        self.timestep = k
        return self

    def update(self, x: Any, y: Any) -> BatchedOnlineDMD:
        """One rank-1 update of every model with its pair (rows of the (m, n) arrays ``x`` and ``y``)."""
        x, y = np.asarray(x, float).reshape(self.m, self.n), np.asarray(y, float).reshape(self.m, self.n)
        if not (np.isfinite(x.sum()) and np.isfinite(y.sum())):
            raise InputError("online DMD got non-finite data (NaN or Inf)")
        Px = np.einsum("mij,mj->mi", self.P, x)
        gamma = 1.0 / (1.0 + np.einsum("mi,mi->m", x, Px))
        resid = y - np.einsum("mij,mj->mi", self.A, x)
        self.A += (gamma[:, None] * resid)[:, :, None] * Px[:, None, :]
        self.P -= gamma[:, None, None] * (Px[:, :, None] * Px[:, None, :])
        if self.weighting != 1.0:
            self.P *= 1.0 / self.weighting
        self.timestep += 1
        return self

    def predict(self, x: Any, h: int = 1) -> np.ndarray:
        """ŷ = A^h x for every model (rows of the (m, n) array ``x``)."""
        Ah = self.A if h == 1 else np.linalg.matrix_power(self.A, h)
        y: np.ndarray = np.einsum("mij,mj->mi", Ah, np.asarray(x, float))
        return y

    def cond(self) -> np.ndarray:
        """The 2-norm condition number of every P (ratio of extreme |eigenvalues|; inf when singular)."""
        ev = np.abs(np.linalg.eigvalsh(self.P))
        lo, hi = ev.min(axis=1), ev.max(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(lo > 0, hi / np.where(lo > 0, lo, 1.0), np.inf)
