"""The folder's source expression itself (F of a graph, g of a metric) as a NumPy evaluator of rows.

This is ``lambdify`` of the manifest's expression text only — none of the
derived geometry — so ``check`` can differentiate it as an independent path.
The ``ambient`` estimator lifts agents to ``(x, F(x))`` with the folder's
generated ``potential`` function when it has one (no SymPy at run time),
and with this evaluator for a folder written before it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from geoswarm.codegen.manifest import Manifest

from .base import Backend

if TYPE_CHECKING:
    from geoswarm.codegen.potential import Metric, Potential

RowFunction = Callable[[np.ndarray], np.ndarray]


def source_function(source: Potential | Metric, p: Sequence[float]) -> RowFunction:
    """F (graph: rows (count, n) → (count,)) or g (metric: → (count, n, n)) with runtime parameters ``p``."""
    import sympy as sp

    from geoswarm.codegen.potential import Potential

    subs = dict(zip(source.runtime_params, p, strict=True))
    if isinstance(source, Potential):
        f = sp.lambdify(source.coords, source.F.xreplace(subs), "numpy")
        return lambda X: np.broadcast_to(np.asarray(f(*X.T), float), (X.shape[0],)).copy()
    g = sp.lambdify(source.coords, source.g.xreplace(subs), "numpy")
    n = source.dim
    return lambda X: np.stack([np.broadcast_to(np.asarray(g(*row), float), (n, n)) for row in X])


@lru_cache(maxsize=32)
def _graph_function(manifest: Manifest, p: tuple[float, ...]) -> RowFunction | None:
    if manifest.kind != "graph":
        return None
    return source_function(manifest.source(), p)


def potential_function(manifest: Manifest, p: Sequence[float], lib: Backend | None = None) -> RowFunction | None:
    """F of a graph folder as a row evaluator (None for a general metric): the generated ``potential`` of
    ``lib`` when the folder has one, else ``lambdify`` of the manifest's text (cached per manifest and ``p``)."""
    if lib is not None and "potential" in manifest.functions:
        values = [float(v) for v in p]
        return lambda X: lib.call("potential", X, values)[:, 0]
    return _graph_function(manifest, tuple(float(v) for v in p))
