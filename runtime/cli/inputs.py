"""What the flags describe: the Potential or Metric of ``generate``, parameter values, the swarm of a run.

Every value here is untrusted text read by the whitelist parser.
"""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path
from typing import TYPE_CHECKING, Any

from geoswarm.codegen.errors import InputError
from geoswarm.codegen.literal import real_value
from geoswarm.codegen.names import check_name

if TYPE_CHECKING:  # SymPy loads only for generate
    import sympy as sp

    from geoswarm.codegen.manifest import Manifest
    from geoswarm.codegen.potential import Metric, Potential
    from geoswarm.runtime.control import ControlConfig
    from geoswarm.runtime.maps import MapConfig
    from geoswarm.runtime.swarm import SwarmConfig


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
    from geoswarm.codegen.parser import parse_number

    """``--param a`` (runtime) / ``--param a=pi/2`` (baked, read by the whitelist parser)."""
    return {k: None if v is None else parse_number(v) for k, v in _assignments(items, "--param", False).items()}


def param_floats(items: list[str] | None) -> dict[str, float]:
    """``--param a=2`` values for commands that run a folder (every value required)."""
    return {k: real_value(v or "") for k, v in _assignments(items, "--param", True).items()}


def parse_domain(items: list[str] | None) -> dict[str, tuple[float, float]]:
    """``--domain x=lo:hi`` per coordinate (``generate``'s: read exactly, by SymPy)."""
    out = {}
    for name, value in _assignments(items, "--domain", True).items():
        lo, colon, hi = (value or "").partition(":")
        if not colon:
            raise InputError(f"--domain {name}={value}: expected NAME=LO:HI")
        out[name] = (real_value(lo, exact=True), real_value(hi, exact=True))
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
    import sympy as sp

    from geoswarm.codegen.parser import parse_number
    from geoswarm.codegen.potential import Metric, Potential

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


def swarm_config(args: argparse.Namespace, manifest: Manifest) -> SwarmConfig:
    """The SwarmConfig of ``simulate``/``control`` flags (the fields the command declares flags for; head
    components go through the whitelist parser) for the opened folder's ``manifest``, validated, an error
    naming the flag."""
    from geoswarm.runtime.params import for_cli, from_args
    from geoswarm.runtime.swarm import SwarmConfig

    from .parser import CONTROL_SWARM_EXCLUDE

    exclude = CONTROL_SWARM_EXCLUDE if args.command == "control" else ()
    cfg: SwarmConfig = from_args(
        SwarmConfig, args, exclude=exclude, params=manifest.param_values(param_floats(args.param))
    )
    try:
        cfg.validate()
    except InputError as exc:
        raise for_cli(exc, SwarmConfig) from None
    return cfg


def control_config(args: argparse.Namespace) -> ControlConfig:
    """The ControlConfig of ``control`` flags (validated with its SwarmConfig by ``control`` itself)."""
    from geoswarm.runtime.control import ControlConfig
    from geoswarm.runtime.params import from_args

    cc: ControlConfig = from_args(ControlConfig, args)
    return cc


def map_config(args: argparse.Namespace, manifest: Manifest) -> MapConfig:
    """The MapConfig of ``map`` flags for the opened folder's ``manifest``; the folder is checked to be a graph
    surface before the region is read (a region names the folder's coordinates)."""
    from geoswarm.runtime.maps import MapConfig, Region
    from geoswarm.runtime.maps.map import check_folder
    from geoswarm.runtime.params import from_args

    check_folder(manifest)
    cfg: MapConfig = from_args(
        MapConfig,
        args,
        region=Region.parse(args.region, manifest.coords),
        params=manifest.param_values(param_floats(args.param)),
    )
    return cfg


def build_precision(target: str, precision: str | None) -> str:
    """``build``'s C floating type: the one given, else float on a Cortex-M4 (its FPU, the M4F's, is single
    precision: double would run in software) and double on the host."""
    if precision is not None:
        return precision
    return "float" if target == "cortex-m4" else "double"
