"""geoswarm.codegen — potential parsing, symbolic geometry, code emitters and the generated-folder format."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .errors import BuildError, GeoswarmError, InputError, ManifestError, NonFiniteError, ParseError, SimulationError
from .geometry import FunctionSpec, Geometry, derive
from .parser import parse_expr, parse_float, parse_number
from .potential import Metric, Potential

if TYPE_CHECKING:
    import casadi as ca
from .version import __version__

__all__ = [
    "BuildError",
    "FunctionSpec",
    "Geometry",
    "GeoswarmError",
    "InputError",
    "ManifestError",
    "Metric",
    "NonFiniteError",
    "ParseError",
    "Potential",
    "SimulationError",
    "__version__",
    "derive",
    "load",
    "parse_expr",
    "parse_float",
    "parse_number",
]


def load(folder: str) -> dict[str, ca.Function]:
    """Load the CasADi functions of a generated folder: a dict from function name to ``casadi.Function``."""
    from .folder import load_casadi

    return load_casadi(folder)
