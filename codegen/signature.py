"""The signature a metric declares, and the check that its components have it on the domain.

A signature is ``(p, q)``: p positive and q negative eigenvalues of g. A
Riemannian metric is ``(n, 0)`` (positive definite), the default. A
Lorentzian one is ``(n − 1, 1)`` or ``(1, n − 1)`` (both sign conventions);
``"lorentzian"`` picks whichever the components have.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import sympy as sp

from .errors import InputError

Signature = tuple[int, int]


def declared(signature: Any, n: int) -> Signature | str:
    """Normalise a declaration: ``"riemannian"`` (or None) → ``(n, 0)``; ``"lorentzian"`` stays a word until sampled."""
    if signature is None or signature == "riemannian":
        return (n, 0)
    if signature == "lorentzian":
        return "lorentzian"
    if (
        isinstance(signature, (tuple, list))
        and len(signature) == 2
        and all(isinstance(k, int) and not isinstance(k, bool) and k >= 0 for k in signature)
        and sum(signature) == n
    ):
        return (int(signature[0]), int(signature[1]))
    raise InputError(f"signature must be 'riemannian', 'lorentzian' or (p, q) with p + q = {n} (got {signature!r})")


def _grid(domain: Mapping[str, tuple[float, float]], coords: Sequence[sp.Symbol], per_axis: int) -> np.ndarray:
    axes = []
    for c in coords:
        lo, hi = domain[c.name]
        axes.append(lo + (hi - lo) * (np.arange(per_axis) + 0.5) / per_axis)
    return np.array(list(itertools.product(*axes)))


def inertia(g: np.ndarray) -> tuple[int, int, int]:
    """(positive, negative, zero) eigenvalue counts of a symmetric matrix, zero relative to its largest one."""
    ev = np.linalg.eigvalsh(g)
    tol = 1e-12 * max(float(np.max(np.abs(ev))), 1e-300)
    return int(np.sum(ev > tol)), int(np.sum(ev < -tol)), int(np.sum(np.abs(ev) <= tol))


def check_metric(
    g: sp.Matrix, coords: Sequence[sp.Symbol], domain: Mapping[str, tuple[float, float]], signature: Signature | str
) -> Signature:
    """Sample g (parameters already substituted) on a grid of the domain; return the signature it has there.

    Refuses a metric that is singular, not finite anywhere, or whose signature
    contradicts the declaration, naming the point.
    """
    n = len(coords)
    f = sp.lambdify(coords, g, "numpy")
    points = _grid(domain, coords, 6 if n <= 2 else 3)
    found: Signature | None = None
    for pt in points:
        with np.errstate(all="ignore"):
            G = np.array(f(*pt), dtype=complex).reshape(n, n)
        if not np.all(np.isfinite(G)) or np.max(np.abs(G.imag)) > 1e-12 * max(1.0, float(np.max(np.abs(G)))):
            continue  # outside the region where the components are real: the C refuses such points
        pos, neg, zero = inertia(G.real)
        where = ", ".join(f"{c.name}={v:g}" for c, v in zip(coords, pt, strict=True))
        if zero:
            raise InputError(f"metric is singular at {where} (an eigenvalue of g is 0)")
        if found is None:
            found = (pos, neg)
        want = found if signature == "lorentzian" else signature
        if (pos, neg) != want or (signature == "lorentzian" and min(pos, neg) != 1):
            declared_text = "Lorentzian" if signature == "lorentzian" else f"{want}"
            raise InputError(
                f"metric has signature ({pos}, {neg}) at {where}, but it is declared {declared_text}"
                " (pass signature=(p, q) to declare another one)"
            )
    if found is None:
        raise InputError("metric is not finite and real anywhere on its domain; give a --domain where it is")
    return found
