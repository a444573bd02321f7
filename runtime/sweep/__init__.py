"""Sweeps on Dask distributed: a spec's grid of simulate or control runs, a resumable Parquet table."""

from .engine import execute, sweep
from .spec import Cell, Spec, SpecError

__all__ = ["Cell", "Spec", "SpecError", "execute", "sweep"]
