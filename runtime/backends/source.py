"""The folder's source expression itself (F of a graph, g of a metric) as a NumPy evaluator of rows.

This is ``lambdify`` of the manifest's expression text only — none of the
derived geometry — so ``check`` can differentiate it as an independent path,
and the ``ambient`` estimator can lift agents to ``(x, F(x))``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import lru_cache

import numpy as np
import sympy as sp

from geoswarm.codegen.manifest import Manifest
from geoswarm.codegen.potential import Metric, Potential

RowFunction = Callable[[np.ndarray], np.ndarray]


def source_function(source: Potential | Metric, p: Sequence[float]) -> RowFunction:
    """F (graph: rows (count, n) → (count,)) or g (metric: → (count, n, n)) with runtime parameters ``p``."""
    subs = dict(zip(source.runtime_params, p, strict=True))
    if isinstance(source, Potential):
        f = sp.lambdify(source.coords, source.F.xreplace(subs), "numpy")
        return lambda X: np.broadcast_to(np.asarray(f(*X.T), float), (X.shape[0],)).copy()
    g = sp.lambdify(source.coords, source.g.xreplace(subs), "numpy")
    n = source.dim
    return lambda X: np.stack([np.broadcast_to(np.asarray(g(*row), float), (n, n)) for row in X])


@lru_cache(maxsize=32)
def _graph_function(manifest: Manifest, p: tuple[float, ...]) -> RowFunction | None:
    source = manifest.source()
    return source_function(source, p) if isinstance(source, Potential) else None


def potential_function(manifest: Manifest, p: Sequence[float]) -> RowFunction | None:
    """F of a graph folder as a row evaluator (None for a general metric), cached per manifest and ``p``."""
    return _graph_function(manifest, tuple(float(v) for v in p))
