"""What a person reads after ``verify``, ``bench`` and ``build``: the ``--json`` record as text.

Each formatter takes the command's JSON record (the result's ``to_json()``), so the printed table and the
``--json`` output cannot disagree.
"""

from __future__ import annotations

from typing import Any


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
    lines += [f"  {a}" for a in record["artifacts"]]
    if record.get("sizes"):
        s = record["sizes"]
        lines.append(f"  size of the library object: text {s['text']} B, data {s['data']} B, bss {s['bss']} B")
    if record.get("selftest"):
        lines.append(f"  self-test: {record['selftest']['passed']} passed, {record['selftest']['failed']} failed")
    return "\n".join(lines)
