"""What a curvature map returns: each method's scaled error (:class:`MethodError`), the grid's errors
(:class:`MapErrors`, what :func:`~.map.assemble` computes) and the ``summary.json`` of ``geoswarm map``
(:class:`MapSummary`); ``to_json()`` gives the documented records (docs/maps.md)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any


@dataclass(frozen=True)
class MethodError:
    """One method's map against the exact K: the fraction of cells it covers, the median and 90th percentile
    of ``100·|κ̂ − K| / max|K|`` over them (None when it covers none), and the points it pooled; for a method
    with an error bar E (``jet``), the median of ``100·E / max|K|`` over the covered cells and the calibration,
    the share of them with |κ̂ − K| ≤ 2E (None for a method without one)."""

    coverage: float
    median_scaled_pct: float | None
    p90_scaled_pct: float | None
    points: int
    error_bar_median: float | None = None
    calibration: float | None = None

    def to_json(self) -> dict[str, Any]:
        """The method's record in ``summary.json``."""
        return asdict(self)


@dataclass(frozen=True)
class JetChoice:
    """What the map's jet used: its radius (chart units) and degree, chosen from the noise unless given, the
    measured samples it pooled over every pass, the library's noise model, and the CPU seconds of the call."""

    radius: float
    degree: int
    samples: int
    model: str
    cpu_s: float

    def to_json(self) -> dict[str, Any]:
        """The jet's record in ``summary.json``."""
        return asdict(self)


@dataclass(frozen=True)
class MapErrors:
    """The errors of every estimator's map and of the mesh angle defect, the coverage of the chosen
    estimator, max|K| over the grid (the scale of every error), and the jet's record (its radius, degree,
    pooled samples, noise model and CPU time)."""

    estimators: dict[str, MethodError]
    mesh: MethodError
    coverage: float
    max_abs_K: float
    jet: JetChoice | None = None


@dataclass(frozen=True)
class MapSummary:
    """``summary.json`` of a map: the config block, and the errors and wall time once the map is made
    (``status`` failed, with the one-line ``error``, when it was not; ``no_estimate``, with the one-line
    ``reason``, when K ≡ 0 on the grid or the chosen estimator covers no cell)."""

    config: dict[str, Any]
    errors: MapErrors | None = None
    wall_s: float | None = None
    status: str = "failed"
    error: str | None = None
    reason: str | None = None  # why the map has no estimate (status ``no_estimate``)

    def to_json(self) -> dict[str, Any]:
        """Exactly the ``summary.json`` record (keys in the documented order)."""
        e = self.errors
        rec: dict[str, Any] = {
            "status": self.status,
            "config": self.config,
            "coverage": e.coverage if e else None,
            "estimators": {k: v.to_json() for k, v in e.estimators.items()} if e else {},
            "mesh": e.mesh.to_json() if e else None,
            "wall_s": self.wall_s,
        }
        if e is not None:
            rec["max_abs_K"] = e.max_abs_K
            if e.jet is not None:
                rec["jet"] = e.jet.to_json()
        if self.reason is not None:
            rec["reason"] = self.reason
        if self.error is not None:
            rec["error"] = self.error
        return rec
