"""The measurements of docs/sensing.md: a surface sampled on a grid (or any given samples), noise added by the
declared model, the jet at every sample, its errors and calibration against the exact K."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .calibration import calibration, relative_error, scaled_error
from .jet import jet_curvature

SIGMAS = (0.0, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2)
Field = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Row:
    """One noise level: the jet's radius and degree, median relative and scaled errors (%), calibration (the
    share within 2E), the points kept and the seconds the estimate took."""

    sigma: float
    radius: float
    degree: int
    median_rel_pct: float
    median_scaled_pct: float
    calibration: float
    kept: int
    seconds: float

    def line(self) -> str:
        """The row as a Markdown table line."""
        return (
            f"| {self.sigma:g} | {self.radius:.3g} | {self.degree} | {self.median_rel_pct:.3g} | "
            f"{self.median_scaled_pct:.3g} | {100 * self.calibration:.1f} | {self.kept} | {self.seconds:.2f} |"
        )


HEADER = "| σ | R | D | median rel. % | median scaled % | calibration % | kept | s |\n|---|---|---|---|---|---|---|---|"


def sincos(a: float = 2.0) -> tuple[Field, Field]:
    """F = sin(x/a) + cos(y/a) and its exact Gaussian curvature K = F_xx F_yy / (1 + |∇F|²)²."""

    def F(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return np.sin(x / a) + np.cos(y / a)

    def K(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        fx, fy = np.cos(x / a) / a, -np.sin(y / a) / a
        return (np.sin(x / a) * np.cos(y / a) / a**4) / (1 + fx**2 + fy**2) ** 2

    return F, K


def grid(h: float = 0.1, half: float = 4.0) -> tuple[np.ndarray, np.ndarray]:
    """The chart points (x, y) of a square grid of spacing h on [−half, half]², flattened."""
    g = np.arange(-half, half + h / 2, h)
    X, Y = np.meshgrid(g, g)
    return X.ravel(), Y.ravel()


def measured(
    F: Field, x: np.ndarray, y: np.ndarray, S: float, H: float, model: str, rng: np.random.Generator
) -> np.ndarray:
    """Measured points [M, 3] of the true chart points (x, y): ``ambient``, (x + n_x, y + n_y, F(x, y) + n_z);
    ``surface`` (as a map's passes), (x̃, ỹ, F(x̃, ỹ) + n_z) with x̃ = x + n_x; n_x, n_y ~ N(0, S²),
    n_z ~ N(0, H²)."""
    n = rng.standard_normal((len(x), 3))
    xs, ys = x + S * n[:, 0], y + S * n[:, 1]
    z = F(xs, ys) if model == "surface" else F(x, y)
    return np.column_stack([xs, ys, z + H * n[:, 2]])


def measure(
    F: Field,
    K: Field,
    x: np.ndarray,
    y: np.ndarray,
    sigmas: tuple[float, ...] = SIGMAS,
    model: str = "ambient",
    height: float | None = None,
    seed: int = 0,
    radius: float | None = None,
    degree: int | None = None,
    share: float = 0.25,
) -> list[Row]:
    """For each σ: noise of std σ on x, y (and ``height``·σ on the height when given, else σ), the jet at every
    measured point, against the exact K at the true point (``share``: see :func:`jet_curvature`)."""
    rng = np.random.default_rng(seed)
    K_true = K(x, y)
    rows = []
    for s in sigmas:
        H = s if height is None else height * s
        pts = measured(F, x, y, s, H, model, rng)
        t0 = time.process_time()
        est = jet_curvature(pts, pts, s, H, radius=radius, degree=degree, model=model, share=share)
        dt = time.process_time() - t0
        rel = relative_error(est, K_true)
        rows.append(
            Row(
                sigma=s,
                radius=float(est.radius[0]),
                degree=int(est.degree[0]),
                median_rel_pct=100 * float(np.median(rel)) if rel.size else float("nan"),
                median_scaled_pct=100 * float(np.median(scaled_error(est, K_true))),
                calibration=calibration(est, K_true),
                kept=int(rel.size),
                seconds=dt,
            )
        )
    return rows


def table(rows: list[Row]) -> str:
    """The rows as a Markdown table."""
    return "\n".join([HEADER, *(r.line() for r in rows)])
