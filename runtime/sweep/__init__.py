"""Sweeps on the engine: a spec's grid of simulate or control runs, a resumable Parquet table."""

from .commands import COMMANDS, Command, ControlRow, SimulateRow
from .run import SweepSummary, sweep
from .spec import Cell, Spec, SpecError

__all__ = ["COMMANDS", "Cell", "Command", "ControlRow", "SimulateRow", "Spec", "SpecError", "SweepSummary", "sweep"]
