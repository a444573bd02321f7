"""geoswarm.codegen — potential parsing, symbolic geometry, code emitters and the generated-folder format.

The names below load on first use (PEP 562): a command that only reads a generated folder never
imports SymPy.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from .errors import BuildError, GeoswarmError, InputError, ManifestError, NonFiniteError, ParseError, SimulationError
from .version import __version__

if TYPE_CHECKING:
    import casadi as ca

    from .geometry import FunctionSpec, Geometry, derive
    from .parser import parse_expr, parse_float, parse_number
    from .potential import Metric, Potential

_LAZY = {
    "FunctionSpec": "geometry",
    "Geometry": "geometry",
    "derive": "geometry",
    "parse_expr": "parser",
    "parse_float": "parser",
    "parse_number": "parser",
    "Metric": "potential",
    "Potential": "potential",
}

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


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def load(folder: str) -> dict[str, ca.Function]:
    """Load the CasADi functions of a generated folder: a dict from function name to ``casadi.Function``."""
    from .folder import load_casadi

    return load_casadi(folder)
