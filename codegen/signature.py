"""The signature a metric declares, and the check that its components have it on the domain.

A signature is ``(p, q)``: p positive and q negative eigenvalues of g. A
Riemannian metric is ``(n, 0)`` (positive definite), the default. A
Lorentzian one is ``(n − 1, 1)`` or ``(1, n − 1)`` (both sign conventions);
``"lorentzian"`` picks whichever the components have.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import sympy as sp

from .errors import InputError
from .probe import evaluate, fix_hint, neighbours, probe_points, real_finite, where, with_values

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


def inertia(g: np.ndarray) -> tuple[int, int, int]:
    """(positive, negative, zero) eigenvalue counts of a symmetric matrix, zero relative to its largest one."""
    ev = np.linalg.eigvalsh(g)
    tol = 1e-12 * max(float(np.max(np.abs(ev))), 1e-300)
    return int(np.sum(ev > tol)), int(np.sum(ev < -tol)), int(np.sum(np.abs(ev) <= tol))


def _classify(G: np.ndarray) -> tuple[int, int, int] | None:
    """The inertia of one sampled g, or None where its components are not finite and real."""
    return inertia(G.real) if real_finite(G.reshape(1, -1))[0] else None


def _singular_is_open(
    g: sp.Matrix, coords: Sequence[sp.Symbol], domain: Mapping[str, tuple[float, float]], pt: np.ndarray
) -> bool:
    """True when g is singular at random neighbours of ``pt`` too and regular at none: an open part of the
    domain, not a coordinate singularity of measure zero such as θ = 0 of a sphere chart (nor the edge of
    the region where g is real: neighbours where it is not are no evidence either way)."""
    n = len(coords)
    kinds = [_classify(G) for G in evaluate(list(g), coords, neighbours(pt, domain, coords)).reshape(-1, n, n)]
    return any(k is not None and k[2] for k in kinds) and not any(k is not None and not k[2] for k in kinds)


def check_metric(
    g: sp.Matrix,
    coords: Sequence[sp.Symbol],
    domain: Mapping[str, tuple[float, float]],
    signature: Signature | str,
    values: Mapping[str, float] | None = None,
) -> Signature:
    """Sample g (parameters already substituted) on the jittered probe of the domain; return its signature.

    Points where g is not finite and real are skipped (the C refuses them). A singular point is skipped when
    g is regular at random neighbours (a set of measure zero: a coordinate singularity); refused are a g
    singular on an open part of the domain, one not finite and real anywhere, and a regular point whose
    signature contradicts the declaration, each naming the point. ``values`` are the parameter values
    substituted into g, named when g is defined nowhere (a default that divides by zero).
    """
    n = len(coords)
    points = probe_points(domain, coords)
    sampled = evaluate(list(g), coords, points).reshape(-1, n, n)
    found: Signature | None = None
    for pt, G in zip(points, sampled, strict=True):
        kind = _classify(G)
        if kind is None:
            continue  # outside the region where the components are real: the C refuses such points
        pos, neg, zero = kind
        if zero:
            if _singular_is_open(g, coords, domain, pt):
                raise InputError(
                    f"metric is singular at {where(coords, pt)} and around it (an eigenvalue of g is 0 on an open "
                    "part of the domain, not only on a coordinate singularity)"
                )
            continue
        if found is None:
            found = (pos, neg)
        want = found if signature == "lorentzian" else signature
        if (pos, neg) != want or (signature == "lorentzian" and min(pos, neg) != 1):
            declared_text = "Lorentzian" if signature == "lorentzian" else f"{want}"
            raise InputError(
                f"metric has signature ({pos}, {neg}) at {where(coords, pt)}, but it is declared {declared_text}"
                " (pass signature=(p, q) to declare another one)"
            )
    if found is None:
        raise InputError(
            f"metric is not finite, real and regular anywhere on its domain{with_values(values or {})}: at none "
            f"of the {len(points)} probe points; {fix_hint(values or {})}"
        )
    return found
