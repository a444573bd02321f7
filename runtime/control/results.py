"""What the control loop returns: one predictor's run (:class:`PredictorRun`), a follower's metrics
(:class:`FollowerRow`, a row of followers.csv), a whole run (:class:`ControlResult`) and the ``summary.json``
of ``geoswarm control`` (:class:`ControlSummary`); ``to_json()`` gives the documented records."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np


@dataclass(frozen=True)
class PredictorRun:
    """One predictor on every follower: one-step and 10-step predictions (J + 1, N, 2), the fallback record
    (J + 1, N), and its note about the first follower ('' when it has none)."""

    one: np.ndarray
    ten: np.ndarray
    fallback: np.ndarray
    note: str


@dataclass(frozen=True)
class FollowerRow:
    """One follower under one predictor: prediction errors in % of the ideal velocity, the fraction of steps
    on the fallback, the steps without a finite prediction, and the formation error (chart units)."""

    follower: int
    predictor: str
    one_step_mean_pct: float | None
    one_step_max_pct: float | None
    open_loop10_max_pct: float | None
    fallback_fraction: float
    nan_count: int
    formation_max: float | None
    formation_rms: float | None

    def to_json(self) -> dict[str, Any]:
        """The row of followers.csv, by column."""
        return asdict(self)

    def prediction(self) -> dict[str, Any]:
        """The five prediction numbers a summary gives per predictor."""
        return {k: getattr(self, k) for k in FOLLOWER_FIELDS[2:7]}


FOLLOWER_FIELDS = [f.name for f in fields(FollowerRow)]


@dataclass(frozen=True)
class ControlResult:
    """Every predictor on every follower (``rows``), the first follower's ideal velocity and each predictor's
    one-step series over ``t``, and the predictors' notes."""

    rows: tuple[FollowerRow, ...]
    ideal: np.ndarray
    t: np.ndarray
    series: dict[str, np.ndarray]
    notes: dict[str, str]

    def first(self) -> tuple[FollowerRow, ...]:
        """The first follower's rows, one per predictor, in order."""
        return tuple(r for r in self.rows if r.follower == 1)


@dataclass(frozen=True)
class ControlSummary:
    """``summary.json`` of a control run: the config block and the first follower's numbers per predictor
    (``status`` failed, with the one-line ``error``, when the run did not finish)."""

    config: dict[str, Any]
    first: tuple[FollowerRow, ...] = ()
    notes: dict[str, str] = field(default_factory=dict)
    status: str = "failed"
    error: str | None = None

    def to_json(self) -> dict[str, Any]:
        """Exactly the ``summary.json`` record (keys in the documented order)."""
        rec: dict[str, Any] = {
            "status": self.status,
            "config": self.config,
            "predictors": {r.predictor: r.prediction() for r in self.first},
            "formation": {r.predictor: {"max": r.formation_max, "rms": r.formation_rms} for r in self.first},
        }
        if self.notes:
            rec["notes"] = dict(self.notes)
        if self.error is not None:
            rec["error"] = self.error
        return rec
