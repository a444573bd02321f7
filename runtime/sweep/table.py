"""The results table of a sweep (docs/sweep.md): a directory of Parquet parts
(``DIR/results.parquet/part-*.parquet``), each written atomically as runs finish, so the client holds at most
one part and a killed client or worker loses at most the runs in flight. Its columns: the cell's key, index
and folder, its parameters, the command's result columns (the fields of its row type), status, error, wall_s.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

from geoswarm.runtime.engine import Outcome

from .commands import COMMANDS
from .spec import Cell, Spec

MARKER = "sweep.json"
TABLE = "results.parquet"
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
    import pyarrow as pa

    types = {"float64": pa.float64(), "int64": pa.int64(), "string": pa.string(), "bool": pa.bool_()}
    fields = [("key", "string"), ("index", "int64"), ("folder", "string")]
    fields += [(k, _param_type(v)) for k, v in cell.params.items()]
    fields += [*COMMANDS[spec.command].columns(), ("status", "string"), ("error", "string"), ("wall_s", "float64")]
    return pa.schema([(name, types[t]) for name, t in fields])


class Table:
    """The results table as a directory of Parquet parts, written atomically one part at a time."""

    def __init__(self, out: Path, spec: Spec, first: Cell) -> None:
        self.dir = out / TABLE
        self.command = COMMANDS[spec.command]
        self.rows: list[dict[str, Any]] = []
        self.parts = len(list(self.dir.glob("part-*.parquet"))) if self.dir.is_dir() else 0
        self.schema = schema(spec, first)
        self.flushed = time.monotonic()

    def done_keys(self) -> set[str]:
        """The keys already in the table (only that column is read: memory stays flat)."""
        import pyarrow.parquet as pq

        keys: set[str] = set()
        for part in sorted(self.dir.glob("part-*.parquet")):
            keys.update(pq.read_table(part, columns=["key"]).column("key").to_pylist())
        return keys

    def add(self, cell: Cell, outcome: Outcome[Any]) -> None:
        """Buffer the row of one run (a failed run has its result columns null); a full buffer is flushed."""
        params = {k: json.dumps(v) if isinstance(v, list) else v for k, v in cell.params.items()}
        params = {k: float(v) if self.schema.field(k).type == "double" else v for k, v in params.items()}
        values = self.command.values(outcome.value) if outcome.value is not None else {}
        status = {"status": outcome.status, "error": outcome.error, "wall_s": outcome.wall_s}
        self.rows.append(
            {"key": cell.key, "index": cell.index, "folder": Path(cell.folder).name, **params, **values, **status}
        )
        if len(self.rows) >= PART_ROWS or time.monotonic() - self.flushed > PART_SECONDS:
            self.flush()

    def flush(self) -> None:
        """Write the buffered rows as the next part (temporary name, then rename: a part is whole or absent)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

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
