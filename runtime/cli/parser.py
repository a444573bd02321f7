"""The flags of every command (docs/cli.md): argparse with one-line errors and typed numeric flags. The run
parameters of ``simulate``, ``control`` and ``map`` are not written here: their flags derive from the config
declarations (geoswarm.runtime.params)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import Any, NoReturn

from geoswarm.codegen import __version__
from geoswarm.runtime.params import add_arguments, count, number

# The flags of each run command that are no config field (docs/cli.md); tests/test_params.py holds the rest
# of each command's flags equal to the declared ones.
RUN_OPTIONS = ("--backend", "--out", "--force", "--allow-modified")
COMMAND_OPTIONS = {
    "simulate": (*RUN_OPTIONS, "--no-plot", "--npz"),
    "control": RUN_OPTIONS,
    "map": ("--workers", "--scheduler", "--out", "--force"),
    "design": ("--check", "--workers", "--scheduler"),
}
# control's --seed is its velocity noise (ControlConfig.seed): control takes no position noise, and no jet
CONTROL_SWARM_EXCLUDE = ("noise_pos", "noise_height", "noise_seed", "jet_radius", "jet_degree")


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage dump) and exit code 2. ``fill`` adds the flags a run command
    derives from its config declarations, once, when that command is parsed or its help shown: only the
    configs of the command that runs are imported (``simulate`` loads no SciPy)."""

    def __init__(self, *args: Any, fill: Callable[[argparse.ArgumentParser], None] | None = None, **kw: Any) -> None:
        # no abbreviations: ``--t 0.5`` would silently set ``--ts`` (every sub-parser is a Parser too)
        kw["allow_abbrev"] = False
        super().__init__(*args, **kw)
        self._fill = fill

    def complete(self) -> Parser:
        """This parser with every flag added (the declared ones too); returns itself."""
        fill, self._fill = self._fill, None
        if fill is not None:
            fill(self)
        return self

    def parse_known_args(self, args: Any = None, namespace: Any = None) -> Any:
        self.complete()
        return super().parse_known_args(args, namespace)

    def format_usage(self) -> str:
        self.complete()
        return super().format_usage()

    def format_help(self) -> str:
        self.complete()
        return super().format_help()

    def error(self, message: str) -> NoReturn:
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _run_options(p: argparse.ArgumentParser) -> None:
    """The flags of ``simulate`` and ``control`` that are no run parameter (docs/cli.md)."""
    p.add_argument("--backend", choices=["c", "casadi"], default="c", help="generated C or CasADi (default c)")
    p.add_argument("--out", required=True, help="run folder")
    p.add_argument("--force", action="store_true", help="replace an existing run folder (only a run folder)")
    p.add_argument("--allow-modified", action="store_true", help="use a folder whose files differ from its manifest")


def _simulate_flags(p: argparse.ArgumentParser) -> None:
    """``geoswarm simulate``: every SwarmConfig flag, then the run's options."""
    from geoswarm.runtime.swarm import SwarmConfig

    p.add_argument("dir", help="the generated folder")
    add_arguments(p, SwarmConfig)
    _run_options(p)
    p.add_argument("--no-plot", action="store_true", help="skip formation.png (matplotlib's import is most of a run)")
    p.add_argument(
        "--npz",
        choices=["compressed", "plain"],
        default="plain",
        help="agents.npz plain (default, fastest to write) or compressed (about 2x smaller, slower)",
    )


def _control_flags(p: argparse.ArgumentParser) -> None:
    """``geoswarm control``: the SwarmConfig flags but the position noise, the run's options, ControlConfig."""
    from geoswarm.runtime.control import ControlConfig
    from geoswarm.runtime.swarm import SwarmConfig

    p.add_argument("dir", help="the generated folder")
    add_arguments(p, SwarmConfig, exclude=CONTROL_SWARM_EXCLUDE)
    _run_options(p)
    add_arguments(p, ControlConfig)


def _map_flags(m: argparse.ArgumentParser) -> None:
    """``geoswarm map`` (docs/maps.md): every MapConfig flag, then where the passes run and the output."""
    from geoswarm.runtime.maps import MapConfig

    m.add_argument("dir", help="the generated folder (a graph potential F(x, y))")
    add_arguments(m, MapConfig)
    where = m.add_mutually_exclusive_group()
    where.add_argument("--workers", type=count(0), default=0, help="local Dask workers (default 0: here)")
    where.add_argument(
        "--scheduler",
        help="address of a running Dask scheduler, e.g. tcp://host:8786"
        " or auto (`geoswarm cluster start`; default: local workers)",
    )
    m.add_argument("--out", required=True, help="the map folder")
    m.add_argument("--force", action="store_true", help="replace an existing map folder (only one geoswarm wrote)")


def _design_flags(p: argparse.ArgumentParser) -> None:
    """``geoswarm design`` (docs/design.md): every DesignConfig flag, then ``--check`` and where it runs."""
    from geoswarm.runtime.design import DesignConfig

    p.add_argument("dir", help="the generated folder (a graph potential F(x, y))")
    add_arguments(p, DesignConfig)
    p.add_argument(
        "--check",
        action="store_true",
        help="run the recommendation with the declared noise and print the measured error",
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=count(0), default=0, help="--check on N local Dask workers (default 0: here)")
    where.add_argument(
        "--scheduler",
        help="--check on a running Dask scheduler, e.g. tcp://host:8786"
        " or auto (`geoswarm cluster start`; default: local workers)",
    )


def _generate_flags(g: argparse.ArgumentParser) -> None:
    g.add_argument("expr", nargs="?", help="the potential F, e.g. 'sin(x/a) + cos(y/a)'")
    g.add_argument("--coords", help="comma-separated coordinate names, e.g. x,y (default: none; EXPR needs them)")
    g.add_argument(
        "--from",
        dest="from_",
        metavar="FILE.py:ATTR",
        help="a SymPy expression, Potential or Metric (default: none, EXPR instead)",
    )
    g.add_argument(
        "--param",
        action="append",
        metavar="NAME[=VALUE]",
        help="runtime parameter, or baked value (repeatable; default: none)",
    )
    g.add_argument(
        "--default",
        action="append",
        metavar="NAME=VALUE",
        help="default of a runtime parameter (repeatable; default: none)",
    )
    g.add_argument(
        "--domain",
        action="append",
        metavar="NAME=LO:HI",
        help="sampling box of a coordinate (chart units; repeatable; default -2:2)",
    )
    g.add_argument(
        "--kernel",
        type=lambda text: [q.strip() for q in text.split(",")],
        metavar="Q1,Q2,...",
        help="point quantities the fused NAME_kernel computes in one pass (default: all of them)",
    )
    g.add_argument("--name", required=True, help="C identifier used as the prefix of every symbol")
    g.add_argument("--out", required=True, help="output folder")
    g.add_argument("--force", action="store_true", help="replace an existing generated folder")


def make_parser() -> argparse.ArgumentParser:
    """Every command and flag of docs/cli.md."""
    ap = Parser(prog="geoswarm", description="Curvature-sensing swarms: symbolic geometry to code.")
    ap.add_argument("--version", action="version", version=f"geoswarm {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=Parser)
    _generate_flags(sub.add_parser("generate", help="derive the geometry of a potential and emit CasADi and C"))
    b = sub.add_parser("build", help="compile a generated folder for the host or a Cortex-M4")
    b.add_argument("dir", help="the generated folder")
    b.add_argument(
        "--target",
        choices=["host", "cortex-m4"],
        default="host",
        help="host shared library or Cortex-M4 (default host)",
    )
    b.add_argument(
        "--precision",
        choices=["double", "float"],
        help="C floating type (default: double on host, float on cortex-m4, whose FPU is single precision)",
    )
    b.add_argument("--run", action="store_true", help="cortex-m4: run the self-test under qemu-system-arm")
    b.add_argument("--allow-modified", action="store_true", help="build a folder whose files differ from its manifest")
    v = sub.add_parser("verify", help="check generated code against independent numeric paths (exit 1 on failure)")
    v.add_argument("dir", help="the generated folder")
    v.add_argument("--points", type=count(1), default=1000, help="random sample size (default 1000)")
    v.add_argument("--seed", type=count(0), default=0, help="seed of the sample points (default 0)")
    v.add_argument(
        "--box",
        type=number,
        help="sample [-L, L]^n instead of the manifest's domain (chart units; default: the domain)",
    )
    v.add_argument(
        "--param",
        action="append",
        metavar="NAME=VALUE",
        help="value of a runtime parameter (repeatable; default: the manifest's)",
    )
    v.add_argument("--allow-modified", action="store_true", help="verify a folder whose files differ from its manifest")
    sub.add_parser("simulate", help="run the swarm of paper section III on a generated folder", fill=_simulate_flags)
    sub.add_parser("control", help="online-DMD formation control (paper section IV)", fill=_control_flags)
    f = sub.add_parser("figures", help="regenerate the paper's figures as PNG and CSV")
    f.add_argument("--out", required=True, help="the figures folder (PNG, CSV and figures.json inside)")
    f.add_argument("--force", action="store_true", help="replace an existing figures folder (only one geoswarm wrote)")
    fw = f.add_mutually_exclusive_group()
    fw.add_argument("--workers", type=count(0), default=0, help="Figs. 3-4 on N local Dask workers (default 0: here)")
    fw.add_argument(
        "--scheduler",
        help="Figs. 3-4 on a running Dask cluster, e.g. tcp://host:8786"
        " or auto (`geoswarm cluster start`; default: local workers)",
    )
    sw = sub.add_parser("sweep", help="a grid of simulate or control runs on Dask, into a Parquet table")
    sw.add_argument("spec", help="SPEC.toml: command, folder(s), [grid] lists, [fixed] values")
    sw.add_argument("--out", required=True, help="the sweep folder (results.parquet inside)")
    where = sw.add_mutually_exclusive_group()
    where.add_argument("--workers", type=count(0), help="local worker processes (default: the cores; 0: serial)")
    where.add_argument(
        "--scheduler",
        help="address of a running Dask scheduler, e.g. tcp://host:8786"
        " or auto (`geoswarm cluster start`; default: local workers)",
    )
    sw.add_argument("--resume", action="store_true", help="run only the cells the table does not have yet")
    cl = sub.add_parser("cluster", help="local Dask workers kept running between commands (--scheduler auto)")
    cl.add_argument("action", choices=["start", "stop", "status"], help="start, stop or show the cluster")
    cl.add_argument("--workers", type=count(1), help="worker processes to start (default: the cores)")
    cl.add_argument(
        "--scheduler-file", help="where the cluster's address is kept (default: the user's cache dir's scheduler.json)"
    )
    sub.add_parser("map", help="a curvature map of a region from many passes, against the mesh", fill=_map_flags)
    sub.add_parser(
        "design", help="the fewest agent-communications that sense K to a target error under noise", fill=_design_flags
    )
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
            "sensing",
            "startup",
        ],
        help="which benchmarks to run (default all)",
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
