"""Sensing under noise: curvature from measured samples with its own error bar (docs/sensing.md).

Pure NumPy/SciPy on arrays; nothing here knows the field, the swarm or the generated code."""

from .calibration import calibration, relative_error, scaled_error
from .jet import DEGREES, MODELS, JetEstimate, Progress, choose, jet_curvature
from .planning import JetPlan, plan

__all__ = [
    "DEGREES",
    "MODELS",
    "JetEstimate",
    "JetPlan",
    "Progress",
    "calibration",
    "choose",
    "jet_curvature",
    "plan",
    "relative_error",
    "scaled_error",
]
