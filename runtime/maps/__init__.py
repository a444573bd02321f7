"""``geoswarm map``: curvature maps of a region from many passes of the swarm (docs/maps.md)."""

from .config import MapConfig
from .map import curvature_map
from .region import Region
from .results import MapErrors, MapSummary, MethodError

__all__ = ["MapConfig", "MapErrors", "MapSummary", "MethodError", "Region", "curvature_map"]
