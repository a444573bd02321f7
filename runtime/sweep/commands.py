"""The commands a sweep can run (docs/sweep.md), one registry entry each: how a cell's parameters become the
typed config that travels to a worker, the task that runs it there, and the row type whose fields are the
table's result columns. Nothing else spells a column name."""

from __future__ import annotations

import typing
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any, Generic, TypeVar

from geoswarm.codegen.manifest import Manifest
from geoswarm.runtime.backends import Backend
from geoswarm.runtime.control import PREDICTORS, ControlConfig, FollowerRow, run_control
from geoswarm.runtime.swarm import ESTIMATORS, Conjugate, EstimatorStats, SwarmConfig, run_swarm

from .spec import configs

C = TypeVar("C")
R = TypeVar("R")
Column = tuple[str, str]  # name, Arrow type ("float64", "int64", "string", "bool")
_ARROW = {"float": "float64", "int": "int64", "str": "string", "bool": "bool"}


def _columns(record: type, prefix: str, skip: tuple[str, ...] = ()) -> list[Column]:
    """The fields of a result dataclass as columns ``prefix + name``, typed from their annotations (an
    optional number is the same column; a failed run has every column null)."""
    hints = typing.get_type_hints(record)
    out = []
    for f in fields(record):
        if f.name in skip:
            continue
        base = [a for a in typing.get_args(hints[f.name]) if a is not type(None)] or [hints[f.name]]
        out.append((f"{prefix}{f.name}", _ARROW[base[0].__name__]))
    return out


@dataclass(frozen=True)
class SimulateRow:
    """A simulate cell's results: each estimator's statistics and the conjugate points; ``reason`` why an
    estimator kept no point (the row's status is then ``no_estimate``, the reason in its error column)."""

    estimators: dict[str, EstimatorStats]
    conjugate: Conjugate
    reason: str | None = None

    @staticmethod
    def columns() -> list[Column]:
        """``<estimator>_<statistic>`` for every estimator, then ``conjugate_<field>``."""
        cols = [c for e in ESTIMATORS for c in _columns(EstimatorStats, f"{e}_")]
        return cols + _columns(Conjugate, "conjugate_")

    def values(self) -> dict[str, Any]:
        """The row's value of every column."""
        out = {f"{e}_{k}": v for e, st in self.estimators.items() for k, v in st.to_json().items()}
        return out | {f"conjugate_{k}": v for k, v in self.conjugate.to_json().items()}


@dataclass(frozen=True)
class ControlRow:
    """A control cell's results: the first follower's row under each predictor."""

    first: tuple[FollowerRow, ...]

    @staticmethod
    def columns() -> list[Column]:
        """``<predictor>_<metric>`` for every predictor and metric of a follower's row."""
        return [c for p in PREDICTORS for c in _columns(FollowerRow, f"{p}_", skip=("follower", "predictor"))]

    def values(self) -> dict[str, Any]:
        """The row's value of every column."""
        skip = ("follower", "predictor")
        return {f"{r.predictor}_{k}": v for r in self.first for k, v in r.to_json().items() if k not in skip}


def simulate_row(lib: Backend, cfg: SwarmConfig) -> SimulateRow:
    """A simulate cell on a worker (with the ``jet`` estimator, as ``geoswarm simulate``)."""
    r = run_swarm(lib, cfg, jet=True)
    return SimulateRow(r.estimators, r.conjugate, r.reason)


def control_row(lib: Backend, cfgs: tuple[SwarmConfig, ControlConfig]) -> ControlRow:
    """A control cell on a worker."""
    return ControlRow(run_control(lib, *cfgs).first())


def _simulate_config(manifest: Manifest, params: dict[str, Any]) -> SwarmConfig:
    cfg, _ = configs("simulate", manifest, params)
    return cfg


def _control_config(manifest: Manifest, params: dict[str, Any]) -> tuple[SwarmConfig, ControlConfig]:
    cfg, cc = configs("control", manifest, params)
    assert cc is not None  # configs() builds a ControlConfig for every control cell
    return cfg, cc


@dataclass(frozen=True)
class Command(Generic[C, R]):
    """A sweep command: ``config(manifest, params)`` builds what travels to a worker, ``task(lib, config)``
    runs it there, ``columns()`` are the table's result columns and ``values(row)`` a row's values of them."""

    config: Callable[[Manifest, dict[str, Any]], C]
    task: Callable[[Backend, C], R]
    columns: Callable[[], list[Column]]
    values: Callable[[R], dict[str, Any]]


COMMANDS: dict[str, Command[Any, Any]] = {
    "simulate": Command(_simulate_config, simulate_row, SimulateRow.columns, SimulateRow.values),
    "control": Command(_control_config, control_row, ControlRow.columns, ControlRow.values),
}
