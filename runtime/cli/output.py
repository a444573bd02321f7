"""What a person reads after each run command (``--json`` prints the record instead): tables made from the
JSON records of ``simulate``, ``control``, ``map``, ``sweep`` and ``figures`` (docs/cli.md)."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def _cell(v: float | None, width: int) -> str:
    return f"{v:{width}.3g}" if v is not None else f"{'-':>{width}}"


def format_summary(summary: dict[str, Any]) -> str:
    """A simulate record: estimator statistics as a table, then the conjugate-point line and the wall time."""
    lines = [f"{'estimator':14} {'mean %':>9} {'median %':>9} {'p90 %':>9} {'max %':>9} {'kept':>6} {'lost@conj':>9}"]
    for name, st in summary["estimators"].items():
        lines.append(
            f"{name:14} {_cell(st['mean_pct'], 9)} {_cell(st['median_pct'], 9)} {_cell(st['p90_pct'], 9)} "
            f"{_cell(st['max_pct'], 9)} {st['n_kept']:6d} {st['n_lost_conjugate']:9d}"
        )
    c = summary["conjugate"]
    lines.append(
        f"conjugate points: {c['geodesics_with_zero']} orthogonal geodesics with a zero of J"
        + (f", first at s = {c['min_s']:.4f}" if c["min_s"] is not None else "")
    )
    lines.append(f"wall time {summary['wall_s']:.3f} s")
    return "\n".join(lines)


def format_control(summary: dict[str, Any]) -> str:
    """A control record: the first follower's numbers per predictor, as a table, then the predictors' notes."""
    lines = [
        f"{'predictor':22} {'1-step mean%':>12} {'1-step max%':>11} {'10-step max%':>12} {'fallback':>8} "
        f"{'NaN':>4} {'form. max':>10} {'form. rms':>10}"
    ]
    for name, p in summary["predictors"].items():
        f = summary["formation"][name]
        lines.append(
            f"{name:22} {_cell(p['one_step_mean_pct'], 10):>12} {_cell(p['one_step_max_pct'], 10):>11} "
            f"{_cell(p['open_loop10_max_pct'], 10):>12} {p['fallback_fraction']:8.2f} {p['nan_count']:4d} "
            f"{_cell(f['max'], 10)} {_cell(f['rms'], 10)}"
        )
    for name, note in summary.get("notes", {}).items():
        lines.append(f"note: {name}: {note}")
    return "\n".join(lines)


def format_map(summary: dict[str, Any]) -> str:
    """A map record: the coverage, each method's scaled error as a table, and the wall time."""
    lines = [
        f"coverage {100 * summary['coverage']:.1f} % of {summary['config']['grid']}² cells, "
        f"{summary['config']['passes']} passes"
    ]
    lines.append(f"{'method':14} {'median %':>10} {'p90 %':>10} {'coverage':>9}  (scaled error |κ̂ − K| / max|K|)")
    rows = {**summary["estimators"], "mesh": summary["mesh"]}
    for name, st in rows.items():
        lines.append(
            f"{name:14} {st['median_scaled_pct']:10.4g} {st['p90_scaled_pct']:10.4g} {100 * st['coverage']:8.1f}%"
        )
    lines.append(f"wall time {summary['wall_s']:.2f} s")
    return "\n".join(lines)


def format_sweep(result: dict[str, Any]) -> str:
    """A sweep record: runs, failures, wall time and the table."""
    return f"{result['runs']} runs ({result['failed']} failed) in {result['wall_s']:.1f} s: {result['table']}"


def format_figures(result: dict[str, Any]) -> str:
    """A figures record: one line per figure, its PNG and CSV."""
    return "\n".join(f"{fig['name']}: {fig['png']} ({Path(fig['csv']).name})" for fig in result["figures"])


FORMATS = {
    "simulate": format_summary,
    "control": format_control,
    "map": format_map,
    "sweep": format_sweep,
    "figures": format_figures,
}
