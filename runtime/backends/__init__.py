"""Backends: load a generated folder as a batched evaluator, the compiled C (default) or CasADi's VM."""

from __future__ import annotations

from pathlib import Path

from geoswarm.codegen.errors import InputError, NonFiniteError
from geoswarm.runtime.folder import Folder, open_folder

from .base import Backend
from .c import CLibrary
from .casadi_vm import CasadiLibrary

__all__ = ["Backend", "CLibrary", "CasadiLibrary", "NonFiniteError", "load"]


def load(
    folder: str | Path | Folder, backend: str = "c", precision: str = "double", allow_modified: bool = False
) -> CLibrary | CasadiLibrary:
    """``geoswarm.runtime.load(DIR, backend="c" | "casadi")``: a batched evaluator of the folder's functions.

    The C backend builds the host library on demand (``precision`` double or
    float); the CasADi backend loads the saved ``casadi/<fn>.casadi`` files.
    ``folder`` is a path (opened here: a folder whose files differ from its
    manifest is refused unless ``allow_modified``) or a handle of
    :func:`~geoswarm.runtime.folder.open_folder`, taken as it was opened.
    """
    if backend == "c":
        return CLibrary(open_folder(folder, allow_modified), precision)
    if backend == "casadi":
        return CasadiLibrary(open_folder(folder, allow_modified))
    raise InputError(f"backend must be c or casadi (got {backend!r})", param="backend")
