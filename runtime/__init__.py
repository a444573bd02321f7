"""geoswarm.runtime — loading generated code, builds, verification, the swarm, online-DMD control, figures, bench.

One subpackage per concern; imports run only downward (an import-linter
contract in ``pyproject.toml`` enforces it). The names below are loaded on
first use, so that ``import geoswarm.runtime.backends`` stays cheap.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "load": "geoswarm.runtime.backends",
    "open_folder": "geoswarm.runtime.folder",
    "Folder": "geoswarm.runtime.folder",
    "CLibrary": "geoswarm.runtime.backends",
    "CasadiLibrary": "geoswarm.runtime.backends",
    "OnlineDMD": "geoswarm.runtime.control",
    "BatchedOnlineDMD": "geoswarm.runtime.control",
    "NonFiniteError": "geoswarm.codegen.errors",
    "GeoswarmError": "geoswarm.codegen.errors",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'geoswarm.runtime' has no attribute {name!r}")
