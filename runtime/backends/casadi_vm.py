"""The CasADi backend: a folder's saved functions evaluated over rows by CasADi's virtual machine."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from geoswarm.codegen.errors import InputError, NonFiniteError
from geoswarm.codegen.folder import load_casadi
from geoswarm.codegen.manifest import Manifest


class CasadiLibrary:
    """The CasADi functions of a folder, evaluated over rows with ``Function.map`` (cached per row count)."""

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        self.manifest = Manifest.read(folder)
        self.name, self.dim = self.manifest.name, self.manifest.dim
        self.nparam = len(self.manifest.runtime_params)
        self.lengths = self.manifest.functions
        self.dtype = np.float64
        self._funcs = load_casadi(folder)
        self._maps: dict[tuple[str, int], Any] = {}

    def _mapped(self, fn: str, count: int) -> Any:
        key = (fn, count)
        if key not in self._maps:
            if fn not in self._funcs:
                raise InputError(f"{self.name} has no function {fn!r} (functions: {', '.join(self._funcs)})")
            self._maps[key] = self._funcs[fn].map(count)
        return self._maps[key]

    def _params(self, p: Any, count: int) -> np.ndarray:
        p = np.asarray([] if p is None else p, float).reshape(-1)
        if p.size != self.nparam:
            raise InputError(f"{self.name} takes {self.nparam} runtime parameter(s), got {p.size}")
        return np.tile(p.reshape(-1, 1), (1, count))

    @staticmethod
    def _check(fn: str, out: np.ndarray) -> None:
        bad = ~np.all(np.isfinite(out), axis=1)
        if bad.any():
            raise NonFiniteError(fn, int(np.argmax(bad)))

    def call(self, name: str, x: Any, p: Any = None, *extra: Any, check: bool = True) -> np.ndarray:
        """Evaluate the mapped function ``name`` on rows ``x`` (and ``u``, ``v`` rows for sectional_curvature)."""
        X = np.atleast_2d(np.asarray(x, float))
        f = self._mapped(name, X.shape[0])
        out = np.array(f(X.T, self._params(p, X.shape[0]), *(np.atleast_2d(e).T for e in extra))).T
        out = out.reshape(X.shape[0], -1)
        if check:
            self._check(name, out)
        return out

    def step(self, name: str, states: Any, p: Any, h: float, steps: int = 1, check: bool = True) -> np.ndarray:
        """Advance rows of states by ``steps`` RK4 steps of size ``h`` with the mapped stepper."""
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
