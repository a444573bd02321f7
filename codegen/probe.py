"""Probe points of a declared domain, and the values of SymPy expressions there.

The checks at ``Metric(...)`` and ``generate`` (a metric's signature, a potential being real) sample the
domain box. A fixed grid can land exactly on a coordinate singularity of measure zero (θ = 0 of a sphere
chart, the centre of a symmetric box), so the probe is a stratified grid with a seeded random point in
every cell: deterministic for one input, and almost surely off any set of measure zero. A point that looks
bad is then tested again at random neighbours (:func:`neighbours`): a bad point whose neighbours are good
lies on such a set and is skipped; only a bad open part of the domain is refused.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence

import numpy as np
import sympy as sp

from .errors import InputError

SEED = 20  # fixed: one input always gets the same probe, and so the same verdict
NEIGHBOURS = 4  # random neighbours a bad point is tested at
NEIGHBOUR_RADIUS = 1e-3  # their distance, as a fraction of each axis's width


def per_axis(n: int) -> int:
    """Cells per axis: 6 in one or two dimensions, 3 beyond (81 points in four)."""
    return 6 if n <= 2 else 3


def probe_points(domain: Mapping[str, tuple[float, float]], coords: Sequence[sp.Symbol]) -> np.ndarray:
    """A stratified jittered grid of the box: one seeded uniform point in each of ``per_axis(n)ⁿ`` cells."""
    n, k = len(coords), per_axis(len(coords))
    lo = np.array([domain[c.name][0] for c in coords])
    hi = np.array([domain[c.name][1] for c in coords])
    cells = np.array(list(itertools.product(range(k), repeat=n)), dtype=float)
    jitter = np.random.default_rng(SEED).uniform(0.05, 0.95, cells.shape)
    return np.asarray(lo + (hi - lo) * (cells + jitter) / k)


def neighbours(point: np.ndarray, domain: Mapping[str, tuple[float, float]], coords: Sequence[sp.Symbol]) -> np.ndarray:
    """NEIGHBOURS random points around ``point``, NEIGHBOUR_RADIUS of each axis's width away (seeded by it)."""
    width = np.array([domain[c.name][1] - domain[c.name][0] for c in coords])
    seed = abs(hash(tuple(np.round(point, 12)))) % (2**32)
    step = np.random.default_rng(seed).uniform(-1.0, 1.0, (NEIGHBOURS, len(coords)))
    return point + NEIGHBOUR_RADIUS * width * step


def evaluate(exprs: Sequence[sp.Expr], coords: Sequence[sp.Symbol], points: np.ndarray) -> np.ndarray:
    """``exprs`` at every row of ``points`` as complex values, shape (rows, len(exprs)); a value that cannot be
    computed (a division by zero, an overflow) is NaN."""
    # a parameter value can make a part constant-infinite (x/a at a = 0): NaN, which lambdify can print
    exprs = [sp.nan if sp.sympify(e).has(sp.zoo, sp.oo, -sp.oo, sp.nan) else e for e in exprs]
    f = sp.lambdify(coords, list(exprs), "numpy")
    with np.errstate(all="ignore"):
        values = f(*(points[:, i].astype(complex) for i in range(points.shape[1])))
    cols = [np.broadcast_to(np.asarray(v, dtype=complex), (points.shape[0],)) for v in values]
    return np.stack(cols, axis=1) if cols else np.zeros((points.shape[0], 0), complex)


def real_finite(values: np.ndarray) -> np.ndarray:
    """Per row: every value finite and real (imaginary part at rounding level of the row's largest value)."""
    with np.errstate(all="ignore"):
        finite = np.all(np.isfinite(values), axis=1)
        big = np.maximum(1.0, np.max(np.abs(np.where(np.isfinite(values), values, 0)), axis=1))
        real = np.max(np.abs(np.where(np.isfinite(values), values.imag, 0)), axis=1) <= 1e-12 * big
    return np.asarray(finite & real)


def where(coords: Sequence[sp.Symbol], point: np.ndarray) -> str:
    """``x=0.3, y=-1.2``: a point as a message names it."""
    return ", ".join(f"{c.name}={v:.4g}" for c, v in zip(coords, point, strict=True))


def check_defined(
    exprs: Sequence[sp.Expr],
    coords: Sequence[sp.Symbol],
    domain: Mapping[str, tuple[float, float]],
    what: str,
    values: Mapping[str, float],
) -> None:
    """Refuse ``exprs`` (parameters substituted) when they are finite and real at no probe point of ``domain``:
    defined nowhere on it, which no later stage can use. ``values`` are the parameter values substituted,
    named in the message (a default that divides by zero)."""
    points = probe_points(domain, coords)
    if real_finite(evaluate(exprs, coords, points)).any():
        return
    raise InputError(
        f"{what} is not finite and real anywhere on its domain{with_values(values)}: at none of the "
        f"{len(points)} probe points (e.g. {where(coords, points[0])}); {fix_hint(values)}"
    )


def with_values(values: Mapping[str, float]) -> str:
    """`` with a = 0, b = 1``: the parameter values a probe used, as a message names them."""
    return f" with {', '.join(f'{k} = {v:g}' for k, v in values.items())}" if values else ""


def fix_hint(values: Mapping[str, float]) -> str:
    """What to change when the source is defined nowhere on the probe: the domain, or a parameter's default."""
    return (
        "give a --domain, or parameter values (--param, --default), where it is"
        if values
        else ("give a --domain where it is")
    )
