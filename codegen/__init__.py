"""geoswarm.codegen — potential parsing, symbolic geometry and code emitters."""

from .geometry import FunctionSpec, Geometry, derive
from .parser import ParseError, parse_expr, parse_float, parse_number
from .potential import InputError, Metric, Potential

__version__ = "0.1.0"

__all__ = ["Potential", "Metric", "Geometry", "FunctionSpec", "derive", "load", "InputError",
           "ParseError", "parse_expr", "parse_number", "parse_float", "__version__"]


def load(folder):
    """Load the CasADi functions of a generated folder: a dict from function name to ``casadi.Function``."""
    from .folder import load_casadi
    return load_casadi(folder)
