"""The ``geoswarm`` command line (docs/cli.md).

This module only parses flags and prints: every command calls one library
function. A :class:`GeoswarmError` becomes one line on stderr and exit 2; a
failed check is exit 1; anything else is a bug and shows as a traceback.
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

from geoswarm.codegen.errors import GeoswarmError, InputError

from .inputs import (
    build_precision,
    check_out,
    control_config,
    map_config,
    param_floats,
    source_from_args,
    swarm_config,
)
from .output import FORMATS
from .parser import expression_arguments, make_parser

if TYPE_CHECKING:  # the commands' modules load only when their command runs
    from geoswarm.runtime.bench import BenchResult
    from geoswarm.runtime.build import BuildRecord
    from geoswarm.runtime.check import VerifyResult
    from geoswarm.runtime.cluster import ClusterState
    from geoswarm.runtime.control import ControlSummary
    from geoswarm.runtime.design import DesignResult
    from geoswarm.runtime.figures import FiguresIndex
    from geoswarm.runtime.folder import Folder
    from geoswarm.runtime.maps import MapSummary
    from geoswarm.runtime.swarm import SimulateSummary
    from geoswarm.runtime.sweep import SweepSummary


def cmd_generate(args: argparse.Namespace) -> dict[str, Any]:
    from geoswarm.codegen.folder import STAGES, write_generated
    from geoswarm.runtime.progress import stages

    source = source_from_args(args)
    with stages(STAGES, "generate", enabled=not args.json) as progress:
        return write_generated(source, args.out, force=args.force, progress=progress, kernel=args.kernel)


def cmd_build(args: argparse.Namespace) -> BuildRecord:
    from dataclasses import replace

    from geoswarm.runtime.build import build

    precision = build_precision(args.target, args.precision)
    result = build(args.dir, args.target, precision, run=args.run, allow_modified=args.allow_modified)
    st = result.selftest
    if st is not None and (st.failed or st.exit_code):
        result = replace(result, error=f"self-test failed: {st.failed} failed")
    return result


def cmd_verify(args: argparse.Namespace) -> VerifyResult:
    from geoswarm.runtime.check import verify

    return verify(
        args.dir,
        points=args.points,
        seed=args.seed,
        box=args.box,
        params=param_floats(args.param),
        progress=not args.json,
        allow_modified=args.allow_modified,
    )


R = TypeVar("R", bound="_Summary")


class _Summary(Protocol):
    @property
    def status(self) -> str: ...

    @property
    def error(self) -> str | None: ...


def _finished(summary: R, out: str) -> R:
    """The summary of a run that finished (``ok``, or ``no_estimate``: main() prints the reason); a failed run
    is its one-line error."""
    if summary.status not in ("ok", "no_estimate"):
        raise InputError(f"{summary.error} (partial results in {out}/summary.json)")
    return summary


def _opened(args: argparse.Namespace) -> Folder:
    """The run's folder, opened once: the trust decision of --allow-modified is made here."""
    from geoswarm.runtime.folder import open_folder

    return open_folder(args.dir, allow_modified=getattr(args, "allow_modified", False))


def cmd_simulate(args: argparse.Namespace) -> SimulateSummary:
    from geoswarm.runtime.swarm import simulate

    from .drawer import figure_drawer

    handle = _opened(args)
    cfg = swarm_config(args, handle.manifest)
    compress = args.npz == "compressed"
    with figure_drawer(not args.no_plot):  # matplotlib's import on the other core while the run computes
        summary = simulate(handle, cfg, args.out, args.backend, not args.no_plot, args.force, compress, not args.json)
    return _finished(summary, args.out)


def cmd_control(args: argparse.Namespace) -> ControlSummary:
    from geoswarm.runtime.control import control

    cc = control_config(args)
    handle = _opened(args)
    cfg = swarm_config(args, handle.manifest)
    summary = control(handle, cfg, cc, args.out, backend=args.backend, force=args.force, progress=not args.json)
    return _finished(summary, args.out)


def cmd_figures(args: argparse.Namespace) -> FiguresIndex:
    from geoswarm.runtime.extras import require
    from geoswarm.runtime.figures import make_figures

    require("maps")  # the figures draw a curvature map

    return make_figures(
        args.out, progress=not args.json, force=args.force, workers=args.workers, scheduler=args.scheduler
    )


def cmd_bench(args: argparse.Namespace) -> BenchResult:
    from geoswarm.runtime.bench import run_bench

    return run_bench(args.section, progress=not args.json)


def cmd_sweep(args: argparse.Namespace) -> SweepSummary:
    from geoswarm.runtime.extras import require
    from geoswarm.runtime.sweep import sweep

    require("sweep")

    return sweep(
        args.spec, args.out, workers=args.workers, scheduler=args.scheduler, resume=args.resume, progress=not args.json
    )


def cmd_map(args: argparse.Namespace) -> MapSummary:
    from geoswarm.runtime.extras import require
    from geoswarm.runtime.maps import curvature_map

    require("maps")

    handle = _opened(args)
    cfg = map_config(args, handle.manifest)
    summary = curvature_map(
        handle,
        cfg,
        args.out,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=not args.json,
        force=args.force,
    )
    return _finished(summary, args.out)


def cmd_design(args: argparse.Namespace) -> DesignResult:
    from geoswarm.runtime.design import DesignConfig, design
    from geoswarm.runtime.params import for_cli, from_args

    handle = _opened(args)
    params = handle.manifest.param_values(param_floats(args.param))
    # no --head: None, the paper's head (from_args reads a vector from its text only)
    paper: dict[str, Any] = {} if args.head is not None else {"head": None}
    cfg: DesignConfig = from_args(DesignConfig, args, region=args.region, params=params, **paper)
    try:
        return design(
            handle, cfg, check=args.check, workers=args.workers, scheduler=args.scheduler, progress=not args.json
        )
    except InputError as exc:
        raise for_cli(exc, DesignConfig) from None


def print_human(command: str, result: dict[str, Any]) -> None:
    """What a person reads after each command (``--json`` prints the record instead)."""
    print(FORMATS[command](result))


def cmd_cluster(args: argparse.Namespace) -> ClusterState:
    """``geoswarm cluster start|stop|status``: the LocalCluster kept running between commands."""
    from geoswarm.runtime import cluster
    from geoswarm.runtime.engine import local_workers

    if args.action == "start":
        return cluster.start(local_workers(args.workers), args.scheduler_file)
    if args.workers is not None:
        raise InputError(f"--workers is for cluster start, not {args.action}", param="workers")
    return cluster.stop(args.scheduler_file) if args.action == "stop" else cluster.status(args.scheduler_file)


COMMANDS: dict[str, Callable[[argparse.Namespace], Any]] = {
    "generate": cmd_generate,
    "build": cmd_build,
    "verify": cmd_verify,
    "simulate": cmd_simulate,
    "control": cmd_control,
    "figures": cmd_figures,
    "bench": cmd_bench,
    "sweep": cmd_sweep,
    "map": cmd_map,
    "design": cmd_design,
    "cluster": cmd_cluster,
}


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that every ``with`` block cleans up as for Ctrl-C."""


def _on_sigterm(signum: int, frame: object) -> None:
    raise Terminated()


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``geoswarm`` console script: exit 0 ok, 1 a check or self-test failed, 2 a user error,
    130 interrupted (SIGINT), 143 terminated (SIGTERM)."""
    parser = make_parser()
    args = parser.parse_args(expression_arguments(parser, sys.argv[1:] if argv is None else list(argv)))
    signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        check_out(getattr(args, "out", None))
        result = COMMANDS[args.command](args)
        record = result.to_json() if hasattr(result, "to_json") else result
    except GeoswarmError as exc:
        print(f"geoswarm {args.command}: error: {exc.for_cli()}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"geoswarm {args.command}: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print(f"geoswarm {args.command}: terminated", file=sys.stderr)
        return 143
    if args.json:
        from geoswarm.runtime.rundir import dumps

        sys.stdout.write(dumps(record))
    else:
        print_human(args.command, record)
    if record.get("error"):
        print(f"geoswarm {args.command}: error: {record['error']}", file=sys.stderr)
        return 1
    if record.get("status") == "no_estimate":  # the run finished and wrote its results: not an error
        print(f"geoswarm {args.command}: no estimate: {record.get('reason')}", file=sys.stderr)
    return 1 if record.get("pass") is False else 0
