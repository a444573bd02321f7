"""What every backend offers: rows in, rows out (``call``), RK4 states advanced in place (``step``)."""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from geoswarm.codegen.manifest import Manifest


class Backend(Protocol):
    """A generated folder behind one batched interface; neither backend loops over agents in Python."""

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
