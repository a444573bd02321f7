"""The swarm of paper section III: lattice, curvature estimators, and the ``simulate`` run."""

from .config import PAD, SwarmConfig, run_record
from .estimators import ESTIMATORS, estimates, statistics
from .lattice import Brackets, Lattice, build_lattice, conjugate_points, geodesic_distance, geodesic_distances
from .simulate import format_summary, run_swarm, simulate

__all__ = [
    "ESTIMATORS",
    "PAD",
    "Brackets",
    "Lattice",
    "SwarmConfig",
    "build_lattice",
    "conjugate_points",
    "estimates",
    "format_summary",
    "geodesic_distance",
    "geodesic_distances",
    "run_record",
    "run_swarm",
    "simulate",
    "statistics",
]
