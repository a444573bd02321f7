"""geoswarm.runtime — loading generated code, builds, verification, the swarm, its estimators and online DMD."""

from .backend import CasadiLibrary, load
from .clib import CLibrary, NonFiniteError
from .odmd import OnlineDMD

__all__ = ["load", "OnlineDMD", "CLibrary", "CasadiLibrary", "NonFiniteError"]
