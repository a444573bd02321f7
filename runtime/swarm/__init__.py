"""The swarm of paper section III: lattice, curvature estimators, and the ``simulate`` run.

The names below load on first use (PEP 562): ``geoswarm simulate --help`` reads only ``SwarmConfig``'s
declarations, without NumPy or the backends.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .config import PAD, SwarmConfig, run_record
    from .estimators import ESTIMATORS, STENCIL_ESTIMATORS, WITH_ERROR_BAR, EstimatorStats, estimates, statistics
    from .lattice import Brackets, Lattice, build_lattice, conjugate_points, geodesic_distance, geodesic_distances
    from .results import Conjugate, SimulateSummary, SwarmResult
    from .simulate import run_swarm, simulate

_LAZY = {
    "PAD": "config",
    "SwarmConfig": "config",
    "run_record": "config",
    "ESTIMATORS": "estimators",
    "STENCIL_ESTIMATORS": "estimators",
    "WITH_ERROR_BAR": "estimators",
    "EstimatorStats": "estimators",
    "estimates": "estimators",
    "statistics": "estimators",
    "Brackets": "lattice",
    "Lattice": "lattice",
    "build_lattice": "lattice",
    "conjugate_points": "lattice",
    "geodesic_distance": "lattice",
    "geodesic_distances": "lattice",
    "Conjugate": "results",
    "SimulateSummary": "results",
    "SwarmResult": "results",
    "run_swarm": "simulate",
    "simulate": "simulate",
}

__all__ = [
    "ESTIMATORS",
    "PAD",
    "STENCIL_ESTIMATORS",
    "WITH_ERROR_BAR",
    "Brackets",
    "Conjugate",
    "EstimatorStats",
    "Lattice",
    "SimulateSummary",
    "SwarmConfig",
    "SwarmResult",
    "build_lattice",
    "conjugate_points",
    "estimates",
    "geodesic_distance",
    "geodesic_distances",
    "run_record",
    "run_swarm",
    "simulate",
    "statistics",
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])


class _Package(types.ModuleType):
    """The package, whose ``simulate`` stays the function: importing the submodule of that name binds the
    module over the attribute, as an eager ``from .simulate import simulate`` used to rebind it."""

    def __setattr__(self, name: str, value: Any) -> None:
        if name in _LAZY and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
