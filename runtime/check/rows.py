"""The rows of ``verify --json`` (docs/cli.md): one per (check, quantity), with their error measure.

"Relative error" of a sample is ``max|a − b| / max|b|`` over the whole sample
and all components (docs/conventions.md), so a component that vanishes
somewhere does not blow it up.
"""

from __future__ import annotations

from typing import Any

import numpy as np

Row = dict[str, Any]


def rel(a: Any, b: Any, floor: float = 0.0) -> tuple[float, float]:
    """(max|a − b|, max|a − b| / max(max|b|, floor)) over every element; the absolute error when both are 0.

    ``floor`` is the size of the terms the quantity is a sum or difference of:
    where those cancel (Ricci of a Ricci-flat metric, the curvature of a
    plane), ``max|b|`` is rounding noise and would make any error look huge.
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    err = float(np.max(np.abs(a - b))) if a.size else 0.0
    scale = max(float(np.max(np.abs(b))) if b.size else 0.0, floor)
    return err, (err / scale if scale > 0 else err)


def row(name: str, quantity: str, max_abs: float, max_rel: float, tol: float, ok: bool) -> Row:
    """One row as ``verify --json`` prints it."""
    return {"name": name, "quantity": quantity, "max_abs": max_abs, "max_rel": max_rel, "tol": tol, "pass": bool(ok)}


def check(name: str, quantity: str, got: Any, want: Any, tol: float, floor: float = 0.0) -> Row:
    """A relative-error row: passes when every value of ``got`` is finite and ``max_rel <= tol``."""
    max_abs, max_rel = rel(got, want, floor)
    ok = bool(np.all(np.isfinite(np.asarray(got, float)))) and max_rel <= tol
    return row(name, quantity, max_abs, max_rel, tol, ok)


def skipped(name: str, quantity: str, why: str) -> Row:
    """A row for a check that does not apply: ``"pass": null`` and the reason."""
    return {
        "name": name,
        "quantity": quantity,
        "max_abs": None,
        "max_rel": None,
        "tol": None,
        "pass": None,
        "skipped": why,
    }
