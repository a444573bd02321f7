"""Online-DMD formation control (paper section IV): the OnlineDMD model, the predictors and the loop."""

from .loop import control, run_control
from .odmd import BatchedOnlineDMD, OnlineDMD
from .predictors import PREDICTORS, ControlConfig, make_predictor
from .results import FOLLOWER_FIELDS, ControlResult, ControlSummary, FollowerRow, PredictorRun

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
