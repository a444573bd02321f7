"""``geoswarm map``: curvature maps of a region from many passes of the swarm (docs/maps.md)."""

from .config import MapConfig
from .map import curvature_map
from .region import Region

__all__ = ["MapConfig", "Region", "curvature_map"]
