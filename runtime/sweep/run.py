"""``geoswarm sweep``: the cells of a spec on the engine (docs/sweep.md), into a resumable Parquet table.

Everything a user can get wrong is refused before the out folder is touched: the spec, every cell, the
folders' files, parameter names against the table's columns and the run flags, the scheduler's address. The
folder then has one writer (:mod:`.lock`); ``sweep.json`` records the spec's and each folder's content digest
when the first run starts, and ``resume`` refuses a changed spec or folder, then runs only the keys no part
of the table has yet.
"""

from __future__ import annotations

import hashlib
import json
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from geoswarm.codegen.errors import InputError, ManifestError
from geoswarm.runtime.engine import Run, execute, parse_scheduler
from geoswarm.runtime.folder import Folder, open_folder

from .commands import COMMANDS
from .lock import LOCK, hold
from .spec import Cell, Spec
from .table import MARKER, TABLE, SetAside, Table, check_columns

CHECK_QUIET_S = 1.0  # checking the cells shows a bar only once it has taken this long
ALLOW_MODIFIED = "; regenerate it, or pass --allow-modified to use it as it is"


@dataclass(frozen=True)
class SweepSummary:
    """What a sweep did: the runs it made (a resumed sweep: only the missing ones), how many failed, where
    the table is, and the wall time."""

    runs: int
    failed: int
    table: str
    wall_s: float
    status: str = "ok"
    set_aside: tuple[str, ...] = ()

    def to_json(self) -> dict[str, Any]:
        """The ``sweep --json`` record (docs/cli.md)."""
        return {
            "status": self.status,
            "runs": self.runs,
            "failed": self.failed,
            "table": self.table,
            "wall_s": self.wall_s,
        } | ({"set_aside": list(self.set_aside)} if self.set_aside else {})


def _open(spec: Spec) -> dict[str, Folder]:
    """Each folder opened once, its files checked against its manifest. A sweep has no ``--allow-modified``
    (a table's rows must name the content that produced them), so a modified folder is refused as such."""
    handles = {}
    for f in spec.folders:
        try:
            handles[f] = open_folder(f)
        except ManifestError as exc:
            text = str(exc)
            if text.endswith(ALLOW_MODIFIED):
                text = text[: -len(ALLOW_MODIFIED)] + "; regenerate it (a sweep runs only unmodified folders)"
            raise ManifestError(f"folder: {text}") from None
    return handles


def _check_cells(spec: Spec, progress: bool) -> Cell:
    """Walk every cell once before anything runs (the first refusal stops it); a bar appears only when this
    takes longer than ``CHECK_QUIET_S`` (10⁶ cells). Returns the first cell (the table's schema)."""
    from geoswarm.runtime.progress import bar

    t0, first, pb = time.monotonic(), None, None
    try:
        for n, cell in enumerate(spec.cells(keyed=False), 1):
            first = first or cell
            if pb is None and n % 256 == 0 and time.monotonic() - t0 > CHECK_QUIET_S:
                pb = bar(spec.count(), "checking", progress, unit="cell")
                pb.update(n)
            elif pb is not None:
                pb.update()
    finally:
        if pb is not None:
            pb.close()
    assert first is not None  # a spec has at least one folder and one cell
    return first


def record_of(spec: Spec, handles: dict[str, Folder]) -> dict[str, Any]:
    """What ``sweep.json`` holds: the spec (its command, folders and tables), its digest, and each folder's
    content digest (its manifest's, which lists every file's sha256)."""
    spec_part = {"command": spec.command, "folders": list(spec.folders), "grid": spec.grid, "fixed": spec.fixed}
    canon = json.dumps(spec_part, sort_keys=True, separators=(",", ":"))
    digests = {f: h.manifest.digest for f, h in handles.items()}
    return {**spec_part, "spec_digest": hashlib.sha256(canon.encode()).hexdigest(), "folder_digests": digests}


def _refuse_foreign(out: Path) -> None:
    """Refusals that need no lock, before anything is written: ``out`` is a file, or a folder of something
    else (a sweep's own lock file alone does not count)."""
    if out.exists() and not out.is_dir():
        raise InputError(f"out {out} is a file; choose a new --out", param="out")
    if out.is_dir() and not (out / MARKER).is_file() and any(p.name != LOCK for p in out.iterdir()):
        raise InputError(f"out {out} exists and is not a sweep folder; choose a new --out", param="out")


def _check_marker(out: Path, record: dict[str, Any], resume: bool) -> bool:
    """Under the lock: whether ``out`` holds this sweep already (then ``resume`` must be given, with the same
    spec and the same folders' content), else False."""
    marker = out / MARKER
    if not marker.is_file():
        return False
    if not resume:
        raise InputError(f"out {out} holds a sweep already: --resume continues it, or choose a new --out", param="out")
    try:
        old = json.loads(marker.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        raise InputError(f"out {out}: its {MARKER} cannot be read; choose a new --out", param="out") from None
    if not isinstance(old, dict) or "spec_digest" not in old:
        raise InputError(
            f"out {out}: its {MARKER} records no digests (an older sweep); choose a new --out", param="out"
        )
    if old["spec_digest"] != record["spec_digest"]:
        changed = next((k for k in ("command", "folders", "grid", "fixed") if old.get(k) != record[k]), "spec")
        raise InputError(
            f"out {out} holds a different sweep (its {changed} differ); --resume needs the same spec", param="out"
        )
    for folder, digest in record["folder_digests"].items():
        was = old.get("folder_digests", {}).get(folder)
        if was != digest:
            raise InputError(
                f"out {out}: folder {folder} changed since the sweep began (content digest {str(was)[:12]}, now "
                f"{digest[:12]}); resuming would mix two folders' rows under one name: choose a new --out",
                param="out",
            )
    return True


def _write_marker(out: Path, record: dict[str, Any]) -> None:
    tmp = out / f".{MARKER}.tmp"
    tmp.write_text(json.dumps(record, indent=2), encoding="utf-8")
    tmp.rename(out / MARKER)


def _runs(spec: Spec, handles: dict[str, Folder], cells: Iterator[Cell]) -> Iterator[Run[Any]]:
    """The cells as the engine's runs: each cell's typed config built from its parameters here (what travels
    is the config), the cell itself as the tag."""
    command = COMMANDS[spec.command]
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
    t0 = time.perf_counter()
    if workers is not None and workers < 0:
        raise InputError(f"workers must be at least 0 (got {workers})", param="workers")
    if scheduler is not None:
        parse_scheduler(scheduler)
    spec = Spec.read(spec_path)
    check_columns(spec)
    handles = _open(spec)
    first = _check_cells(spec, progress)
    record = record_of(spec, handles)
    out = Path(out)
    _refuse_foreign(out)
    made = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    with hold(out, cleanup=made, marker=MARKER):
        started = _check_marker(out, record, resume)
        table = Table(out, spec, first, record["folder_digests"])
        done, aside = table.done_keys() if started else (set(), [])
        for item in aside:
            print(f"geoswarm sweep: {item.line()}", file=sys.stderr)
        left = sum(1 for c in spec.cells() if c.key not in done) if done else spec.count()
        failed = _run(spec, handles, table, done, left, (workers, scheduler, progress), record if not started else None)
    return _summary(left, failed, out, t0, aside)


def _run(
    spec: Spec,
    handles: dict[str, Folder],
    table: Table,
    done: set[str],
    left: int,
    where: tuple[int | None, str | None, bool],
    record: dict[str, Any] | None,
) -> int:
    """Run the cells not ``done`` into ``table``; ``record`` (a new sweep) is written as ``sweep.json`` once
    the engine is up, just before the first run. Returns how many runs failed."""
    from geoswarm.runtime.progress import bar

    if not left:  # a resumed sweep with nothing left: no cluster to start
        return 0
    workers, scheduler, progress = where
    failed = 0
    runs = _runs(spec, handles, (c for c in spec.cells() if c.key not in done))
    try:
        with (
            execute(runs, COMMANDS[spec.command].task, workers, scheduler, count=left) as results,
            bar(left, "sweep", progress, unit="run") as pb,
        ):
            if record is not None:
                _write_marker(table.out, record)
            for run, outcome in results:
                failed += outcome.status != "ok"
                table.add(run.tag, outcome)
                pb.set_postfix_str(f"failed {failed}")
                pb.update()
    finally:
        table.flush()  # the runs that finished are kept, also on Ctrl-C
    return failed


def _summary(runs: int, failed: int, out: Path, t0: float, aside: list[SetAside]) -> SweepSummary:
    return SweepSummary(
        runs=runs,
        failed=failed,
        table=str(out / TABLE),
        wall_s=time.perf_counter() - t0,
        set_aside=tuple(a.moved for a in aside),
    )
