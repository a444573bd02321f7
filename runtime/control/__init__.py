"""Online-DMD formation control (paper section IV): the OnlineDMD model, the predictors and the loop.

The names below load on first use (PEP 562): ``geoswarm control --help`` reads only ``ControlConfig``'s
declarations, without NumPy or SciPy.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .config import ControlConfig
    from .loop import control, run_control
    from .odmd import BatchedOnlineDMD, OnlineDMD
    from .predictors import PREDICTORS, make_predictor
    from .results import FOLLOWER_FIELDS, ControlResult, ControlSummary, FollowerRow, PredictorRun

_LAZY = {
    "FOLLOWER_FIELDS": "results",
    "PREDICTORS": "predictors",
    "BatchedOnlineDMD": "odmd",
    "ControlConfig": "config",
    "ControlResult": "results",
    "ControlSummary": "results",
    "FollowerRow": "results",
    "OnlineDMD": "odmd",
    "PredictorRun": "results",
    "control": "loop",
    "make_predictor": "predictors",
    "run_control": "loop",
}

__all__ = [
    "FOLLOWER_FIELDS",
    "PREDICTORS",
    "BatchedOnlineDMD",
    "ControlConfig",
    "ControlResult",
    "ControlSummary",
    "FollowerRow",
    "OnlineDMD",
    "PredictorRun",
    "control",
    "make_predictor",
    "run_control",
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])
