"""``geoswarm sweep``: the cells of a spec on the engine (docs/sweep.md), into a resumable Parquet table.

``resume`` runs only the keys no part of the table has yet.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from geoswarm.codegen.errors import InputError
from geoswarm.runtime.engine import Run, execute
from geoswarm.runtime.folder import open_folder

from .commands import COMMANDS
from .spec import Cell, Spec
from .table import MARKER, TABLE, Table


@dataclass(frozen=True)
class SweepSummary:
    """What a sweep did: the runs it made (a resumed sweep: only the missing ones), how many failed, where
    the table is, and the wall time."""

    runs: int
    failed: int
    table: str
    wall_s: float
    status: str = "ok"

    def to_json(self) -> dict[str, Any]:
        """The ``sweep --json`` record (docs/cli.md)."""
        return {
            "status": self.status,
            "runs": self.runs,
            "failed": self.failed,
            "table": self.table,
            "wall_s": self.wall_s,
        }


def _prepare(out: Path, spec: Spec, resume: bool) -> None:
    marker = out / MARKER
    if out.exists() and not marker.is_file():
        if any(out.iterdir()):
            raise InputError(f"{out} exists and is not a sweep folder; choose a new --out", param="out")
    elif marker.is_file() and not resume:
        raise InputError(f"{out} holds a sweep already: --resume continues it, or choose a new --out", param="out")
    out.mkdir(parents=True, exist_ok=True)
    record = {"command": spec.command, "folders": list(spec.folders), "grid": spec.grid, "fixed": spec.fixed}
    if marker.is_file() and json.loads(marker.read_text()) != record:
        raise InputError(f"{out} holds a different sweep; --resume needs the same spec", param="out")
    marker.write_text(json.dumps(record, indent=2))


def _runs(spec: Spec, cells: Iterator[Cell]) -> Iterator[Run[Any]]:
    """The cells as the engine's runs: each folder opened once (its files checked), each cell's typed config
    built from its parameters here (what travels is the config), the cell itself as the tag."""
    command = COMMANDS[spec.command]
    handles = {f: open_folder(f) for f in spec.folders}
    for cell in cells:
        handle = handles[cell.folder]
        yield Run(handle, command.config(handle.manifest, cell.params), cell)


def sweep(
    spec_path: str | Path,
    out: str | Path,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    progress: bool = True,
) -> SweepSummary:
    """Run the spec's cells and write ``out/results.parquet``; returns the sweep summary of docs/cli.md."""
    from geoswarm.runtime.progress import bar

    t0 = time.perf_counter()
    spec = Spec.read(spec_path)
    first = next(spec.cells())
    for _cell in spec.cells():  # every cell checked before anything runs (and before the out folder is made)
        pass
    if workers is not None and workers < 0:
        raise InputError(f"workers must be at least 0 (got {workers})", param="workers")
    out = Path(out)
    _prepare(out, spec, resume)
    table = Table(out, spec, first)
    done = table.done_keys() if resume else set()
    left = sum(1 for c in spec.cells() if c.key not in done) if done else spec.count()
    failed = 0
    try:
        if not left:  # a resumed sweep with nothing left: no cluster to start
            return _summary(0, 0, out, t0)
        runs = _runs(spec, (c for c in spec.cells() if c.key not in done))
        task = COMMANDS[spec.command].task
        with (
            execute(runs, task, workers, scheduler, count=left) as results,
            bar(left, "sweep", progress, unit="run") as pb,
        ):
            for run, outcome in results:
                failed += outcome.status != "ok"
                table.add(run.tag, outcome)
                pb.set_postfix_str(f"failed {failed}")
                pb.update()
    finally:
        table.flush()  # the runs that finished are kept, also on Ctrl-C
    return _summary(left, failed, out, t0)


def _summary(runs: int, failed: int, out: Path, t0: float) -> SweepSummary:
    return SweepSummary(runs=runs, failed=failed, table=str(out / TABLE), wall_s=time.perf_counter() - t0)
