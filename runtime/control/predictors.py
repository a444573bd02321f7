"""The velocity predictors of the control loop (docs/online_dmd.md): online DMD with a fallback, and baselines."""

from __future__ import annotations

from collections import deque

import numpy as np

from .config import ControlConfig as ControlConfig  # re-exported: the loop and the package import it here
from .odmd import BatchedOnlineDMD

PREDICTORS = (
    "odmd",
    "odmd_paper",
    "odmd_rho0.9",
    "odmd_rho0.5",
    "constant_velocity",
    "linear_extrapolation",
    "batch_dmd",
)


class Predictor:
    """Linear extrapolation ``y + h(y − y_prev)`` and constant velocity ``y`` for m followers at once (rows);
    DMD predictors extend it. Every method takes and returns (m, 2) arrays."""

    def __init__(self, kind: str, m: int, memory: int = 2) -> None:
        self.kind, self.m = kind, m
        self.fallback = np.zeros(m, bool)
        self.note = ""  # about the first follower, as the summary reports it
        self.ys: deque[np.ndarray] = deque(maxlen=memory)

    def start(self, window: np.ndarray) -> None:
        """Begin from the first window of k + 1 velocities, shape (k + 1, m, 2)."""
        self.ys.extend(window)

    def _extrapolate(self, h: int) -> np.ndarray:
        y, prev = self.ys[-1], self.ys[-2]
        return y if self.kind == "constant_velocity" else y + h * (y - prev)

    def predict(self, h: int = 1) -> np.ndarray:
        """The velocities predicted ``h`` periods ahead of the last ones."""
        return self._extrapolate(h)

    def update(self, y_next: np.ndarray) -> None:
        """Take the measured next velocities (the correction law replaces the predictions with them)."""
        self.ys.append(y_next)


class DMDPredictor(Predictor):
    """Online DMD per follower (one batched model set) with optional fallback to linear extrapolation while
    cond(P) exceeds the threshold."""

    def __init__(self, kind: str, m: int, rho: float, switch: bool, threshold: float) -> None:
        super().__init__("linear_extrapolation", m)
        self.name, self.rho, self.switch, self.threshold = kind, rho, switch, threshold
        self.model = BatchedOnlineDMD(m, 2, rho)
        self.dead = np.zeros(m, bool)  # the paper's algorithm cannot start on a singular window

    def start(self, window: np.ndarray) -> None:
        super().start(window)
        X, Y = window[:-1].transpose(1, 2, 0), window[1:].transpose(1, 2, 0)  # (m, 2, k)
        singular = self.model.singular(X)
        scale = np.maximum(1.0, np.einsum("mik,mik->m", X, X))
        if self.switch:
            ridge = np.where(singular, 1e-9 * scale, 0.0)
            if singular[0]:
                self.note = "singular first window: regularised start, fallback until the data are informative"
        else:  # no fallback: a singular window leaves that follower without a model (NaN predictions)
            self.dead = singular
            ridge = np.where(singular, scale, 0.0)
            if singular[0]:
                rank = int(np.linalg.matrix_rank(X[0]))
                self.note = (
                    f"the initial window X Xᵀ is singular (rank {rank} < n = 2): online DMD needs at least 2 "
                    f"linearly independent snapshots, got {X.shape[2]} spanning only {rank} dimension(s)"
                )
        self.model.initialize(X, Y, ridge)
        self._refresh()

    def _refresh(self) -> None:
        self.fallback = self.switch & ~(self.model.cond() <= self.threshold)

    def predict(self, h: int = 1) -> np.ndarray:
        out = self.model.predict(self.ys[-1], h)
        if self.fallback.any():
            out = np.where(self.fallback[:, None], self._extrapolate(h), out)
        out[self.dead] = np.nan
        return out

    def update(self, y_next: np.ndarray) -> None:
        self.model.update(self.ys[-1], y_next)
        self._refresh()
        super().update(y_next)


class BatchDMD(Predictor):
    """DMD refitted every step over a sliding window of the last k snapshot pairs: A = Y X⁺ (per follower)."""

    def __init__(self, m: int, k: int) -> None:
        super().__init__("batch_dmd", m, memory=k + 1)

    def predict(self, h: int = 1) -> np.ndarray:
        W = np.stack(self.ys)  # (k + 1, m, 2)
        X, Y = W[:-1].transpose(1, 2, 0), W[1:].transpose(1, 2, 0)
        A = Y @ np.linalg.pinv(X)
        y: np.ndarray = np.einsum("mij,mj->mi", np.linalg.matrix_power(A, h), self.ys[-1])
        return y


def make_predictor(name: str, cc: ControlConfig, m: int) -> Predictor:
    """The predictor called ``name`` (one of :data:`PREDICTORS`) for ``m`` followers, configured from ``cc``."""
    if name == "odmd":
        return DMDPredictor(name, m, cc.rho, cc.switch, cc.threshold)
    if name.startswith("odmd"):
        return DMDPredictor(name, m, 1.0 if name == "odmd_paper" else float(name[len("odmd_rho") :]), False, np.inf)
    if name == "batch_dmd":
        return BatchDMD(m, cc.k)
    return Predictor(name, m)
