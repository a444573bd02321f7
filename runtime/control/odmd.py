"""Online dynamic mode decomposition (Zhang et al. 2019), a superset of the ``odmd`` package's interface.

With weighting ρ = 1 each update is exact recursive least squares: A = Y X⁺
over all snapshot pairs so far. With ρ ∈ (0, 1) it minimises
Σ ρ^{k−i} |y_i − A x_i|² and stores P = (ρ Σ ρ^{k−i} x_i x_iᵀ)⁻¹ (docs/online_dmd.md).
``InputError`` is a ``ValueError``, as ``odmd`` raises.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from geoswarm.codegen.errors import InputError


class OnlineDMD:
    """``OnlineDMD(n, weighting=1.0)``: ``.initialize(X, Y)``, ``.update(x, y)``, ``.predict(x)``, ``.A``, ``.P``,
    ``.cond()``.

    Unlike ``odmd`` (default weighting 0.9) the default is exact least squares.
    """

    def __init__(self, n: int, weighting: float = 1.0) -> None:
        if not isinstance(n, (int, np.integer)) or n < 1:
            raise InputError(f"state size n must be a positive integer, got {n!r}")
        weighting = float(weighting)
        if not 0 < weighting <= 1:
            raise InputError(f"weighting must be in (0, 1], got {weighting}")
        self.n, self.weighting = int(n), weighting
        self.A = np.zeros((self.n, self.n))
        self._P = np.eye(self.n) * 1e15  # a vague prior, as odmd's ghost snapshots
        self.timestep = 0

    @property
    def P(self) -> np.ndarray:
        """The stored inverse (weighted) covariance (ρ Σ ρ^{k−i} x_i x_iᵀ)⁻¹."""
        return self._P

    def _check(self, *arrays: np.ndarray) -> None:
        for a in arrays:
            if not np.all(np.isfinite(a)):
                raise InputError("online DMD got non-finite data (NaN or Inf)")

    def initialize(self, X: Any, Y: Any, ridge: float = 0.0) -> OnlineDMD:
        """Batch start from snapshot columns: P₀ = (X Λ Xᵀ + ridge·I)⁻¹ / ρ, A₀ = Y Λ Xᵀ (X Λ Xᵀ + ridge·I)⁻¹.

        Λ = diag(ρ^{k−1}, …, 1). A singular X Λ Xᵀ raises ``ValueError`` saying how
        many informative snapshots are needed, unless ``ridge > 0`` regularises it.
        """
        X, Y = np.atleast_2d(np.asarray(X, float)), np.atleast_2d(np.asarray(Y, float))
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
        Cinv = (Cinv + Cinv.T) / 2  # exactly symmetric; the rank-1 updates then keep it so
        self.A = ((Y * lam) @ X.T) @ Cinv
        self._P = Cinv / self.weighting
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
        Px = self._P @ x
        gamma = 1.0 / (1.0 + x @ Px)
        self.A += np.outer(gamma * (y - self.A @ x), Px)
        self._P -= np.outer(gamma * Px, Px)
        if self.weighting != 1.0:
            self._P /= self.weighting
        self.timestep += 1
        return self

    def predict(self, x: Any) -> np.ndarray:
        """ŷ = A x."""
        return self.A @ np.asarray(x, float)

    def cond(self) -> float:
        """2-norm condition number of the symmetric P (ratio of extreme |eigenvalues|)."""
        ev = np.abs(np.linalg.eigvalsh(self._P))
        return float(ev.max() / ev.min()) if ev.min() > 0 else float("inf")
