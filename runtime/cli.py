"""The ``geoswarm`` command line (docs/cli.md).

This module only parses flags and prints: every command calls one library
function. A :class:`GeoswarmError` becomes one line on stderr and exit 2; a
failed check is exit 1; anything else is a bug and shows as a traceback.
"""

from __future__ import annotations

import argparse
import importlib.util
import signal
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

import sympy as sp

from geoswarm.codegen import __version__
from geoswarm.codegen.errors import GeoswarmError, InputError
from geoswarm.codegen.parser import parse_number
from geoswarm.codegen.potential import Metric, Potential, check_name


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage dump) and exit code 2."""

    def error(self, message: str) -> NoReturn:
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def number(text: str) -> float:
    """argparse ``type=``: a finite real number read by the whitelist parser (``pi/2``, ``1e-3``)."""
    try:
        return float(parse_number(text))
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


def _split_assign(text: str, flag: str) -> tuple[str, str | None]:
    name, eq, value = text.partition("=")
    name = name.strip()
    if not name.isidentifier():
        raise InputError(f"{flag} {text!r}: expected NAME or NAME=VALUE")
    return name, (value if eq else None)


def _assignments(items: list[str] | None, flag: str, need_value: bool) -> dict[str, str | None]:
    """``NAME[=VALUE]`` items of a repeatable flag; a name given twice is an error, not a silent override."""
    out: dict[str, str | None] = {}
    for item in items or []:
        name, value = _split_assign(item, flag)
        if need_value and value is None:
            raise InputError(f"{flag} {item!r}: expected NAME=VALUE")
        if name in out:
            raise InputError(f"{flag} {name} is given twice")
        out[name] = value
    return out


def parse_params(items: list[str] | None) -> dict[str, sp.Expr | None]:
    """``--param a`` (runtime) / ``--param a=pi/2`` (baked, read by the whitelist parser)."""
    return {k: None if v is None else parse_number(v) for k, v in _assignments(items, "--param", False).items()}


def param_floats(items: list[str] | None) -> dict[str, float]:
    """``--param a=2`` values for commands that run a folder (every value required)."""
    return {k: float(parse_number(v or "")) for k, v in _assignments(items, "--param", True).items()}


def parse_domain(items: list[str] | None) -> dict[str, tuple[float, float]]:
    """``--domain x=lo:hi`` per coordinate."""
    out = {}
    for name, value in _assignments(items, "--domain", True).items():
        lo, colon, hi = (value or "").partition(":")
        if not colon:
            raise InputError(f"--domain {name}={value}: expected NAME=LO:HI")
        out[name] = (float(parse_number(lo)), float(parse_number(hi)))
    return out


def _load_from(spec: str) -> Any:
    path, colon, attr = spec.rpartition(":")
    if not colon or not path or not attr:
        raise InputError(f"--from {spec!r}: expected FILE.py:ATTR")
    if not Path(path).is_file():
        raise InputError(f"--from: no file {path}")
    mod_spec = importlib.util.spec_from_file_location(f"_geoswarm_user_{Path(path).stem}", path)
    if mod_spec is None or mod_spec.loader is None:
        raise InputError(f"--from {path}: not a Python file")
    module = importlib.util.module_from_spec(mod_spec)
    try:
        mod_spec.loader.exec_module(module)  # the user's own trusted file (docs/cli.md)
    except Exception as exc:
        raise InputError(f"--from {path}: importing it failed: {type(exc).__name__}: {exc}") from None
    if not hasattr(module, attr):
        raise InputError(f"--from {path}: it has no attribute {attr!r}")
    return getattr(module, attr)


def source_from_args(args: argparse.Namespace) -> Potential | Metric:
    """Build the Potential or Metric a ``generate`` invocation describes."""
    params, domain = parse_params(args.param), parse_domain(args.domain)
    defaults = {k: parse_number(v or "") for k, v in _assignments(args.default, "--default", True).items()}
    if bool(args.from_) == bool(args.expr):
        raise InputError("give the potential either as EXPR (with --coords) or as --from FILE.py:ATTR")
    check_name(args.name)
    if args.expr:
        if not args.coords:
            raise InputError("EXPR needs --coords, e.g. --coords x,y")
        return Potential.parse(
            args.expr, args.coords.split(","), params, name=args.name, domain=domain, defaults=defaults
        )
    obj = _load_from(args.from_)
    if isinstance(obj, (Potential, Metric)):
        by_name = {s.name: s for s in (*obj.coords, *obj.params)}
        merged = {**obj.params, **{by_name.get(k, sp.Symbol(k, real=True)): v for k, v in params.items()}}
        first = obj.expr if isinstance(obj, Potential) else obj.expr_matrix
        return type(obj)(
            first,
            obj.coords,
            merged,
            name=args.name,
            domain=domain or obj.domain,
            defaults={**obj.defaults, **defaults},
            **({"signature": obj.signature} if isinstance(obj, Metric) else {}),
        )
    if isinstance(obj, sp.Basic):
        if not args.coords:
            raise InputError("--from with a bare expression needs --coords")
        symbols = {s.name: s for s in obj.free_symbols if isinstance(s, sp.Symbol)}
        coords = [symbols.get(c, sp.Symbol(c)) for c in args.coords.split(",")]
        psyms = {symbols.get(k, sp.Symbol(k)): v for k, v in params.items()}
        return Potential(obj, coords, psyms, name=args.name, domain=domain, defaults=defaults)
    raise InputError(f"--from: {args.from_} is a {type(obj).__name__}, not a SymPy expression, Potential or Metric")


def swarm_config(args: argparse.Namespace) -> Any:
    """The SwarmConfig of ``simulate``/``control`` flags; head components go through the whitelist parser."""
    from geoswarm.codegen.manifest import Manifest
    from geoswarm.runtime.swarm import SwarmConfig

    manifest = Manifest.read(args.dir)
    try:
        head = tuple(float(parse_number(v)) for v in args.head.split(","))
    except GeoswarmError as exc:
        raise InputError(f"head {args.head!r}: {exc}", param="head") from None
    cfg = SwarmConfig(
        head=head,
        followers=args.followers,
        d=args.d,
        ts=args.ts,
        T=args.T,
        side=args.side,
        step=args.step,
        reference=args.reference,
        params=manifest.param_values(param_floats(args.param)),
    )
    cfg.validate()
    return cfg


def cmd_generate(args: argparse.Namespace) -> dict[str, Any]:
    from geoswarm.codegen.folder import write_generated

    return write_generated(source_from_args(args), args.out, force=args.force)


def cmd_build(args: argparse.Namespace) -> dict[str, Any]:
    from geoswarm.runtime.build import build

    result = build(args.dir, args.target, args.precision, run=args.run, allow_modified=args.allow_modified)
    st = result.get("selftest") or {}
    if st.get("failed") or st.get("exit_code"):
        result["error"] = f"self-test failed: {st.get('failed')} failed"
    return result


def cmd_verify(args: argparse.Namespace) -> dict[str, Any]:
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


def cmd_simulate(args: argparse.Namespace) -> dict[str, Any]:
    from geoswarm.runtime.swarm import simulate

    summary = simulate(
        args.dir,
        swarm_config(args),
        args.out,
        backend=args.backend,
        force=args.force,
        allow_modified=args.allow_modified,
    )
    return _finished(summary, args.out)


def cmd_control(args: argparse.Namespace) -> dict[str, Any]:
    from geoswarm.runtime.control import ControlConfig, control

    cc = ControlConfig(
        k=args.k, data=args.data, rho=args.rho, noise=args.noise, seed=args.seed, switch=not args.no_switch
    )
    summary = control(
        args.dir,
        swarm_config(args),
        cc,
        args.out,
        backend=args.backend,
        force=args.force,
        allow_modified=args.allow_modified,
    )
    return _finished(summary, args.out)


def cmd_figures(args: argparse.Namespace) -> dict[str, Any]:
    from geoswarm.runtime.figures import make_figures

    return make_figures(args.out, progress=not args.json, force=args.force)


def cmd_bench(args: argparse.Namespace) -> dict[str, Any]:
    from geoswarm.runtime.bench import run_bench

    return run_bench(args.section, progress=not args.json)


def _print_build(result: dict[str, Any]) -> None:
    print(f"built {result['target']} {result['precision']}:")
    for a in result["artifacts"]:
        print(f"  {a}")
    if result.get("sizes"):
        s = result["sizes"]
        print(f"  size of the library object: text {s['text']} B, data {s['data']} B, bss {s['bss']} B")
    if result.get("selftest"):
        print(f"  self-test: {result['selftest']['passed']} passed, {result['selftest']['failed']} failed")


def print_human(command: str, result: dict[str, Any]) -> None:
    """What a person reads after each command (``--json`` prints the record instead)."""
    if command == "generate":
        print(f"wrote {result['out']} ({len(result['files'])} files)")
    elif command == "build":
        _print_build(result)
    elif command == "verify":
        from geoswarm.runtime.check import format_table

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
        from geoswarm.runtime.bench import format_rows

        print(format_rows(result["rows"]))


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
    _run_flags(sub.add_parser("simulate", help="run the swarm of paper section III on a generated folder"))
    c = sub.add_parser("control", help="online-DMD formation control (paper section IV)")
    _run_flags(c)
    c.add_argument("--k", type=count(2), default=3, help="snapshots in the first window (default 3)")
    c.add_argument("--data", choices=["original", "approximate"], default="original")
    c.add_argument("--rho", type=number, default=1.0, help="forgetting factor of the odmd predictor (default 1)")
    c.add_argument("--noise", type=number, default=0.0, help="std of absolute Gaussian noise on measured velocities")
    c.add_argument("--seed", type=count(0), default=0)
    c.add_argument("--no-switch", action="store_true", help="odmd predictor: no fallback on ill-conditioned P")
    f = sub.add_parser("figures", help="regenerate the paper's figures as PNG and CSV")
    f.add_argument("--out", required=True)
    f.add_argument("--force", action="store_true", help="replace an existing figures folder (only one geoswarm wrote)")
    be = sub.add_parser("bench", help="benchmarks against the baselines an expert would use")
    be.add_argument("section", nargs="?", default="all", choices=["all", "codegen", "c", "verify", "swarm", "dmd"])
    for p in sub.choices.values():
        p.add_argument("--json", action="store_true", help="machine-readable output on stdout")
    return ap


COMMANDS: dict[str, Callable[[argparse.Namespace], dict[str, Any]]] = {
    "generate": cmd_generate,
    "build": cmd_build,
    "verify": cmd_verify,
    "simulate": cmd_simulate,
    "control": cmd_control,
    "figures": cmd_figures,
    "bench": cmd_bench,
}


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that every ``with`` block cleans up as for Ctrl-C."""


def _on_sigterm(signum: int, frame: object) -> None:
    raise Terminated()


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
    if args.json:
        from geoswarm.runtime.rundir import dumps

        sys.stdout.write(dumps(result))
    else:
        print_human(args.command, result)
    if result.get("error"):
        print(f"geoswarm {args.command}: error: {result['error']}", file=sys.stderr)
        return 1
    return 1 if result.get("pass") is False else 0


if __name__ == "__main__":
    sys.exit(main())
