"""Online-DMD formation control (paper section IV): the OnlineDMD model, the predictors and the loop."""

from .loop import control, format_control, run_control
from .odmd import BatchedOnlineDMD, OnlineDMD
from .predictors import PREDICTORS, ControlConfig, make_predictor

__all__ = [
    "PREDICTORS",
    "BatchedOnlineDMD",
    "ControlConfig",
    "OnlineDMD",
    "control",
    "format_control",
    "make_predictor",
    "run_control",
]
