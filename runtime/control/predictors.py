"""The velocity predictors of the control loop (docs/online_dmd.md): online DMD with a fallback, and baselines."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from geoswarm.codegen.errors import InputError
from geoswarm.runtime.swarm import SwarmConfig

from .odmd import OnlineDMD

PREDICTORS = (
    "odmd",
    "odmd_paper",
    "odmd_rho0.9",
    "odmd_rho0.5",
    "constant_velocity",
    "linear_extrapolation",
    "batch_dmd",
)


@dataclass
class ControlConfig:
    """The DMD side of a ``geoswarm control`` run (the lattice side is a SwarmConfig)."""

    k: int = 3
    data: str = "original"
    rho: float = 1.0
    noise: float = 0.0
    seed: int = 0
    switch: bool = True
    threshold: float = 1e6

    def validate(self, cfg: SwarmConfig) -> None:
        """Refuse values the loop cannot use, naming the parameter; ``cfg`` gives the number of steps."""
        if not isinstance(self.k, int) or self.k < 2:
            raise InputError(
                f"k must be at least 2 (got {self.k}): online DMD of a 2-D velocity needs 2 informative snapshots",
                param="k",
            )
        if self.data not in ("original", "approximate"):
            raise InputError(f"data must be original or approximate (got {self.data!r})", param="data")
        if not (math.isfinite(self.rho) and 0 < self.rho <= 1):
            raise InputError(f"rho must be in (0, 1] (got {self.rho})", param="rho")
        if not (math.isfinite(self.noise) and self.noise >= 0):
            raise InputError(f"noise must be a non-negative number (got {self.noise})", param="noise")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise InputError(f"seed must be a non-negative integer (got {self.seed})", param="seed")
        if cfg.steps < self.k + 2:
            raise InputError(
                f"T / ts gives {cfg.steps + 1} communication times; k = {self.k} needs at least {self.k + 3}", param="T"
            )


class Predictor:
    """Linear extrapolation ``y + h(y − y_prev)`` and constant velocity ``y``; DMD predictors extend it."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self.fallback = False
        self.note = ""
        self.ys: list[np.ndarray] = []

    def start(self, window: np.ndarray) -> None:
        """Begin from the first window of k + 1 velocities (rows)."""
        self.ys = list(window)

    def _extrapolate(self, h: int) -> np.ndarray:
        y, prev = self.ys[-1], self.ys[-2]
        return y if self.kind == "constant_velocity" else y + h * (y - prev)

    def predict(self, h: int = 1) -> np.ndarray:
        """The velocity predicted ``h`` periods ahead of the last one."""
        return self._extrapolate(h)

    def update(self, y_next: np.ndarray) -> None:
        """Take the measured next velocity (the correction law replaces the prediction with it)."""
        self.ys.append(y_next)


class DMDPredictor(Predictor):
    """Online DMD with optional fallback to linear extrapolation while cond(P) exceeds the threshold."""

    def __init__(self, kind: str, rho: float, switch: bool, threshold: float) -> None:
        super().__init__("linear_extrapolation")
        self.name, self.rho, self.switch, self.threshold = kind, rho, switch, threshold
        self.model: OnlineDMD | None = None

    def start(self, window: np.ndarray) -> None:
        super().start(window)
        X, Y = window[:-1].T, window[1:].T
        self.model = OnlineDMD(2, self.rho)
        try:
            self.model.initialize(X, Y)
        except InputError as exc:
            if not self.switch:  # the paper's algorithm cannot start: its step 2 needs (X Xᵀ)⁻¹
                self.model, self.note = None, str(exc)
                return
            self.model.initialize(X, Y, ridge=1e-9 * max(1.0, float(np.trace(X @ X.T))))
            self.note = "singular first window: regularised start, fallback until the data are informative"
        self._refresh()

    def _refresh(self) -> None:
        assert self.model is not None
        self.fallback = self.switch and not self.model.cond() <= self.threshold

    def predict(self, h: int = 1) -> np.ndarray:
        if self.model is None:
            return np.full(2, np.nan)
        if self.fallback:
            return self._extrapolate(h)
        return np.linalg.matrix_power(self.model.A, h) @ self.ys[-1]

    def update(self, y_next: np.ndarray) -> None:
        if self.model is not None:
            self.model.update(self.ys[-1], y_next)
            self._refresh()
        super().update(y_next)


class BatchDMD(Predictor):
    """DMD refitted every step over a sliding window of the last k snapshot pairs: A = Y X⁺."""

    def __init__(self, k: int) -> None:
        super().__init__("batch_dmd")
        self.k = k

    def predict(self, h: int = 1) -> np.ndarray:
        W = np.array(self.ys[-(self.k + 1) :])
        A = W[1:].T @ np.linalg.pinv(W[:-1].T)
        return np.linalg.matrix_power(A, h) @ self.ys[-1]


def make_predictor(name: str, cc: ControlConfig) -> Predictor:
    """The predictor called ``name`` (one of :data:`PREDICTORS`) configured from ``cc``."""
    if name == "odmd":
        return DMDPredictor(name, cc.rho, cc.switch, cc.threshold)
    if name.startswith("odmd"):
        return DMDPredictor(name, 1.0 if name == "odmd_paper" else float(name[len("odmd_rho") :]), False, np.inf)
    if name == "batch_dmd":
        return BatchDMD(cc.k)
    return Predictor(name)
