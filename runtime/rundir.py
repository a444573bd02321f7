"""Run folders (RUNDIR of ``simulate`` and ``control``): written atomically, and also when a run fails midway.

A run that fails with a :class:`GeoswarmError` still lands, with
``summary.json`` saying ``"status": "failed"`` and the one-line ``"error"``
next to what was computed; any other exception is a bug, leaves the previous
RUNDIR as it was, and propagates.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from geoswarm.codegen.atomic import atomic_output, check_target
from geoswarm.codegen.errors import GeoswarmError

SUMMARY = "summary.json"


def json_safe(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by None and NumPy scalars by Python numbers (strict JSON)."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if hasattr(obj, "item") and callable(obj.item) and getattr(obj, "shape", None) == ():
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def dumps(obj: Any) -> str:
    """Strict JSON text (no bare NaN or Infinity), indented, with a trailing newline."""
    return json.dumps(json_safe(obj), indent=2, allow_nan=False) + "\n"


def is_run_folder(path: Path) -> bool:
    """True when ``path`` holds a ``summary.json`` that geoswarm wrote (an object with status and config)."""
    try:
        data = json.loads((path / SUMMARY).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return isinstance(data, dict) and {"status", "config"} <= set(data)


def check_run_target(out: str | Path, force: bool = False) -> None:
    """Refuse ``out`` before a run starts: an existing output needs ``force`` and must be a run folder."""
    check_target(Path(out), is_run_folder, "a geoswarm run folder", force)


def write_run(
    out: str | Path, summary: dict[str, Any], body: Callable[[Path], str | None], force: bool = False
) -> dict[str, Any]:
    """Run ``body(tmp)`` in a temporary sibling of ``out``, record the status in ``summary.json``, rename it in place.

    ``body`` fills ``summary`` and writes its files into ``tmp``; it may return the status of a run that
    finished without an estimate (``no_estimate``), else ``ok`` is recorded. Returns ``summary``.
    An existing ``out`` is replaced only with ``force``, and only if it is a run folder.
    """
    with atomic_output(out, is_run_folder, "a geoswarm run folder", force=force) as tmp:
        try:
            summary["status"] = body(tmp) or "ok"
        except GeoswarmError as exc:
            summary["status"], summary["error"] = "failed", str(exc)
        (tmp / SUMMARY).write_text(dumps(summary), encoding="utf-8")
    return summary
