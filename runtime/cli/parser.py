"""The flags of every command (docs/cli.md): argparse with one-line errors and typed numeric flags."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import NoReturn

from geoswarm.codegen import __version__
from geoswarm.codegen.errors import GeoswarmError
from geoswarm.codegen.literal import real_value


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage dump) and exit code 2."""

    def error(self, message: str) -> NoReturn:
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def number(text: str) -> float:
    """argparse ``type=``: a finite real number read by the whitelist parser (``pi/2``, ``1e-3``)."""
    try:
        return real_value(text)
    except GeoswarmError as exc:
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite real number ({exc})") from None


def count(minimum: int) -> Callable[[str], int]:
    """argparse ``type=``: an integer no smaller than ``minimum``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum} (got {value})")
        return value

    return parse


def _run_flags(p: argparse.ArgumentParser) -> None:
    """The lattice flags shared by ``simulate`` and ``control`` (docs/cli.md)."""
    p.add_argument("dir")
    p.add_argument("--head", required=True, help="x0,y0,vx,vy (write --head=-5,... for a negative first value)")
    p.add_argument("--followers", type=count(3), required=True, help="number of followers N (at least 3)")
    p.add_argument("--d", type=number, required=True, help="inter-agent geodesic distance")
    p.add_argument("--ts", type=number, required=True, help="communication period")
    p.add_argument("--T", type=number, required=True, help="travel time of the head")
    p.add_argument("--side", choices=["left", "right"], default="left")
    p.add_argument("--param", action="append", metavar="NAME=VALUE")
    p.add_argument("--backend", choices=["c", "casadi"], default="c")
    p.add_argument("--step", type=number, default=0.01, help="RK4 step in arclength (default 0.01)")
    p.add_argument("--reference", action="store_true", help="integrate with SciPy DOP853 instead of RK4")
    p.add_argument("--out", required=True, help="run folder")
    p.add_argument("--force", action="store_true", help="replace an existing run folder (only a run folder)")
    p.add_argument("--allow-modified", action="store_true", help="use a folder whose files differ from its manifest")


def _generate_flags(g: argparse.ArgumentParser) -> None:
    g.add_argument("expr", nargs="?", help="the potential F, e.g. 'sin(x/a) + cos(y/a)'")
    g.add_argument("--coords", help="comma-separated coordinate names, e.g. x,y")
    g.add_argument("--from", dest="from_", metavar="FILE.py:ATTR", help="a SymPy expression, Potential or Metric")
    g.add_argument("--param", action="append", metavar="NAME[=VALUE]", help="runtime parameter, or baked value")
    g.add_argument("--default", action="append", metavar="NAME=VALUE", help="default of a runtime parameter")
    g.add_argument("--domain", action="append", metavar="NAME=LO:HI", help="sampling box of a coordinate")
    g.add_argument(
        "--kernel",
        type=lambda text: [q.strip() for q in text.split(",")],
        metavar="Q1,Q2,...",
        help="point quantities the fused NAME_kernel computes in one pass (default: all of them)",
    )
    g.add_argument("--name", required=True, help="C identifier used as the prefix of every symbol")
    g.add_argument("--out", required=True, help="output folder")
    g.add_argument("--force", action="store_true", help="replace an existing generated folder")


def _map_flags(m: argparse.ArgumentParser) -> None:
    """``geoswarm map`` (docs/maps.md)."""
    m.add_argument("dir")
    m.add_argument("--region", required=True, help="the chart rectangle, e.g. x=-4:4,y=-4:4")
    m.add_argument("--passes", type=count(1), help="heads per edge (default: planned to cover the region)")
    m.add_argument("--followers", type=count(3), required=True, help="followers N on each side of a head")
    m.add_argument("--d", type=number, required=True, help="inter-agent geodesic distance")
    m.add_argument("--ts", type=number, required=True, help="communication period")
    m.add_argument("--T", type=number, help="travel time of each head (default: the time to cross the region)")
    m.add_argument("--estimator", default="metric4", help="the swarm's estimator (default metric4)")
    m.add_argument("--noise-pos", type=number, default=0.0, help="std of Gaussian noise on measured positions")
    m.add_argument("--seed", type=count(0), default=0, help="seed of the position noise")
    m.add_argument("--grid", type=count(8), default=200, help="cells per side of the map (default 200)")
    m.add_argument("--reconstruct", choices=["cubic", "linear", "rbf"], default="cubic")
    m.add_argument("--step", type=number, default=0.01, help="RK4 step in arclength (default 0.01)")
    m.add_argument("--param", action="append", metavar="NAME=VALUE")
    where = m.add_mutually_exclusive_group()
    where.add_argument("--workers", type=count(0), default=0, help="local Dask workers (default 0: here)")
    where.add_argument("--scheduler", help="address of a running Dask scheduler, e.g. tcp://host:8786")
    m.add_argument("--out", required=True, help="the map folder")
    m.add_argument("--force", action="store_true", help="replace an existing map folder (only one geoswarm wrote)")


def make_parser() -> argparse.ArgumentParser:
    """Every command and flag of docs/cli.md."""
    ap = Parser(prog="geoswarm", description="Curvature-sensing swarms: symbolic geometry to code.")
    ap.add_argument("--version", action="version", version=f"geoswarm {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=Parser)
    _generate_flags(sub.add_parser("generate", help="derive the geometry of a potential and emit CasADi and C"))
    b = sub.add_parser("build", help="compile a generated folder for the host or a Cortex-M4")
    b.add_argument("dir")
    b.add_argument("--target", choices=["host", "cortex-m4"], default="host")
    b.add_argument("--precision", choices=["double", "float"], default="double")
    b.add_argument("--run", action="store_true", help="cortex-m4: run the self-test under qemu-system-arm")
    b.add_argument("--allow-modified", action="store_true", help="build a folder whose files differ from its manifest")
    v = sub.add_parser("verify", help="check generated code against independent numeric paths (exit 1 on failure)")
    v.add_argument("dir")
    v.add_argument("--points", type=count(1), default=1000, help="random sample size (default 1000)")
    v.add_argument("--seed", type=count(0), default=0)
    v.add_argument("--box", type=number, help="sample [-L, L]^n instead of the manifest's domain")
    v.add_argument("--param", action="append", metavar="NAME=VALUE", help="value of a runtime parameter")
    v.add_argument("--allow-modified", action="store_true", help="verify a folder whose files differ from its manifest")
    sim = sub.add_parser("simulate", help="run the swarm of paper section III on a generated folder")
    _run_flags(sim)
    sim.add_argument("--no-plot", action="store_true", help="skip formation.png (matplotlib's import is most of a run)")
    sim.add_argument(
        "--npz",
        choices=["compressed", "plain"],
        default="compressed",
        help="agents.npz compressed (default, about 2x smaller) or plain (faster to write)",
    )
    sim.add_argument(
        "--noise-pos", type=number, default=0.0, help="std of Gaussian noise on measured positions (chart units)"
    )
    sim.add_argument("--seed", type=count(0), default=0, help="seed of the position noise")
    c = sub.add_parser("control", help="online-DMD formation control (paper section IV)")
    _run_flags(c)
    c.add_argument("--k", type=count(2), default=3, help="snapshots in the first window (default 3)")
    c.add_argument("--data", choices=["original", "approximate"], default="original")
    c.add_argument("--rho", type=number, default=1.0, help="forgetting factor of the odmd predictor (default 1)")
    c.add_argument("--noise", type=number, default=0.0, help="std of absolute Gaussian noise on measured velocities")
    c.add_argument("--seed", type=count(0), default=0)
    c.add_argument(
        "--noise-window",
        choices=["noisy", "clean"],
        default="noisy",
        help="noise on the first window too (default), or on the corrections only",
    )
    c.add_argument("--no-switch", action="store_true", help="odmd predictor: no fallback on ill-conditioned P")
    f = sub.add_parser("figures", help="regenerate the paper's figures as PNG and CSV")
    f.add_argument("--out", required=True)
    f.add_argument("--force", action="store_true", help="replace an existing figures folder (only one geoswarm wrote)")
    fw = f.add_mutually_exclusive_group()
    fw.add_argument("--workers", type=count(0), default=0, help="Figs. 3-4 on N local Dask workers (default 0: here)")
    fw.add_argument("--scheduler", help="Figs. 3-4 on a running Dask cluster, e.g. tcp://host:8786")
    sw = sub.add_parser("sweep", help="a grid of simulate or control runs on Dask, into a Parquet table")
    sw.add_argument("spec", help="SPEC.toml: command, folder(s), [grid] lists, [fixed] values")
    sw.add_argument("--out", required=True, help="the sweep folder (results.parquet inside)")
    where = sw.add_mutually_exclusive_group()
    where.add_argument("--workers", type=count(0), help="local worker processes (default: the cores; 0: serial)")
    where.add_argument("--scheduler", help="address of a running Dask scheduler, e.g. tcp://host:8786")
    sw.add_argument("--resume", action="store_true", help="run only the cells the table does not have yet")
    _map_flags(sub.add_parser("map", help="a curvature map of a region from many passes, against the mesh"))
    be = sub.add_parser("bench", help="benchmarks against the baselines an expert would use")
    be.add_argument(
        "section",
        nargs="?",
        default="all",
        choices=[
            "all",
            "codegen",
            "c",
            "kernel",
            "generate",
            "m4",
            "metrics",
            "sweep",
            "map",
            "verify",
            "swarm",
            "dmd",
        ],
    )
    for p in sub.choices.values():
        p.add_argument("--json", action="store_true", help="machine-readable output on stdout")
    return ap


def expression_arguments(parser: argparse.ArgumentParser, argv: list[str]) -> list[str]:
    """Let ``generate '-x**2-y**2'`` through: a token that starts with '-' but is no flag and no number is
    an expression, so it is marked as a positional with a leading space (the parser strips it)."""
    parsers = [parser]
    for action in parser._actions:  # argparse has no public walk over sub-parsers
        if isinstance(action, argparse._SubParsersAction):
            parsers += list(action.choices.values())
    flags = {opt for p in parsers for action in p._actions for opt in action.option_strings}
    out = []
    for tok in argv:
        name = tok.split("=", 1)[0]
        is_expr = tok.startswith("-") and name not in flags and not tok.startswith("--") and len(tok) > 1
        out.append(" " + tok if is_expr and not _is_number(tok) else tok)
    return out


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
