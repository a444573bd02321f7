"""The ``geoswarm`` command line (DESIGN §6.1). User errors: one line on stderr, exit 2."""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
from pathlib import Path

import sympy as sp

from geoswarm.codegen.parser import ParseError, parse_number
from geoswarm.codegen.potential import InputError, Metric, Potential, check_name


class UserError(Exception):
    """Raised for any input problem the CLI reports in one line."""


def _split_assign(text: str, flag: str) -> tuple[str, str | None]:
    name, eq, value = text.partition("=")
    name = name.strip()
    if not name.isidentifier():
        raise UserError(f"{flag} {text!r}: expected NAME or NAME=VALUE")
    return name, (value if eq else None)


def parse_params(items: list[str] | None) -> dict[str, sp.Expr | None]:
    """``--param a`` (runtime) / ``--param a=pi/2`` (baked, read by the whitelist parser)."""
    out = {}
    for item in items or []:
        name, value = _split_assign(item, "--param")
        out[name] = None if value is None else parse_number(value)
    return out


def parse_defaults(items: list[str] | None) -> dict[str, sp.Expr]:
    out = {}
    for item in items or []:
        name, value = _split_assign(item, "--default")
        if value is None:
            raise UserError(f"--default {item!r}: expected NAME=VALUE")
        out[name] = parse_number(value)
    return out


def parse_domain(items: list[str] | None) -> dict[str, tuple[float, float]]:
    out = {}
    for item in items or []:
        name, value = _split_assign(item, "--domain")
        lo, colon, hi = (value or "").partition(":")
        if not colon:
            raise UserError(f"--domain {item!r}: expected NAME=LO:HI")
        out[name] = (float(parse_number(lo)), float(parse_number(hi)))
    return out


def _load_from(spec: str):
    path, colon, attr = spec.rpartition(":")
    if not colon or not path or not attr:
        raise UserError(f"--from {spec!r}: expected FILE.py:ATTR")
    if not Path(path).is_file():
        raise UserError(f"--from: no file {path}")
    mod_spec = importlib.util.spec_from_file_location(f"_geoswarm_user_{Path(path).stem}", path)
    module = importlib.util.module_from_spec(mod_spec)
    try:
        mod_spec.loader.exec_module(module)  # the user's own trusted file, as DESIGN §6.1 says
    except Exception as exc:  # noqa: BLE001 - any error in user code becomes one line
        raise UserError(f"--from {path}: importing it failed: {type(exc).__name__}: {exc}") from None
    if not hasattr(module, attr):
        raise UserError(f"--from {path}: it has no attribute {attr!r}")
    return getattr(module, attr)


def source_from_args(args) -> Potential | Metric:
    """Build the Potential or Metric a ``generate`` invocation describes."""
    params, defaults, domain = parse_params(args.param), parse_defaults(args.default), parse_domain(args.domain)
    if args.from_ and args.expr:
        raise UserError("give either EXPR or --from, not both")
    if not args.from_ and not args.expr:
        raise UserError("give the potential as EXPR (with --coords) or as --from FILE.py:ATTR")
    check_name(args.name)
    if args.expr:
        if not args.coords:
            raise UserError("EXPR needs --coords, e.g. --coords x,y")
        return Potential.parse(args.expr, args.coords.split(","), params, name=args.name, domain=domain,
                               defaults=defaults)
    obj = _load_from(args.from_)
    if isinstance(obj, (Potential, Metric)):
        by_name = {s.name: s for s in (*obj.coords, *obj.params)}
        merged = {**obj.params, **{by_name.get(k, sp.Symbol(k, real=True)): v for k, v in params.items()}}
        first = obj.expr if isinstance(obj, Potential) else obj.expr_matrix
        return type(obj)(first, obj.coords, merged, name=args.name, domain=domain or obj.domain,
                         defaults={**obj.defaults, **defaults})
    if isinstance(obj, sp.Basic):
        if not args.coords:
            raise UserError("--from with a bare expression needs --coords")
        by_name = {s.name: s for s in obj.free_symbols}
        coords = [by_name.get(c, sp.Symbol(c)) for c in args.coords.split(",")]
        psyms = {by_name.get(k, sp.Symbol(k)): v for k, v in params.items()}
        return Potential(obj, coords, psyms, name=args.name, domain=domain, defaults=defaults)
    raise UserError(f"--from: {args.from_} is a {type(obj).__name__}, not a SymPy expression, Potential or Metric")


def cmd_generate(args) -> dict:
    from geoswarm.codegen.folder import write_generated
    source = source_from_args(args)
    return write_generated(source, args.out, force=args.force)


def cmd_build(args) -> dict:
    from geoswarm.runtime.build import build
    result = build(args.dir, args.target, args.precision, run=args.run)
    if args.target == "host" or args.run:
        st = result.get("selftest") or {}
        if st.get("failed") or st.get("exit_code"):
            result["error"] = f"self-test failed: {st.get('failed')} failed"
    return result


def cmd_verify(args) -> dict:
    from geoswarm.runtime.verify import verify
    given = {}
    for item in args.param or []:
        name, value = _split_assign(item, "--param")
        if value is None:
            raise UserError(f"--param {item!r}: verify needs NAME=VALUE")
        given[name] = float(parse_number(value))
    box = None if args.box is None else float(parse_number(args.box))
    say = None if args.json else (lambda msg: print(f"verify: {msg} ...", file=sys.stderr, flush=True))
    return verify(args.dir, points=args.points, seed=args.seed, box=box, params=given, progress=say)


def cmd_simulate(args) -> dict:
    from geoswarm.codegen.folder import read_manifest
    from geoswarm.runtime.run import config_from_args, simulate
    manifest = read_manifest(args.dir)
    cfg = config_from_args(args, manifest)
    summary = simulate(args.dir, cfg, args.out, backend=args.backend)
    if summary["status"] != "ok":
        raise UserError(f"{summary['error']} (partial results in {args.out}/summary.json)")
    return summary


def cmd_control(args) -> dict:
    from geoswarm.codegen.folder import read_manifest
    from geoswarm.runtime.control import ControlConfig, control
    from geoswarm.runtime.run import config_from_args
    manifest = read_manifest(args.dir)
    cfg = config_from_args(args, manifest)
    cc = ControlConfig(k=args.k, data=args.data, rho=float(parse_number(args.rho)),
                       noise=float(parse_number(args.noise)), seed=args.seed, switch=not args.no_switch)
    summary = control(args.dir, cfg, cc, args.out, backend=args.backend)
    if summary["status"] != "ok":
        raise UserError(f"{summary['error']} (partial results in {args.out}/summary.json)")
    return summary


def cmd_figures(args) -> dict:
    from geoswarm.runtime.figures import make_figures
    return make_figures(args.out, progress=not args.json)


def cmd_bench(args) -> dict:
    from geoswarm.runtime.bench import run_bench
    return run_bench(args.section)


def _print_human(command: str, result: dict) -> None:
    if command == "generate":
        print(f"wrote {result['out']} ({len(result['files'])} files)")
    elif command == "build":
        print(f"built {result['target']} {result['precision']}:")
        for a in result["artifacts"]:
            print(f"  {a}")
        if result.get("sizes"):
            s = result["sizes"]
            print(f"  size of the library object: text {s['text']} B, data {s['data']} B, bss {s['bss']} B")
        if result.get("selftest"):
            print(f"  self-test: {result['selftest']['passed']} passed, {result['selftest']['failed']} failed")
    elif command == "verify":
        from geoswarm.runtime.verify import format_table
        print(format_table(result))
    elif command == "simulate":
        from geoswarm.runtime.run import format_summary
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
    else:
        print(json.dumps(result, indent=2))


def _run_flags(p: argparse.ArgumentParser) -> None:
    """The lattice flags shared by ``simulate`` and ``control`` (DESIGN §6.1)."""
    p.add_argument("dir")
    p.add_argument("--head", required=True, help="x0,y0,vx,vy (write --head=-5,... for a negative first value)")
    p.add_argument("--followers", type=int, required=True, help="number of followers N")
    p.add_argument("--d", required=True, help="inter-agent geodesic distance")
    p.add_argument("--ts", required=True, help="communication period")
    p.add_argument("--T", required=True, help="travel time of the head")
    p.add_argument("--side", choices=["left", "right"], default="left")
    p.add_argument("--param", action="append", metavar="NAME=VALUE")
    p.add_argument("--backend", choices=["c", "casadi"], default="c")
    p.add_argument("--step", default="0.01", help="RK4 step in arclength (default 0.01)")
    p.add_argument("--reference", action="store_true", help="integrate with SciPy DOP853 instead of RK4")
    p.add_argument("--out", required=True, help="run folder")


def make_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="geoswarm", description="Curvature-sensing swarms: symbolic geometry to code.")
    sub = ap.add_subparsers(dest="command", required=True)

    g = sub.add_parser("generate", help="derive the geometry of a potential and emit CasADi and C")
    g.add_argument("expr", nargs="?", help="the potential F, e.g. 'sin(x/a) + cos(y/a)'")
    g.add_argument("--coords", help="comma-separated coordinate names, e.g. x,y")
    g.add_argument("--from", dest="from_", metavar="FILE.py:ATTR", help="a SymPy expression, Potential or Metric")
    g.add_argument("--param", action="append", metavar="NAME[=VALUE]", help="runtime parameter, or baked value")
    g.add_argument("--default", action="append", metavar="NAME=VALUE", help="default of a runtime parameter")
    g.add_argument("--domain", action="append", metavar="NAME=LO:HI", help="sampling box of a coordinate")
    g.add_argument("--name", required=True, help="C identifier used as the prefix of every symbol")
    g.add_argument("--out", required=True, help="output folder")
    g.add_argument("--force", action="store_true", help="replace an existing geoswarm output folder")

    b = sub.add_parser("build", help="compile a generated folder for the host or a Cortex-M4")
    b.add_argument("dir")
    b.add_argument("--target", choices=["host", "cortex-m4"], default="host")
    b.add_argument("--precision", choices=["double", "float"], default="double")
    b.add_argument("--run", action="store_true", help="cortex-m4: run the self-test under qemu-system-arm")

    v = sub.add_parser("verify", help="check generated code against independent numeric paths (exit 1 on failure)")
    v.add_argument("dir")
    v.add_argument("--points", type=int, default=1000, help="random sample size (default 1000)")
    v.add_argument("--seed", type=int, default=0)
    v.add_argument("--box", help="sample [-L, L]^n instead of the manifest's domain")
    v.add_argument("--param", action="append", metavar="NAME=VALUE", help="value of a runtime parameter")

    s = sub.add_parser("simulate", help="run the swarm of paper section III on a generated folder")
    _run_flags(s)

    c = sub.add_parser("control", help="online-DMD formation control (paper section IV)")
    _run_flags(c)
    c.add_argument("--k", type=int, default=3, help="snapshots in the first window (default 3)")
    c.add_argument("--data", choices=["original", "approximate"], default="original")
    c.add_argument("--rho", default="1", help="forgetting factor of the odmd predictor (default 1)")
    c.add_argument("--noise", default="0", help="std of absolute Gaussian noise on measured velocities")
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--no-switch", action="store_true", help="odmd predictor: no fallback on ill-conditioned P")

    f = sub.add_parser("figures", help="regenerate the paper's figures as PNG and CSV")
    f.add_argument("--out", required=True)

    be = sub.add_parser("bench", help="benchmarks against the baselines an expert would use")
    be.add_argument("section", nargs="?", default="all", choices=["all", "codegen", "c", "verify", "swarm", "dmd"])

    for p in (g, b, v, s, c, f, be):
        p.add_argument("--json", action="store_true", help="machine-readable output on stdout")
    return ap


COMMANDS = {"generate": cmd_generate, "build": cmd_build, "verify": cmd_verify, "simulate": cmd_simulate,
            "control": cmd_control, "figures": cmd_figures, "bench": cmd_bench}


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``geoswarm`` console script."""
    args = make_parser().parse_args(argv)
    from geoswarm.runtime.build import BuildError
    try:
        result = COMMANDS[args.command](args)
    except (UserError, InputError, ParseError, BuildError) as exc:
        print(f"geoswarm {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"geoswarm {args.command}: interrupted", file=sys.stderr)
        return 130
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        _print_human(args.command, result)
    if result.get("error"):
        print(f"geoswarm {args.command}: error: {result['error']}", file=sys.stderr)
        return 1
    if result.get("pass") is False:
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
