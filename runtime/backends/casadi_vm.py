"""The CasADi backend: a folder's saved functions evaluated over rows by CasADi's virtual machine."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from geoswarm.codegen.errors import InputError, ManifestError, NonFiniteError
from geoswarm.runtime.folder import Folder, open_folder
from geoswarm.runtime.stamp import Artifact, private_copy

from .base import check_rows, extra_inputs, state_width


class CasadiLibrary:
    """The CasADi functions of a folder, evaluated over rows with ``Function.map`` (cached per row count)."""

    def __init__(self, folder: str | Path | Folder) -> None:
        self.handle = open_folder(folder)
        self.folder: Path = self.handle.path
        self.manifest = self.handle.manifest
        self.name, self.dim = self.manifest.name, self.manifest.dim
        self.nparam = len(self.manifest.runtime_params)
        self.dtype = np.float64
        self._funcs = _load_functions(self.handle)
        self.lengths = {fn: int(f.size1_out(0)) for fn, f in self._funcs.items()}  # what the functions say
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
        if name.endswith("_rk4"):
            raise InputError(f"{name} is a stepper: use step({name!r}, states, p, h, steps)")
        f = self._mapped(name, 1)  # an unknown name fails here, before any shape is looked at
        X = check_rows(x, state_width(name, self.dim), "x")
        want = extra_inputs(name)
        if len(extra) != len(want):
            raise InputError(f"{name} takes ({', '.join(('x', 'p', *want))}); got {2 + len(extra)} arrays")
        rows = [check_rows(e, self.dim, arg) for arg, e in zip(want, extra, strict=True)]
        if any(r.shape[0] != X.shape[0] for r in rows):
            raise InputError(f"{name}: x, u and v must have the same number of rows")
        f = self._mapped(name, X.shape[0])
        out = np.array(f(X.T, self._params(p, X.shape[0]), *(r.T for r in rows))).T
        out = out.reshape(X.shape[0], -1)
        if check:
            self._check(name, out)
        return out

    def step(self, name: str, states: Any, p: Any, h: float, steps: int = 1, check: bool = True) -> np.ndarray:
        """Advance rows of states by ``steps`` RK4 steps of size ``h`` with the mapped stepper."""
        if not name.endswith("_rk4"):
            raise InputError(f"{name} is not a stepper (geodesic_rk4 or jacobi_rk4)")
        self._mapped(name, 1)
        S = check_rows(states, state_width(name, self.dim), "states")
        f = self._mapped(name, S.shape[0])
        P, H = self._params(p, S.shape[0]), np.full((1, S.shape[0]), h)
        out = S.T
        for _ in range(steps):
            out = f(out, P, H)
        out = np.array(out).T.reshape(S.shape)
        if check:
            self._check(name, out)
        return out


def _load_functions(handle: Folder) -> dict[str, Any]:
    """Every ``casadi/<fn>.casadi`` the manifest names, with plain ``casadi.Function.load``: from a private copy
    of bytes that hash to the manifest's sha256 (the handle checked the files when it was opened; this makes
    what loads what was checked), or as it is from a folder opened ``allow_modified``."""
    import casadi as ca  # CasADi loads only for this backend

    out = {}
    for name in handle.manifest.functions:
        rel = f"casadi/{name}.casadi"
        path = handle.path / rel
        if not path.is_file():
            raise ManifestError(f"{handle.path} is missing {rel}, which its manifest lists")
        if handle.allow_modified:
            out[name] = ca.Function.load(str(path))
            continue
        with private_copy(Artifact(path, handle.manifest.files[rel])) as copy:
            out[name] = ca.Function.load(str(copy))
    return out
