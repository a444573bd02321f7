"""``geoswarm bench startup``: the paper case through the command line, each case beside the bare imports
that are its floor (NumPy for a run without its figure, NumPy and matplotlib's Figure with Agg for one with
it), and the targets of docs/cli.md ("Start-up") in the note.

Each command runs in a fresh interpreter, as a user runs it; wall and CPU (user + sys) times are the medians
of the repeats, and the run's own time (``wall_s`` of summary.json) is subtracted to give the start-up.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .core import Row, golden_copy, row

NUMPY = "import numpy"
FIGURE = "import numpy, matplotlib.figure, matplotlib.backends.backend_agg"
BASELINE = f"python -c '{NUMPY}'"
FIGURE_BASELINE = f"python -c '{FIGURE}'"
TARGETS = {"geoswarm --help": 0.1, "paper case --no-plot": 0.2, "paper case with its figure": 0.5}  # wall s
PAPER = ["--param", "a=2", "--head=0,0,cos(pi/18),sin(pi/18)", "--followers", "100", "--d", "0.1", "--ts", "0.1"]
PAPER += ["--T", "10"]


def _geoswarm() -> list[str]:
    """The ``geoswarm`` console script beside this interpreter, else ``python -m geoswarm.runtime.cli``."""
    script = Path(sys.executable).with_name("geoswarm")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "geoswarm.runtime.cli"]


def _timed(argv: list[str]) -> tuple[float, float]:
    """Wall and CPU (user + sys) seconds of one child process, which must succeed."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    err = proc.stderr.read().decode() if proc.stderr else ""
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(argv[:3])}... failed: {(err.strip().splitlines() or ['no output'])[-1]}")
    return wall, usage.ru_utime + usage.ru_stime


def _medians(argv: list[str], repeats: int, out: Path | None = None) -> tuple[float, float, float | None]:
    """Median wall, CPU and (for a run writing ``out/summary.json``) in-run seconds of ``repeats`` runs."""
    walls, cpus, runs = [], [], []
    for _ in range(repeats):
        wall, cpu = _timed(argv)
        walls.append(wall)
        cpus.append(cpu)
        if out is not None:
            runs.append(float(json.loads((out / "summary.json").read_text())["wall_s"]))
    run = statistics.median(runs) if runs else None
    return statistics.median(walls), statistics.median(cpus), run


def _note(case: str, repeats: int, cpu: float) -> str:
    """A row's note: the repeats, the CPU median and the case's target (docs/cli.md, "Start-up")."""
    target = f"; target {TARGETS[case]:g} s" if case in TARGETS else ""
    return f"median of {repeats}; CPU {cpu:.3f} s{target}"


def bench_startup(repeats: int = 7) -> list[Row]:
    """``--help``, and the paper case with and without its figure, each beside the bare imports that are its
    floor (``import numpy``; with the figure, matplotlib's Figure and Agg too): wall medians, with CPU, the
    run's own time, the start-up and the target in the note."""
    floors = {code: _medians([sys.executable, "-c", code], repeats) for code in (NUMPY, FIGURE)}
    base_wall = floors[NUMPY][0]
    rows = []
    for case, args in (("geoswarm --help", ["--help"]), ("geoswarm simulate --help", ["simulate", "--help"])):
        wall, cpu, _ = _medians([*_geoswarm(), *args], repeats)
        rows.append(row("startup", case, wall, "s", BASELINE, base_wall, _note(case, repeats, cpu)))
    with golden_copy("sincos") as folder, tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        paper = [*_geoswarm(), "simulate", str(folder), *PAPER, "--force", "--out", str(out)]
        _timed([*paper, "--no-plot"])  # builds the library once, outside the timing
        cases: tuple[tuple[str, list[str], str], ...] = (
            ("paper case --no-plot", ["--no-plot"], NUMPY),
            ("paper case with its figure", [], FIGURE),
        )
        for case, extra, floor in cases:
            wall, cpu, run = _medians([*paper, *extra], repeats, out)
            assert run is not None
            note = f"{_note(case, repeats, cpu)}; run {run:.3f} s, start-up {wall - run:.3f} s"
            rows.append(row("startup", case, wall, "s", f"python -c '{floor}'", floors[floor][0], note))
    for code, (wall, cpu, _) in floors.items():
        rows.append(row("startup", f"python -c '{code}'", wall, "s", note=f"median of {repeats}; CPU {cpu:.3f} s"))
    return rows
