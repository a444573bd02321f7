"""What a swarm run returns (:class:`SwarmResult`) and what ``geoswarm simulate`` writes (:class:`SimulateSummary`):
frozen dataclasses whose ``to_json()`` is the documented record (docs/swarm.md, docs/cli.md)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .estimators import EstimatorStats

NO_ESTIMATE = "no_estimate"  # the run finished, but an estimator kept no point (the record's ``reason`` says why)


@dataclass(frozen=True)
class Conjugate:
    """How many orthogonal geodesics reach a zero of J, and the first arc length at which one does."""

    geodesics_with_zero: int
    min_s: float | None

    def to_json(self) -> dict[str, Any]:
        """``{"geodesics_with_zero", "min_s"}``."""
        return {"geodesics_with_zero": self.geodesics_with_zero, "min_s": self.min_s}


@dataclass(frozen=True)
class SwarmResult:
    """One run of the swarm: each estimator's statistics, the conjugate points (``roots``: the zeros of J
    along each orthogonal geodesic, keyed by its time index as text), the wall time, and the arrays of
    agents.npz (``t``, ``x``, ``K``, ``J``, ``kappa_<estimator>``, ``E_<estimator>`` for those with an error
    bar); ``sim_s`` the part of the wall time before the ``jet`` estimator (not in the record); ``reason``
    the one line saying why an estimator kept no point (None when each kept some: :func:`no_estimate_reason`)."""

    estimators: dict[str, EstimatorStats]
    conjugate: Conjugate
    roots: dict[str, list[float]]
    wall_s: float
    arrays: dict[str, np.ndarray] = field(repr=False)
    sim_s: float | None = None
    reason: str | None = None

    @property
    def status(self) -> str:
        """``ok``, or ``no_estimate`` when an estimator kept no point (docs/swarm.md, "Status")."""
        return "ok" if self.reason is None else NO_ESTIMATE

    def to_json(self) -> dict[str, Any]:
        """The statistics as ``summary.json`` holds them (no arrays, no roots)."""
        rec = {
            "status": self.status,
            "estimators": {k: v.to_json() for k, v in self.estimators.items()},
            "conjugate": self.conjugate.to_json(),
            "wall_s": self.wall_s,
        }
        return rec | ({"reason": self.reason} if self.reason is not None else {})


@dataclass(frozen=True)
class SimulateSummary:
    """``summary.json`` of a simulate run: the config block, and the statistics once the run finished
    (``status`` failed, with the one-line ``error``, when it did not; ``no_estimate``, with the one-line
    ``reason``, when an estimator kept no point)."""

    config: dict[str, Any]
    estimators: dict[str, EstimatorStats] = field(default_factory=dict)
    conjugate: Conjugate | None = None
    wall_s: float | None = None
    status: str = "failed"
    error: str | None = None
    reason: str | None = None

    def to_json(self) -> dict[str, Any]:
        """Exactly the ``summary.json`` record (keys in the documented order)."""
        rec: dict[str, Any] = {
            "status": self.status,
            "config": self.config,
            "estimators": {k: v.to_json() for k, v in self.estimators.items()},
            "conjugate": None if self.conjugate is None else self.conjugate.to_json(),
            "wall_s": self.wall_s,
        }
        if self.reason is not None:
            rec["reason"] = self.reason
        if self.error is not None:
            rec["error"] = self.error
        return rec
