"""geoswarm.runtime — loading generated code, builds, verification, the swarm and its estimators."""

from .backend import CasadiLibrary, load
from .clib import CLibrary, NonFiniteError

__all__ = ["load", "CLibrary", "CasadiLibrary", "NonFiniteError"]
