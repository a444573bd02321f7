"""The C backend: the compiled library of a generated folder, called through its batched ``_n`` functions (ctypes)."""

from __future__ import annotations

import ctypes
from pathlib import Path
from typing import Any

import numpy as np

from geoswarm.codegen.errors import InputError, NonFiniteError
from geoswarm.codegen.manifest import Manifest
from geoswarm.runtime.build import host_library

from .base import state_width


class CLibrary:
    """ctypes view of ``libNAME.so``: each method takes rows of inputs and returns rows of outputs.

    ``lib.christoffel(X, p)`` with ``X`` of shape (count, n) returns (count, n³),
    computed by one call of ``NAME_christoffel_n``; steppers advance states in
    place with ``NAME_geodesic_rk4_n``.
    """

    def __init__(self, folder: str | Path, precision: str = "double") -> None:
        if precision not in ("double", "float"):
            raise InputError(f"precision must be double or float (got {precision!r})", param="precision")
        self.folder = Path(folder)
        self.manifest = Manifest.read(folder)
        self.name, self.dim = self.manifest.name, self.manifest.dim
        self.nparam = len(self.manifest.runtime_params)
        self.lengths = self.manifest.functions
        self.dtype = np.float64 if precision == "double" else np.float32
        self._lib = ctypes.CDLL(str(host_library(folder, precision)))
        self._real = ctypes.c_double if precision == "double" else ctypes.c_float
        self._fns: dict[str, Any] = {}

    def _arr(self, a: Any, width: int) -> np.ndarray:
        return np.ascontiguousarray(np.asarray(a, dtype=self.dtype).reshape(-1, width))

    def _params(self, p: Any) -> np.ndarray:
        p = np.ascontiguousarray(np.asarray([] if p is None else p, dtype=self.dtype).reshape(-1))
        if p.size != self.nparam:
            raise InputError(f"{self.name} takes {self.nparam} runtime parameter(s), got {p.size}")
        return p if p.size else np.zeros(1, self.dtype)

    def _fn(self, name: str, nptr: int, stepper: bool = False) -> Any:
        """The ``_n`` function with its argtypes set once (pointers passed as addresses: less ctypes overhead)."""
        key = f"{self.name}_{name}_n"
        fn = self._fns.get(key)
        if fn is None:
            try:
                fn = getattr(self._lib, key)
            except AttributeError:
                raise InputError(f"{self.name} has no C function {name}") from None
            fn.restype = ctypes.c_int
            fn.argtypes = [ctypes.c_int] + [ctypes.c_void_p] * nptr + ([self._real, ctypes.c_int] if stepper else [])
            self._fns[key] = fn
        return fn

    def call(self, name: str, x: Any, p: Any = None, *extra: Any, check: bool = True) -> np.ndarray:
        """Evaluate ``NAME_<name>_n`` on rows ``x`` (and ``u``, ``v`` rows for sectional_curvature)."""
        width = state_width(name, self.dim)
        X = self._arr(x, width)
        rows = [self._arr(e, self.dim) for e in extra]
        out = np.empty((X.shape[0], self.lengths[name]), self.dtype)
        pv = self._params(p)
        rc = self._fn(name, 3 + len(rows))(
            X.shape[0], X.ctypes.data, pv.ctypes.data, *(r.ctypes.data for r in rows), out.ctypes.data
        )
        if check and rc:
            raise NonFiniteError(name, rc - 1)
        return out

    def step(self, name: str, states: Any, p: Any, h: float, steps: int = 1, check: bool = True) -> np.ndarray:
        """Advance rows of states by ``steps`` RK4 steps of size ``h`` (``geodesic_rk4`` or ``jacobi_rk4``)."""
        width = state_width(name, self.dim)
        S = np.array(states, dtype=self.dtype, order="C", copy=True).reshape(-1, width)
        pv = self._params(p)
        rc = self._fn(name, 2, stepper=True)(S.shape[0], S.ctypes.data, pv.ctypes.data, h, steps)
        if check and rc:
            raise NonFiniteError(name, rc - 1)
        return S
