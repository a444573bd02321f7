"""What a person reads after each command (``--json`` prints the record instead): text made from the JSON record
of every command (docs/cli.md), so the printed table and the ``--json`` output cannot disagree."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def _cell(v: float | None, width: int) -> str:
    return f"{v:{width}.3g}" if v is not None else f"{'-':>{width}}"


def format_summary(summary: dict[str, Any]) -> str:
    """A simulate record: estimator statistics as a table (with the median error bar E and the calibration,
    the share of kept points within 2E, for the estimators that have one), then the conjugate-point line and
    the wall time."""
    lines = [
        f"{'estimator':14} {'mean %':>9} {'median %':>9} {'p90 %':>9} {'max %':>9} {'kept':>6} {'lost@conj':>9} "
        f"{'median E':>9} {'cal. %':>6}"
    ]
    for name, st in summary["estimators"].items():
        cal = st.get("calibration")
        lines.append(
            f"{name:14} {_cell(st['mean_pct'], 9)} {_cell(st['median_pct'], 9)} {_cell(st['p90_pct'], 9)} "
            f"{_cell(st['max_pct'], 9)} {st['n_kept']:6d} {st['n_lost_conjugate']:9d} "
            f"{_cell(st.get('error_bar_median'), 9)} {_cell(None if cal is None else 100 * cal, 6)}"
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
    """A map record: the coverage, each method's scaled error (and, with an error bar, its median and
    calibration) as a table, the jet's radius and degree, and the wall time."""
    lines = [
        f"coverage {100 * summary['coverage']:.1f} % of {summary['config']['grid']}² cells, "
        f"{summary['config']['passes']} passes"
    ]
    lines.append(
        f"{'method':14} {'median %':>10} {'p90 %':>10} {'coverage':>9} {'E median %':>11} {'calib.':>7}"
        "  (scaled error |κ̂ − K| / max|K|; calibration: share with |κ̂ − K| ≤ 2E)"
    )
    rows = {**summary["estimators"], "mesh": summary["mesh"]}
    for name, st in rows.items():
        bar = st.get("error_bar_median")
        cal = st.get("calibration")
        lines.append(
            f"{name:14} {_g(st['median_scaled_pct'])} {_g(st['p90_scaled_pct'])} {100 * st['coverage']:8.1f}% "
            f"{_g(bar, 11)} {'' if cal is None else f'{100 * cal:6.1f}%':>7}"
        )
    jet = summary.get("jet")
    if jet:
        lines.append(
            f"jet: radius {jet['radius']:.3g}, degree {jet['degree']}, {jet['samples']} pooled samples "
            f"({jet['model']} noise model), {jet['cpu_s']:.2f} s CPU"
        )
    lines.append(f"wall time {summary['wall_s']:.2f} s")
    return "\n".join(lines)


def _g(value: float | None, width: int = 10) -> str:
    """A number in ``width`` columns (4 significant digits), blank for None."""
    return f"{'':>{width}}" if value is None else f"{value:{width}.4g}"


def format_sweep(result: dict[str, Any]) -> str:
    """A sweep record: runs, failures, wall time and the table."""
    return f"{result['runs']} runs ({result['failed']} failed) in {result['wall_s']:.1f} s: {result['table']}"


def format_figures(result: dict[str, Any]) -> str:
    """A figures record: one line per figure, its PNG and CSV."""
    return "\n".join(f"{fig['name']}: {fig['png']} ({Path(fig['csv']).name})" for fig in result["figures"])


def format_table(record: dict[str, Any]) -> str:
    """The verify rows as a table for people, with a closing verdict line."""
    lines = [f"{'check':24} {'quantity':22} {'max_abs':>10} {'max_rel':>10} {'tol':>8}  result"]
    for r in record["checks"]:
        if r["pass"] is None:
            lines.append(f"{r['name']:24} {r['quantity']:22} {'':>10} {'':>10} {'':>8}  skipped: {r['skipped']}")
            continue
        lines.append(
            f"{r['name']:24} {r['quantity']:22} {r['max_abs']:10.2e} {r['max_rel']:10.2e} {r['tol']:8.0e}  "
            + ("pass" if r["pass"] else "FAIL")
        )
    failed = [f"{r['name']}/{r['quantity']}" for r in record["checks"] if r["pass"] is False]
    lines.append("all checks pass" if not failed else f"FAILED: {', '.join(failed)}")
    return "\n".join(lines)


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, int):
        return str(v)
    return f"{v:.4g}"


def format_rows(rows: list[dict[str, Any]]) -> str:
    """The bench rows (``bench --json``'s ``rows``) as a plain table for people."""
    head = ["section", "case", "value", "unit", "peer", "peer_value", "ratio", "note"]
    table = [head] + [
        [_fmt(r[k]) if k in ("value", "peer_value", "ratio") else str(r[k] or "-") for k in head] for r in rows
    ]
    widths = [max(len(line[i]) for line in table) for i in range(len(head))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(line, widths, strict=True)).rstrip() for line in table)


def format_build(record: dict[str, Any]) -> str:
    """The artifacts of a build, the object's section sizes and the self-test counts, one per line."""
    lines = [f"built {record['target']} {record['precision']}:"]
    lines += [f"  ({record['note']})"] if record.get("note") else []
    lines += [f"  {a}" for a in record["artifacts"]]
    if record.get("sizes"):
        s = record["sizes"]
        lines.append(f"  size of the library object: text {s['text']} B, data {s['data']} B, bss {s['bss']} B")
    if record.get("selftest"):
        lines.append(f"  self-test: {record['selftest']['passed']} passed, {record['selftest']['failed']} failed")
    return "\n".join(lines)


def format_generate(result: dict[str, Any]) -> str:
    """A generate record: the folder and how many files it holds."""
    return f"wrote {result['out']} ({len(result['files'])} files)"


def format_bench(result: dict[str, Any]) -> str:
    """A bench record: its rows as a table."""
    return format_rows(result["rows"])


def format_design(result: dict[str, Any]) -> str:
    """A design record: the recommended formation, its prediction and, with --check, the measurement."""
    rec, noise, jet = result["recommended"], result["noise"], result["jet"]
    passes = f", {rec['passes']} passes per edge ({rec['runs']} runs)" if "passes" in rec else ""
    lines = [
        f"noise: S = {noise['pos']:g} on chart x, y, H = {noise['height']:g} on the height ({noise['model']} model); "
        f"target median |K_est - K|/|K| <= {result['target_pct']:g} %",
        f"recommended: {rec['followers']} followers, d = {rec['d']:g}, t_s = {rec['ts']:g}{passes}, T = {rec['T']:g}",
        f"communications: {result['communications']} (agents x communication times; "
        f"{result['candidates_weighed']} candidates weighed)",
        f"jet: R = {jet['radius']:.3g}, D = {jet['degree']}",
        f"predicted median error: {result['predicted_median_pct']:.3g} %",
    ]
    if "measured_median_pct" in result:
        lines.append(
            f"measured median error:  {result['measured_median_pct']:.3g} % (measured / predicted "
            f"{_fmt(result['ratio'])}; calibration {100 * result['calibration']:.1f} % within 2E)"
        )
    return "\n".join(lines)


def format_cluster(record: dict[str, Any]) -> str:
    """A cluster record: its status, and where it runs and is written down."""
    where = f" at {record['address']} ({record['workers']} workers, pid {record['pid']})" if record["address"] else ""
    return f"cluster {record['status']}{where}; scheduler file {record['scheduler_file']}"


FORMATS = {
    "generate": format_generate,
    "build": format_build,
    "verify": format_table,
    "bench": format_bench,
    "simulate": format_summary,
    "control": format_control,
    "map": format_map,
    "cluster": format_cluster,
    "sweep": format_sweep,
    "figures": format_figures,
    "design": format_design,
}
