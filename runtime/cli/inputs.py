"""What the flags describe: the Potential or Metric of ``generate``, parameter values, the swarm of a run.

Every value here is untrusted text read by the whitelist parser.
"""

from __future__ import annotations

import argparse
import importlib.util
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from geoswarm.codegen.errors import InputError
from geoswarm.codegen.literal import real_value
from geoswarm.codegen.names import check_name

T = TypeVar("T")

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


NOT_FINITE = {"nan", "+nan", "-nan", "inf", "+inf", "-inf", "infinity", "+infinity", "-infinity"}


def _value_of(flag: str, name: str, text: str, read: Callable[[str], T]) -> T:
    """``read(text)``, a refusal naming the flag and the assignment (``--param a=nan: ...``): a parameter's
    value must be a finite real number."""
    if text.strip().lower() in NOT_FINITE:
        raise InputError(f"{flag} {name}={text.strip()}: a value must be a finite real number")
    try:
        return read(text)
    except InputError as exc:
        raise InputError(f"{flag} {name}={text.strip()}: {exc}") from None


def parse_params(items: list[str] | None) -> dict[str, sp.Expr | None]:
    """``--param a`` (runtime) / ``--param a=pi/2`` (baked, read by the whitelist parser)."""
    from geoswarm.codegen.parser import parse_number

    given = _assignments(items, "--param", False).items()
    return {k: None if v is None else _value_of("--param", k, v, parse_number) for k, v in given}


def param_floats(items: list[str] | None) -> dict[str, float]:
    """``--param a=2`` values for commands that run a folder (every value required)."""
    return {k: _value_of("--param", k, v or "", real_value) for k, v in _assignments(items, "--param", True).items()}


def parse_coords(text: str | None) -> list[str]:
    """``--coords x,y``: the names, refused naming the flag when one is empty, given twice or no name."""
    if text is None:
        raise InputError("EXPR needs --coords, e.g. --coords x,y")
    if not text.strip():
        raise InputError("--coords is empty: EXPR needs its coordinates, e.g. --coords x,y")
    names = [c.strip() for c in text.split(",")]
    for i, c in enumerate(names):
        if not c:
            raise InputError(f"--coords {text!r}: coordinate {i + 1} of {len(names)} is empty")
        if not c.isidentifier():
            raise InputError(f"--coords {text!r}: {c!r} is not a name")
        if c in names[:i]:
            raise InputError(f"--coords {text!r}: {c} is given twice")
    if len(names) < 2:
        raise InputError(f"--coords {text!r}: at least two coordinates are needed (a surface has x,y)")
    return names


def check_out(out: str | None) -> None:
    """Refuse an ``--out`` that names no folder (empty) or names a file, before the command starts."""
    if out is None:
        return
    if not out.strip():
        raise InputError("--out is empty: give the folder to write, e.g. --out out/run")
    if Path(out).exists() and not Path(out).is_dir():
        raise InputError(f"--out {out} is a file, not a folder; choose another --out")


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
    given = _assignments(args.default, "--default", True).items()
    defaults = {k: _value_of("--default", k, v or "", parse_number) for k, v in given}
    if bool(args.from_) == bool(args.expr):
        raise InputError("give the potential either as EXPR (with --coords) or as --from FILE.py:ATTR")
    check_name(args.name)
    if args.expr:
        coords = parse_coords(args.coords)
        both = next((k for k in params if k in coords), None)
        if both is not None:
            raise InputError(f"--param {both}: {both} is a coordinate (--coords), not a parameter")
        return Potential.parse(args.expr, coords, params, name=args.name, domain=domain, defaults=defaults)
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
        coords = [symbols.get(c, sp.Symbol(c)) for c in parse_coords(args.coords)]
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
