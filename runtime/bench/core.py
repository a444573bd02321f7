"""Shared parts of ``geoswarm bench``: the row of docs/cli.md, medians, and peers run with a time cap.

Every row has ``ratio = peer_value / value`` (bigger is better for geoswarm), and a row
with a peer says in its note who is ahead and by how much ("geoswarm ahead 1.81×").
Peers that may hang run in a subprocess with a 60 s cap and get
``peer_value: null, note: "timeout"``.
"""

from __future__ import annotations

import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from geoswarm.codegen.toolchain import HOST

PEER_CAP_S = 60.0
# Every timing program, geoswarm's and the peers', is compiled with these (the library's host optimisation;
# NDEBUG as a release build of Eigen wants) and run with p on its command line, so none can fold p in.
OPT_FLAGS = (*HOST.opt_flags, "-DNDEBUG")
C_CMD = ("cc", "-std=gnu99")
CXX_CMD = ("c++", "-std=gnu++14")
PARAM = "2"


@dataclass(frozen=True)
class Timing:
    """What a timing program prints: its ns/point per timed loop (the statistic its row names), and the sum
    of every output of its function over all the points (the checksum: change any output's formula and it
    changes)."""

    ns: tuple[float, ...]
    checksum: float


def compile_timer(
    src: Path, exe: Path, includes: tuple[Path, ...] = (), first: Path | None = None, sources: tuple[Path, ...] = ()
) -> Path:
    """Compile a timing program with :data:`OPT_FLAGS` (C++ for ``.cc``); ``first`` is ``-include``d, so the
    function under test is in the timer's translation unit and can inline into its loop, as header-only
    C++ does; ``sources`` are compiled beside it as translation units of their own."""
    cmd = [*(CXX_CMD if src.suffix == ".cc" else C_CMD), *OPT_FLAGS, *(f"-I{d}" for d in includes)]
    cmd += ["-include", str(first)] if first is not None else []
    files = [str(src), *map(str, sources)]
    subprocess.run([*cmd, *files, "-lm", "-o", str(exe)], check=True, capture_output=True, text=True)
    return exe


def run_timer(exe: Path, param: str = PARAM) -> Timing:
    """Run a timing program with the parameter value ``param`` on its command line."""
    lines = subprocess.run([str(exe), param], check=True, capture_output=True, text=True).stdout.splitlines()
    return Timing(tuple(float(v) for v in lines[0].split()), float(lines[1].split()[1]))


@dataclass(frozen=True)
class Row:
    """One measurement: ``value`` in ``unit``, and the peer's ``peer_value`` on the same case when there is
    one, with ``ratio = peer_value / value``."""

    section: str
    case: str
    value: float | None
    unit: str
    peer: str | None
    peer_value: float | None
    ratio: float | None
    note: str

    def to_json(self) -> dict[str, Any]:
        """The row as ``bench --json`` prints it."""
        return {
            "section": self.section,
            "case": self.case,
            "value": self.value,
            "unit": self.unit,
            "peer": self.peer,
            "peer_value": self.peer_value,
            "ratio": self.ratio,
            "note": self.note,
        }


@dataclass(frozen=True)
class BenchResult:
    """The rows of one ``geoswarm bench`` run, in section order."""

    rows: tuple[Row, ...]

    def to_json(self) -> dict[str, Any]:
        """The ``bench --json`` record: ``{"rows": [...]}``."""
        return {"rows": [r.to_json() for r in self.rows]}


def verdict(ratio: float, ours: str = "geoswarm", peer: str = "peer") -> str:
    """Who is ahead and by how much, from ``ratio = peer_value / value``: "geoswarm ahead 1.81×",
    "peer ahead 1.20×", or "level (1.00×)" when the two agree to the two decimals shown."""
    if f"{ratio:.2f}" == "1.00":
        return "level (1.00×)"
    return f"{ours} ahead {ratio:.2f}×" if ratio > 1 else f"{peer} ahead {1 / ratio:.2f}×"


def row(
    section: str,
    case: str,
    value: float | None,
    unit: str,
    peer: str | None = None,
    peer_value: float | None = None,
    note: str = "",
    ahead: tuple[str, str] | None = ("geoswarm", "peer"),
) -> Row:
    """One bench row; ``ratio = peer_value / value`` when both are known, and then the note starts with
    :func:`verdict` under the two sides' names ``ahead`` (None: a ratio that is no race, such as a share)."""
    ratio = (peer_value / value) if (peer_value is not None and value) else None
    if ratio is not None and ratio > 0 and ahead is not None:
        note = verdict(ratio, *ahead) + (f"; {note}" if note else "")
    return Row(section, case, value, unit, peer, peer_value, ratio, note)


def median_time(fn: Callable[[], Any], repeats: int) -> float:
    """Median wall time of ``repeats`` calls of ``fn`` (noisy 2-core machines: medians, never means)."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def run_peer(code: str, args: list[str], cap: float = PEER_CAP_S) -> float | None:
    """Run a peer script in a subprocess; its last stdout line is its time in seconds, None on timeout."""
    values = run_peer_values(code, args, cap)
    return None if values is None else values[-1]


def run_peer_values(code: str, args: list[str], cap: float = PEER_CAP_S) -> list[float] | None:
    """Run a peer script in a subprocess; the numbers on its last stdout line, None on timeout. A peer that
    fails raises ``RuntimeError`` with its last stderr line (a missing package names itself there)."""
    try:
        proc = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=cap)
    except subprocess.TimeoutExpired:
        return None
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"peer failed: {last}")
    return [float(v) for v in proc.stdout.strip().splitlines()[-1].split()]


@contextmanager
def golden_copy(name: str) -> Iterator[Path]:
    """A private copy of the checked-in generated folder ``name`` (benchmarks build into it, not the package)."""
    root = Path(str(resources.files("geoswarm.generated")))
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / name
        shutil.copytree(root / name, folder, ignore=shutil.ignore_patterns("build"))
        yield folder
