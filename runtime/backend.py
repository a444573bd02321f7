"""Load a generated folder as a batched evaluator: the C library (default) or the CasADi functions.

Both backends have one interface, ``call(fn, X, p, *extra)`` over rows and
``step(stepper, S, p, h, steps)``; neither loops over agents in Python.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from geoswarm.codegen.folder import load_casadi, read_manifest
from geoswarm.codegen.potential import InputError

from .clib import CLibrary, NonFiniteError


class CasadiLibrary:
    """The CasADi functions of a folder, evaluated over rows with ``Function.map`` (cached per row count)."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self.manifest = read_manifest(folder)
        self.name, self.dim = self.manifest["name"], self.manifest["dim"]
        self.nparam = sum(v is None for v in self.manifest["params"].values())
        self.lengths = self.manifest["functions"]
        self.dtype = np.float64
        self._funcs = load_casadi(folder)
        self._maps: dict[tuple[str, int], object] = {}

    def _mapped(self, fn: str, count: int):
        key = (fn, count)
        if key not in self._maps:
            if fn not in self._funcs:
                raise InputError(f"{self.name} has no function {fn}")
            self._maps[key] = self._funcs[fn].map(count)
        return self._maps[key]

    def _params(self, p, count: int) -> np.ndarray:
        p = np.asarray([] if p is None else p, float).reshape(-1)
        if p.size != self.nparam:
            raise InputError(f"{self.name} takes {self.nparam} runtime parameter(s), got {p.size}")
        return np.tile(p.reshape(-1, 1), (1, count))

    @staticmethod
    def _check(fn: str, out: np.ndarray) -> None:
        bad = ~np.all(np.isfinite(out), axis=1)
        if bad.any():
            raise NonFiniteError(fn, int(np.argmax(bad)))

    def call(self, name: str, x, p=None, *extra, check: bool = True) -> np.ndarray:
        X = np.atleast_2d(np.asarray(x, float))
        f = self._mapped(name, X.shape[0])
        out = np.array(f(X.T, self._params(p, X.shape[0]), *(np.atleast_2d(e).T for e in extra))).T
        out = out.reshape(X.shape[0], -1)
        if check:
            self._check(name, out)
        return out

    def step(self, name: str, states, p, h: float, steps: int = 1, check: bool = True) -> np.ndarray:
        S = np.atleast_2d(np.asarray(states, float))
        f = self._mapped(name, S.shape[0])
        P, H = self._params(p, S.shape[0]), np.full((1, S.shape[0]), h)
        out = S.T
        for _ in range(steps):
            out = f(out, P, H)
        out = np.array(out).T.reshape(S.shape)
        if check:
            self._check(name, out)
        return out


def load(folder: str | Path, backend: str = "c", precision: str = "double"):
    """``geoswarm.runtime.load(DIR, backend="c" | "casadi")``: a batched evaluator of the folder's functions."""
    if backend == "c":
        return CLibrary(folder, precision)
    if backend == "casadi":
        return CasadiLibrary(folder)
    raise InputError(f"unknown backend {backend!r} (c or casadi)")
