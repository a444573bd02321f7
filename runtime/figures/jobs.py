"""The figures as independent jobs on local workers (docs/sweep.md, "Figures on workers"): each figure is
computed whole by one worker, exactly as it is in this process (its own runs serially there), and the
workers take the longest first. The figures' files are the same bytes wherever each was made."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from geoswarm.runtime.progress import Silent

# Every figure's serial seconds, roughly, on the 2-core machine (from a profile of one serial run): the
# estimate of the work the engine's rule judges, and the order the workers take them in (the longest first).
SERIAL_S = {
    "fig8": 9.0,
    "fig34:d": 4.5,
    "fig34:ts": 3.5,
    "fig9": 2.5,
    "fig7": 1.5,
    "fig5": 1.2,
    "fig6": 0.8,
    "fig1": 0.3,
}
ORDER = ("fig1", "fig34:ts", "fig34:d", "fig5", "fig6", "fig7", "fig8", "fig9")  # the index's order
_LIBS: dict[Path, Any] = {}  # the loaded folders of a figures run's working copy, per process


@dataclass(frozen=True)
class FigureJob:
    """One figure to make: its name (``fig34:ts`` for Fig. 3), the output folder and the working copy of the
    generated folders (built already)."""

    name: str
    out: Path
    work: Path


@dataclass(frozen=True)
class FigureDone:
    """A made figure's index entry and how many steps of the figures bar it took."""

    entry: dict[str, str]
    steps: int


def remember(work: Path, libs: Any) -> None:
    """Keep the loaded folders of ``work`` in this process: forked workers inherit them, loaded."""
    _LIBS[work] = libs


def _libs(work: Path) -> Any:
    """The loaded folders of ``work``: inherited, or loaded here once (a worker forked from a fresh server)."""
    if work not in _LIBS:
        from geoswarm.runtime.backends import load

        from .paper import POTENTIALS

        _LIBS[work] = {name: (work / name, load(work / name)) for name in POTENTIALS}
    return _LIBS[work]


def make_one(name: str, libs: Any, out: Path, bar: Any, workers: int, scheduler: str | None) -> dict[str, str]:
    """Figure ``name`` into ``out`` (its index entry); ``workers`` and ``scheduler`` for its own runs."""
    from . import paper

    if name.startswith("fig34:"):
        return paper.fig34(libs, out, bar, name.split(":")[1], workers, scheduler)
    if name in ("fig8", "fig9"):
        return dict(getattr(paper, name)(libs, out, bar, workers, scheduler))
    return dict(getattr(paper, name)(libs, out, bar))


def run_figure(job: FigureJob, shared: Any = None) -> FigureDone:
    """One figure on a worker, its runs serially there; the steps it took are counted, not drawn (the bar is
    this process's)."""
    del shared
    steps = Silent()
    entry = make_one(job.name, _libs(job.work), job.out, steps, 0, None)
    return FigureDone(entry, steps.n)


def on_workers(libs: Any, out: Path, work: Path, bar: Any, workers: int | None) -> list[dict[str, str]]:
    """Every figure into ``out`` on ``workers`` local processes (longest first), by the engine's rule (too
    little work stays here, with one note); the index entries in ORDER."""
    from geoswarm.runtime.maps.parallel import run_blocks

    remember(work, libs)
    jobs = [FigureJob(name, out, work) for name in sorted(ORDER, key=lambda n: -SERIAL_S[n])]
    done = run_blocks(
        run_figure,
        jobs,
        workers=workers,
        what="figures",
        tick=lambda d: bar.update(d.value.steps),
        estimate_s=sum(SERIAL_S.values()),
    )
    made = {job.name: d.value.entry for job, d in zip(jobs, done, strict=True)}
    return [made[name] for name in ORDER]
