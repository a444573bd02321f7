"""The swarm of paper section III: lattice, curvature estimators, and the ``simulate`` run."""

from .config import PAD, SwarmConfig, run_record
from .estimators import ESTIMATORS, STENCIL_ESTIMATORS, WITH_ERROR_BAR, EstimatorStats, estimates, statistics
from .lattice import Brackets, Lattice, build_lattice, conjugate_points, geodesic_distance, geodesic_distances
from .results import Conjugate, SimulateSummary, SwarmResult
from .simulate import run_swarm, simulate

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
