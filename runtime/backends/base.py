"""What every backend offers: rows in, rows out (``call``), RK4 states advanced in place (``step``)."""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from geoswarm.codegen.errors import InputError
from geoswarm.codegen.manifest import Manifest
from geoswarm.runtime.folder import Folder


class Backend(Protocol):
    """A generated folder behind one batched interface; neither backend loops over agents in Python."""

    handle: Folder
    manifest: Manifest
    name: str
    dim: int
    nparam: int
    lengths: dict[str, int]

    def call(self, name: str, x: Any, p: Any = None, *extra: Any, check: bool = True) -> np.ndarray:
        """Evaluate function ``name`` on rows ``x`` with runtime parameters ``p``; returns (rows, length)."""
        ...

    def step(self, name: str, states: Any, p: Any, h: float, steps: int = 1, check: bool = True) -> np.ndarray:
        """Advance rows of ``states`` by ``steps`` RK4 steps of size ``h``; returns the new states."""
        ...


def state_width(fn: str, dim: int) -> int:
    """Width of one input row of ``fn``: the geodesic state (2n), the Jacobi state (4n), or a point (n)."""
    if fn.startswith("geodesic_"):
        return 2 * dim
    if fn.startswith("jacobi_"):
        return 4 * dim
    return dim


def extra_inputs(fn: str) -> tuple[str, ...]:
    """The vector inputs a function takes after ``(x, p)``: ``u, v`` for sectional_curvature, none otherwise."""
    return ("u", "v") if fn == "sectional_curvature" else ()


def check_rows(a: Any, width: int, what: str, dtype: Any = float) -> np.ndarray:
    """``a`` as a 2-D array of rows of ``width`` (one 1-D row is accepted); any other shape is an error.

    Never reshapes a (2, 3) array into rows of 2: a wrong width is refused, not reread.
    """
    arr = np.asarray(a, dtype=dtype)
    if arr.ndim == 1 and arr.shape[0] == width:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != width:
        raise InputError(f"{what} must have shape (rows, {width}), got {arr.shape}")
    return arr
