"""``geoswarm design``: the formation to fly for a declared sensor noise and a target error (docs/design.md)."""

from .config import Candidate, DesignConfig, candidates
from .model import Layout, Measurement, Prediction, measure, median_error, predict
from .search import DesignResult, Weighed, design, layout_of, search

__all__ = [
    "Candidate",
    "DesignConfig",
    "DesignResult",
    "Layout",
    "Measurement",
    "Prediction",
    "Weighed",
    "candidates",
    "design",
    "layout_of",
    "measure",
    "median_error",
    "predict",
    "search",
]
