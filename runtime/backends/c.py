"""The C backend: the compiled library of a generated folder, called through its batched ``_n`` functions (ctypes).

A folder is untrusted input: its files are checked against the manifest's
sha256 before the library is built, the library against its build stamp before it is loaded (from a
private copy of the very bytes checked, docs/trust.md), and the loaded library's own declaration
(ABI version, ``sizeof(NAME_real)``, dimension, parameter count, every
output length) must agree with the manifest. Buffers are sized from the
library's declaration, and every input's shape is checked before a pointer
reaches C, so no manifest or array can make a call read or write out of bounds.
"""

from __future__ import annotations

import ctypes
from pathlib import Path
from typing import Any

import numpy as np

from geoswarm.codegen.errors import InputError, ManifestError, NonFiniteError
from geoswarm.codegen.names import ABI_VERSION
from geoswarm.runtime.build import built_library
from geoswarm.runtime.folder import Folder, open_folder
from geoswarm.runtime.stamp import private_copy

from .base import check_rows, extra_inputs, state_width


class CLibrary:
    """ctypes view of ``libNAME.so``: each method takes rows of inputs and returns rows of outputs.

    ``lib.call("christoffel", X, p)`` with ``X`` of shape (count, n) returns
    (count, n³), computed by one call of ``NAME_christoffel_n``; ``lib.step``
    advances states with ``NAME_geodesic_rk4_n``.
    """

    def __init__(self, folder: str | Path | Folder, precision: str = "double", allow_modified: bool = False) -> None:
        if precision not in ("double", "float"):
            raise InputError(f"precision must be double or float (got {precision!r})", param="precision")
        self.handle = open_folder(folder, allow_modified)
        self.folder: Path = self.handle.path
        self.manifest = self.handle.manifest
        self.name, self.dim = self.manifest.name, self.manifest.dim
        self.nparam = len(self.manifest.runtime_params)
        self.dtype = np.float64 if precision == "double" else np.float32
        with private_copy(built_library(self.handle, precision)) as so:
            self._lib = ctypes.CDLL(str(so))  # mapped now: the copy may go when the block ends
        self._real = ctypes.c_double if precision == "double" else ctypes.c_float
        self._fns: dict[str, Any] = {}
        self.lengths = self._declared_lengths(np.dtype(self.dtype).itemsize)

    def _query(self, what: str) -> int:
        try:
            fn = getattr(self._lib, f"{self.name}_{what}")
        except AttributeError:
            raise ManifestError(
                f"{self.folder}: the library has no {self.name}_{what}(); regenerate the folder"
            ) from None
        fn.restype, fn.argtypes = ctypes.c_int, []
        return int(fn())

    def _declared_lengths(self, real_size: int) -> dict[str, int]:
        """The library's own lengths, after checking that they agree with the manifest."""
        said = {"abi_version": ABI_VERSION, "real_size": real_size, "dim": self.dim, "nparam": self.nparam}
        said.update({f"{fn}_len": n for fn, n in self.manifest.functions.items()})
        for what, want in said.items():
            got = self._query(what)
            if got != want:
                raise ManifestError(
                    f"{self.folder}: the manifest says {what} = {want} but the compiled library "
                    f"says {got}; regenerate the folder"
                )
        return {fn: self._query(f"{fn}_len") for fn in self.manifest.functions}

    def _arr(self, a: Any, width: int, what: str) -> np.ndarray:
        return np.ascontiguousarray(check_rows(a, width, what, self.dtype))

    def _params(self, p: Any) -> np.ndarray:
        if type(p) is np.ndarray and p.dtype == self.dtype and p.ndim == 1 and p.size == self.nparam > 0:
            return p  # already what the C takes (the marching loops pass it thousands of times)
        p = np.ascontiguousarray(np.asarray([] if p is None else p, dtype=self.dtype).reshape(-1))
        if p.size != self.nparam:
            raise InputError(f"{self.name} takes {self.nparam} runtime parameter(s), got {p.size}")
        return p if p.size else np.zeros(1, self.dtype)

    def _fn(self, name: str, nptr: int, stepper: bool = False) -> Any:
        """The ``_n`` function with its argtypes set once (pointers passed as addresses: less ctypes overhead)."""
        key = f"{self.name}_{name}_n"
        fn = self._fns.get(key)
        if fn is None:
            if name not in self.lengths:
                raise InputError(f"{self.name} has no function {name!r} (functions: {', '.join(self.lengths)})")
            fn = getattr(self._lib, key)
            fn.restype = ctypes.c_int
            fn.argtypes = [ctypes.c_int] + [ctypes.c_void_p] * nptr + ([self._real, ctypes.c_int] if stepper else [])
            self._fns[key] = fn
        return fn

    def call(self, name: str, x: Any, p: Any = None, *extra: Any, check: bool = True) -> np.ndarray:
        """Evaluate ``NAME_<name>_n`` on rows ``x`` (and ``u``, ``v`` rows for sectional_curvature)."""
        if name.endswith("_rk4"):
            raise InputError(f"{name} is a stepper: use step({name!r}, states, p, h, steps)")
        fn = self._fn(name, 3 + len(extra_inputs(name)))
        X = self._arr(x, state_width(name, self.dim), "x")
        rows = [self._arr(e, self.dim, arg) for arg, e in zip(extra_inputs(name), _exactly(name, extra), strict=True)]
        if any(r.shape[0] != X.shape[0] for r in rows):
            raise InputError(f"{name}: x, u and v must have the same number of rows")
        out = np.empty((X.shape[0], self.lengths[name]), self.dtype)
        pv = self._params(p)
        rc = fn(X.shape[0], X.ctypes.data, pv.ctypes.data, *(r.ctypes.data for r in rows), out.ctypes.data)
        if check and rc:
            raise NonFiniteError(name, rc - 1)
        return out

    def step(self, name: str, states: Any, p: Any, h: float, steps: int = 1, check: bool = True) -> np.ndarray:
        """Advance rows of states by ``steps`` RK4 steps of size ``h`` (``geodesic_rk4`` or ``jacobi_rk4``)."""
        if not name.endswith("_rk4"):
            raise InputError(f"{name} is not a stepper (geodesic_rk4 or jacobi_rk4)")
        if not (isinstance(steps, (int, np.integer)) and 0 <= steps < 2**31):
            raise InputError(f"steps must be an integer in [0, 2^31) (got {steps!r})")
        fn = self._fn(name, 2, stepper=True)
        S = np.array(check_rows(states, state_width(name, self.dim), "states", self.dtype), order="C")  # a copy
        pv = self._params(p)
        rc = fn(S.shape[0], S.ctypes.data, pv.ctypes.data, h, int(steps))
        if check and rc:
            raise NonFiniteError(name, rc - 1)
        return S

    def march(self, name: str, states: Any, p: Any, h: float, steps: int, stations: int) -> np.ndarray:
        """The states at ``stations`` + 1 equal stations, ``steps`` RK4 steps of ``h`` apart, from ``states``
        (station 0): [stations + 1, rows, width], as :meth:`step` called once per station would give them
        (the same C call on the same numbers), without its per-call checks and copies. A non-finite state
        raises NonFiniteError with ``station`` set (the row as :meth:`step`'s)."""
        if not name.endswith("_rk4"):
            raise InputError(f"{name} is not a stepper (geodesic_rk4 or jacobi_rk4)")
        if not (isinstance(steps, (int, np.integer)) and 0 <= steps < 2**31):
            raise InputError(f"steps must be an integer in [0, 2^31) (got {steps!r})")
        fn = self._fn(name, 2, stepper=True)
        S = check_rows(states, state_width(name, self.dim), "states", self.dtype)
        out = np.empty((stations + 1, *S.shape), self.dtype)
        out[0] = S
        pv = self._params(p)
        base, stride, rows, pp, m = out.ctypes.data, out.strides[0], S.shape[0], pv.ctypes.data, int(steps)
        for station in range(1, stations + 1):
            at = base + station * stride
            ctypes.memmove(at, at - stride, stride)
            rc = fn(rows, at, pp, h, m)
            if rc:
                exc = NonFiniteError(name, rc - 1)
                exc.station = station  # type: ignore[attr-defined]
                raise exc
        return out


def _exactly(name: str, extra: tuple[Any, ...]) -> tuple[Any, ...]:
    want = extra_inputs(name)
    if len(extra) != len(want):
        args = ", ".join(("x", "p", *want))
        raise InputError(f"{name} takes ({args}); got {2 + len(extra)} arrays")
    return extra
