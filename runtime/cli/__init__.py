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
from pathlib import Path
from typing import TYPE_CHECKING, Any

from geoswarm.codegen.errors import GeoswarmError, InputError

from .inputs import map_config, param_floats, source_from_args, swarm_config
from .parser import expression_arguments, make_parser

if TYPE_CHECKING:
    from geoswarm.runtime.bench import BenchResult
    from geoswarm.runtime.build import BuildRecord
    from geoswarm.runtime.check import VerifyResult


def cmd_generate(args: argparse.Namespace) -> dict[str, Any]:
    from geoswarm.codegen.folder import write_generated

    return write_generated(source_from_args(args), args.out, force=args.force, kernel=args.kernel)


def cmd_build(args: argparse.Namespace) -> BuildRecord:
    from dataclasses import replace

    from geoswarm.runtime.build import build

    result = build(args.dir, args.target, args.precision, run=args.run, allow_modified=args.allow_modified)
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


def _finished(summary: dict[str, Any], out: str) -> dict[str, Any]:
    if summary["status"] != "ok":
        raise InputError(f"{summary['error']} (partial results in {out}/summary.json)")
    return summary


def _run_options(args: argparse.Namespace) -> dict[str, Any]:
    """The options every run command passes on: backend, --force and --allow-modified."""
    return {"backend": args.backend, "force": args.force, "allow_modified": args.allow_modified}


def cmd_simulate(args: argparse.Namespace) -> dict[str, Any]:
    from geoswarm.runtime.swarm import simulate

    opts = {**_run_options(args), "plot": not args.no_plot, "compress": args.npz == "compressed"}
    return _finished(simulate(args.dir, swarm_config(args), args.out, **opts), args.out)


def cmd_control(args: argparse.Namespace) -> dict[str, Any]:
    from geoswarm.runtime.control import ControlConfig, control

    cc = ControlConfig(
        k=args.k,
        data=args.data,
        rho=args.rho,
        noise=args.noise,
        seed=args.seed,
        switch=not args.no_switch,
        noise_window=args.noise_window,
    )
    return _finished(control(args.dir, swarm_config(args), cc, args.out, **_run_options(args)), args.out)


def cmd_figures(args: argparse.Namespace) -> dict[str, Any]:
    from geoswarm.runtime.figures import make_figures

    return make_figures(
        args.out, progress=not args.json, force=args.force, workers=args.workers, scheduler=args.scheduler
    )


def cmd_bench(args: argparse.Namespace) -> BenchResult:
    from geoswarm.runtime.bench import run_bench

    return run_bench(args.section, progress=not args.json)


def cmd_sweep(args: argparse.Namespace) -> dict[str, Any]:
    from geoswarm.runtime.sweep import sweep

    return sweep(
        args.spec, args.out, workers=args.workers, scheduler=args.scheduler, resume=args.resume, progress=not args.json
    )


def cmd_map(args: argparse.Namespace) -> dict[str, Any]:
    from geoswarm.runtime.maps import curvature_map

    cfg = map_config(args)
    summary = curvature_map(
        args.dir,
        cfg,
        args.out,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=not args.json,
        force=args.force,
    )
    return _finished(summary, args.out)


def _print_build(record: dict[str, Any]) -> None:
    from .report import format_build

    print(format_build(record))


def print_human(command: str, result: dict[str, Any]) -> None:
    """What a person reads after each command (``--json`` prints the record instead)."""
    if command == "generate":
        print(f"wrote {result['out']} ({len(result['files'])} files)")
    elif command == "build":
        _print_build(result)
    elif command == "verify":
        from .report import format_table

        print(format_table(result))
    elif command == "simulate":
        from geoswarm.runtime.swarm import format_summary

        print(format_summary(result))
    elif command == "control":
        from geoswarm.runtime.control import format_control

        print(format_control(result))
    elif command == "figures":
        for fig in result["figures"]:
            print(f"{fig['name']}: {fig['png']} ({Path(fig['csv']).name})")
    elif command == "bench":
        from .report import format_rows

        print(format_rows(result["rows"]))
    elif command == "map":
        from geoswarm.runtime.maps.map import format_map

        print(format_map(result))
    elif command == "sweep":
        print(f"{result['runs']} runs ({result['failed']} failed) in {result['wall_s']:.1f} s: {result['table']}")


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
        result = COMMANDS[args.command](args)
    except GeoswarmError as exc:
        print(f"geoswarm {args.command}: error: {exc.for_cli()}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"geoswarm {args.command}: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print(f"geoswarm {args.command}: terminated", file=sys.stderr)
        return 143
    record = result.to_json() if hasattr(result, "to_json") else result
    if args.json:
        from geoswarm.runtime.rundir import dumps

        sys.stdout.write(dumps(record))
    else:
        print_human(args.command, record)
    if record.get("error"):
        print(f"geoswarm {args.command}: error: {record['error']}", file=sys.stderr)
        return 1
    return 1 if record.get("pass") is False else 0
