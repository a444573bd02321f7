"""The results table of a sweep (docs/sweep.md): a directory of Parquet parts
(``DIR/results.parquet/part-*.parquet``), each written atomically as runs finish, so the client holds at most
one part and a killed client or worker loses at most the runs in flight. Its columns: the cell's key, index,
folder and folder_digest (the content digest of the folder that produced the row), its parameters, the
command's result columns (the fields of its row type), status, error, wall_s. A part that cannot be read back is
set aside into ``DIR/damaged/`` (renamed, never deleted) and its runs are redone.
"""

from __future__ import annotations

import json
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from geoswarm.runtime import extras
from geoswarm.runtime.engine import Outcome

from .commands import COMMANDS
from .spec import Cell, Spec, SpecError

MARKER = "sweep.json"
TABLE = "results.parquet"
DAMAGED = "damaged"
PART = re.compile(r"^part-(\d+)-\d+\.parquet$")
HEAD = [("key", "string"), ("index", "int64"), ("folder", "string"), ("folder_digest", "string")]
TAIL = [("status", "string"), ("error", "string"), ("wall_s", "float64")]
PART_ROWS = 64
PART_SECONDS = 5.0


def _param_type(value: Any) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "int64"
    if isinstance(value, float):
        return "float64"
    return "string"  # text, and a head as JSON


def schema(spec: Spec, cell: Cell) -> Any:
    """One schema for every part (the cell's parameters, the summary, status): parts read as one table."""
    pa = extras.load("pyarrow")

    types = {"float64": pa.float64(), "int64": pa.int64(), "string": pa.string(), "bool": pa.bool_()}
    fields = [*HEAD, *((k, _param_type(v)) for k, v in cell.params.items())]
    fields += [*COMMANDS[spec.command].columns(), *TAIL]
    return pa.schema([(name, types[t]) for name, t in fields])


def check_columns(spec: Spec) -> None:
    """Refuse a parameter named like one of the table's own columns (a runtime parameter ``status``, say):
    the table could not hold both, and that is found here, before any run, not when the first part is
    written."""
    own = [name for name, _ in [*HEAD, *COMMANDS[spec.command].columns(), *TAIL]]
    for table, keys in (("grid", spec.grid), ("fixed", spec.fixed)):
        for k in keys:
            if k in own:
                raise SpecError(
                    f"{table}.{k}: the name of one of the table's own columns; rename the folder's runtime parameter"
                )


@dataclass(frozen=True)
class SetAside:
    """A part that could not be read back: where it was, where it was moved, and why (one line)."""

    part: str
    moved: str
    reason: str

    def line(self) -> str:
        """The one line a person reads about it."""
        return f"{self.part} is damaged ({self.reason}); set aside as {self.moved}, its runs are redone"


class Table:
    """The results table as a directory of Parquet parts, written atomically one part at a time."""

    def __init__(self, out: Path, spec: Spec, first: Cell, digests: dict[str, str]) -> None:
        self.out = out
        self.dir = out / TABLE
        self.command = COMMANDS[spec.command]
        self.digests = digests
        self.rows: list[dict[str, Any]] = []
        self.parts = 1 + max((int(m.group(1)) for m in map(PART.match, self._names()) if m), default=-1)
        self.schema = schema(spec, first)
        self.flushed = time.monotonic()

    def _names(self) -> list[str]:
        return sorted(p.name for p in self.dir.glob("part-*.parquet")) if self.dir.is_dir() else []

    def done_keys(self) -> tuple[set[str], list[SetAside]]:
        """The keys already in the table, and the parts set aside because they could not be read back whole
        with this sweep's columns (each is renamed into ``DIR/damaged/``, never deleted). One part is read
        at a time (at most 64 rows): memory stays flat."""
        pa = extras.load("pyarrow")
        pq = extras.load("pyarrow.parquet")

        keys: set[str] = set()
        aside: list[SetAside] = []
        for name in self._names():
            part = self.dir / name
            try:
                data = pq.read_table(part)
                if not data.schema.equals(self.schema, check_metadata=False):
                    raise ValueError("its columns are not this sweep's")
            except (OSError, ValueError, pa.ArrowException) as exc:
                aside.append(self._set_aside(part, (str(exc).splitlines() or [type(exc).__name__])[0]))
                continue
            keys.update(data.column("key").to_pylist())
        return keys, aside

    def _set_aside(self, part: Path, reason: str) -> SetAside:
        target = self.out / DAMAGED
        target.mkdir(exist_ok=True)
        n = 1
        while (target / f"{part.name}.damaged-{n}").exists():
            n += 1
        moved = target / f"{part.name}.damaged-{n}"
        part.rename(moved)
        return SetAside(str(part), str(moved), reason)

    def add(self, cell: Cell, outcome: Outcome[Any]) -> None:
        """Buffer the row of one run (a failed run has its result columns null); a full buffer is flushed."""
        params = {k: json.dumps(v) if isinstance(v, list) else v for k, v in cell.params.items()}
        params = {k: float(v) if self.schema.field(k).type == "double" else v for k, v in params.items()}
        values = self.command.values(outcome.value) if outcome.value is not None else {}
        status = {"status": outcome.status, "error": outcome.error, "wall_s": outcome.wall_s}
        reason = getattr(outcome.value, "reason", None)
        if outcome.status == "ok" and reason:  # the run finished, but an estimator kept no point
            status.update(status="no_estimate", error=reason)
        self.rows.append(
            {
                "key": cell.key,
                "index": cell.index,
                "folder": Path(cell.folder).name,
                "folder_digest": self.digests[cell.folder],
                **params,
                **values,
                **status,
            }
        )
        if len(self.rows) >= PART_ROWS or time.monotonic() - self.flushed > PART_SECONDS:
            self.flush()

    def flush(self) -> None:
        """Write the buffered rows as the next part (temporary name, then rename: a part is whole or absent)."""
        pa = extras.load("pyarrow")
        pq = extras.load("pyarrow.parquet")

        self.flushed = time.monotonic()
        if not self.rows:
            return
        self.dir.mkdir(parents=True, exist_ok=True)
        table = pa.Table.from_pylist(self.rows, schema=self.schema)
        name = f"part-{self.parts:06d}-{os.getpid()}.parquet"
        tmp = self.dir / f".{name}.tmp"
        pq.write_table(table, tmp)
        tmp.rename(self.dir / name)
        self.parts += 1
        self.rows = []
