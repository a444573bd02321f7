"""The rows of ``verify --json`` (docs/cli.md): one per (check, quantity), with their error measure.

"Relative error" of a sample is ``max|a − b| / max|b|`` over the whole sample
and all components (docs/conventions.md), so a component that vanishes
somewhere does not blow it up.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True)
class Row:
    """One check of one quantity: its errors and tolerance, and whether it passed (``None``: skipped, with
    the reason in ``skipped``)."""

    name: str
    quantity: str
    max_abs: float | None
    max_rel: float | None
    tol: float | None
    pass_: bool | None
    skipped: str | None = None

    def to_json(self) -> dict[str, Any]:
        """The row as ``verify --json`` prints it (``skipped`` only on a skipped row)."""
        rec: dict[str, Any] = {
            "name": self.name,
            "quantity": self.quantity,
            "max_abs": self.max_abs,
            "max_rel": self.max_rel,
            "tol": self.tol,
            "pass": self.pass_,
        }
        if self.skipped is not None:
            rec["skipped"] = self.skipped
        return rec


@dataclass(frozen=True)
class VerifyResult:
    """Every row of one ``verify`` run; it passes when no row that ran failed."""

    checks: tuple[Row, ...]

    @property
    def pass_(self) -> bool:
        """True when every row that was not skipped passed."""
        return all(r.pass_ for r in self.checks if r.pass_ is not None)

    def failed(self) -> list[Row]:
        """The rows that ran and failed."""
        return [r for r in self.checks if r.pass_ is False]

    def to_json(self) -> dict[str, Any]:
        """The ``verify --json`` record: ``{"pass", "checks"}``."""
        return {"pass": self.pass_, "checks": [r.to_json() for r in self.checks]}


def rel(a: npt.ArrayLike, b: npt.ArrayLike, floor: float = 0.0) -> tuple[float, float]:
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
    """One row that ran."""
    return Row(name, quantity, max_abs, max_rel, tol, bool(ok))


def check(name: str, quantity: str, got: npt.ArrayLike, want: npt.ArrayLike, tol: float, floor: float = 0.0) -> Row:
    """A relative-error row: passes when every value of ``got`` is finite and ``max_rel <= tol``."""
    max_abs, max_rel = rel(got, want, floor)
    ok = bool(np.all(np.isfinite(np.asarray(got, float)))) and max_rel <= tol
    return row(name, quantity, max_abs, max_rel, tol, ok)


def skipped(name: str, quantity: str, why: str) -> Row:
    """A row for a check that does not apply: ``"pass": null`` and the reason."""
    return Row(name, quantity, None, None, None, None, skipped=why)
