"""A sweep's SPEC.toml (docs/sweep.md): the command, the folder(s), a ``[grid]`` whose lists span
a cartesian product, and ``[fixed]`` values. Everything is checked before any run starts; an error is one
line naming the key. The keys, their types and their bounds are the run configs' declarations
(geoswarm.runtime.params).
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import tomllib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from geoswarm.codegen.errors import GeoswarmError, InputError
from geoswarm.codegen.manifest import Manifest
from geoswarm.runtime.params import declaration, flags, required_keys, spec_keys, spec_value

if TYPE_CHECKING:
    from geoswarm.runtime.control import ControlConfig
    from geoswarm.runtime.swarm import SwarmConfig

TOP = ("command", "folder", "grid", "fixed")
COMMANDS = ("simulate", "control")
MAX_CELLS = 10**6
INT64 = (-(2**63), 2**63 - 1)  # the table's integer columns
# SwarmConfig fields a command's run never reads: the estimators' measurement noise and the jet's R and D do
# nothing in control (whose noise is its own ``noise`` and ``seed``), so a key for it would label rows with a
# value that did nothing.
UNUSED = {"control": ("noise_pos", "noise_height", "noise_seed", "jet_radius", "jet_degree")}


class SpecError(InputError):
    """A spec that cannot run: one line naming the key."""


@dataclass(frozen=True)
class Cell:
    """One run of the sweep: its folder, its parameters, and its key (the hash of both)."""

    index: int
    folder: str
    params: dict[str, Any]
    key: str


def _classes(command: str) -> tuple[type, ...]:
    """The configs a command's cell builds (imported here: a simulate sweep loads no control code)."""
    from geoswarm.runtime.swarm import SwarmConfig

    if command == "simulate":
        return (SwarmConfig,)
    from geoswarm.runtime.control import ControlConfig

    return (SwarmConfig, ControlConfig)


def command_keys(command: str) -> tuple[str, ...]:
    """Every spec key of ``command`` but the folder's runtime parameters: its configs' declared fields."""
    return spec_keys(*_classes(command))


def _finite(key: str, value: Any) -> None:
    """Refuse what the CLI's number parser refuses and the table cannot hold: ``nan``, ``inf`` (TOML has
    both) and integers beyond 64 bits (which would also overflow a float)."""
    items = value if isinstance(value, list) else [value]
    for v in items:
        if isinstance(v, float) and not math.isfinite(v):
            raise SpecError(f"{key}: {v} is not a finite number")
        if isinstance(v, int) and not isinstance(v, bool) and not INT64[0] <= v <= INT64[1]:
            raise SpecError(f"{key}: {v} does not fit in a 64-bit integer")


def _value(key: str, name: str, value: Any, classes: tuple[type, ...]) -> Any:
    """A spec value as the command takes it (numbers and expression strings, a head of four)."""
    _finite(key, value)
    try:
        return spec_value(declaration(name, *classes), key, value)
    except InputError as exc:
        raise SpecError(str(exc)) from None


@dataclass(frozen=True)
class Spec:
    """A parsed spec: ``command``, ``folders``, and the ``(grid, fixed)`` tables as command values."""

    command: str
    folders: tuple[str, ...]
    grid: dict[str, list[Any]]
    fixed: dict[str, Any]

    @classmethod
    def read(cls, path: str | Path) -> Spec:
        """Read and check SPEC.toml (with ``tomllib``); folders are relative to the spec's own directory."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise SpecError(f"no spec {path}") from None
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise SpecError(f"{path} is not valid TOML: {exc}") from None
        return cls.of(data, path.parent)

    @classmethod
    def of(cls, data: dict[str, Any], base: Path = Path(".")) -> Spec:
        unknown = [k for k in data if k not in TOP]
        if unknown:
            raise SpecError(f"{unknown[0]}: unknown key (a spec has {', '.join(TOP)})")
        command = data.get("command")
        if command not in COMMANDS:
            raise SpecError(f"command: must be simulate or control (got {command!r})")
        folders = data.get("folder")
        folders = [folders] if isinstance(folders, str) else folders
        if not isinstance(folders, list) or not folders or not all(isinstance(f, str) for f in folders):
            raise SpecError("folder: a generated folder, or a non-empty list of them")
        resolved = tuple(str((base / f).resolve()) if not Path(f).is_absolute() else f for f in folders)
        grid, fixed = data.get("grid", {}), data.get("fixed", {})
        for name, table in (("grid", grid), ("fixed", fixed)):
            if not isinstance(table, dict):
                raise SpecError(f"{name}: must be a table")
        per_folder = _runtime_params(resolved)
        params = [p for names in per_folder.values() for p in names]
        params = list(dict.fromkeys(params))
        classes = _classes(command)
        keys = command_keys(command) + tuple(params)
        both = [k for k in grid if k in fixed]
        if both:
            raise SpecError(f"grid.{both[0]}: also in [fixed]; give a key in one table")
        for name, table in (("grid", grid), ("fixed", fixed)):
            for k in table:
                _check_key(f"{name}.{k}", k, command, keys, per_folder)
        out_grid: dict[str, list[Any]] = {}
        for k, values in grid.items():
            if not isinstance(values, list) or not values:
                raise SpecError(f"grid.{k}: must be a non-empty list")
            out_grid[k] = [_value(f"grid.{k}", k, v, classes) for v in values]
        out_fixed = {k: _value(f"fixed.{k}", k, v, classes) for k, v in fixed.items()}
        _check_unused(command, out_grid, out_fixed)
        missing = [k for k in required_keys(*classes) if k not in out_grid and k not in out_fixed]
        if missing:
            raise SpecError(f"{missing[0]}: required, in [grid] or [fixed]")
        spec = cls(command, resolved, out_grid, out_fixed)
        count = spec.count()
        if count > MAX_CELLS:
            raise SpecError(f"grid: {count} runs; the limit is {MAX_CELLS}")
        return spec

    def cells(self, keyed: bool = True) -> Iterator[Cell]:
        """Every cell, lazily, in a fixed order (folders, then the grid's keys as written), each checked as the
        command would check it; the first refusal is a :class:`SpecError` naming the key. A sweep walks it
        once to check everything before any run (``keyed=False``: every key is empty), then again to run: no
        list of 10⁵ cells is held."""
        names = list(self.grid)
        index = 0
        for folder in self.folders:
            manifest = Manifest.read(folder)
            digest = manifest.digest  # once per folder: it hashes the whole manifest (1.5 ms)
            # A runtime parameter's value was checked alone when the spec was read and takes part in no check
            # of a combination: cells that differ only in those are checked once (a 10⁶-cell grid over a
            # parameter and d checks as many cells as d has values).
            runtime = set(manifest.runtime_params)
            checked: set[tuple[Any, ...]] = set()
            for combo in itertools.product(*(self.grid[k] for k in names)):
                params = {**self.fixed, **dict(zip(names, combo, strict=True))}
                rest = tuple(repr(v) for k, v in zip(names, combo, strict=True) if k not in runtime)
                if rest not in checked:
                    check_cell(self.command, manifest, params, names)
                    checked.add(rest)
                key = ""
                if keyed:  # the check walk needs no keys: this JSON is most of its cost
                    canon = json.dumps({"command": self.command, "params": params}, sort_keys=True)
                    key = hashlib.sha256((canon + digest).encode()).hexdigest()
                yield Cell(index, folder, params, key)
                index += 1

    def count(self) -> int:
        """The number of cells (folders × the grid's product)."""
        return len(self.folders) * _product_size(self.grid)


def _product_size(grid: dict[str, list[Any]]) -> int:
    size = 1
    for values in grid.values():
        size *= len(values)
    return size


def _runtime_params(folders: tuple[str, ...]) -> dict[str, list[str]]:
    """Each folder's runtime parameters, by folder."""
    out: dict[str, list[str]] = {}
    for f in folders:
        try:
            out[f] = Manifest.read(f).runtime_params
        except GeoswarmError as exc:
            raise SpecError(f"folder: {exc}") from None
    return out


def _check_unused(command: str, grid: dict[str, list[Any]], fixed: dict[str, Any]) -> None:
    """Refuse a value other than its default for a key the command's run never reads (``UNUSED``); the default
    is what the run does anyway, so it may stay (a spec written from a command's flags has it)."""
    from geoswarm.runtime.swarm import SwarmConfig

    defaults = {f.name: f.default for f in dataclasses.fields(SwarmConfig)}
    for key in UNUSED.get(command, ()):
        for table, values in (("grid", grid.get(key, [])), ("fixed", [fixed[key]] if key in fixed else [])):
            if any(v != defaults[key] for v in values):
                raise SpecError(
                    f"{table}.{key}: {command} does not use it (the estimators' measurement noise; "
                    "control's is noise and seed)"
                )


def _check_key(label: str, key: str, command: str, keys: tuple[str, ...], per_folder: dict[str, list[str]]) -> None:
    """Refuse a key that would label rows without doing what it says: one the command does not take (the
    other command's key, or none), a runtime parameter some folders lack (its value would do nothing for
    those), or one that is both a folder's runtime parameter and a run parameter or flag (it would set
    both)."""
    if key not in keys:
        other = next(c for c in COMMANDS if c != command)
        if key in command_keys(other):
            raise SpecError(f"{label}: a {other} key; {command} does not take it")
        raise SpecError(f"{label}: unknown key for {command} (keys: {', '.join(keys)})")
    having = [f for f, names in per_folder.items() if key in names]
    if not having:
        return
    lacking = [f for f in per_folder if f not in having]
    if lacking:
        raise SpecError(
            f"{label}: a runtime parameter of {Path(having[0]).name} but not of {Path(lacking[0]).name}, where it "
            "would do nothing; sweep those folders in separate specs"
        )
    classes = _classes(command)
    run_flags = {
        flag.lstrip("-").replace("-", "_"): (name, flag) for cls in classes for name, flag in flags(cls).items()
    }
    if key in spec_keys(*classes) or key in run_flags:
        name, flag = run_flags.get(key, (key, "--" + key.replace("_", "-")))
        raise SpecError(
            f"{label}: both a runtime parameter of {Path(having[0]).name} and the run parameter {name} ({flag}); "
            "one key cannot set both: rename the folder's parameter"
        )


def configs(command: str, manifest: Manifest, params: dict[str, Any]) -> tuple[SwarmConfig, ControlConfig | None]:
    """The SwarmConfig and, for ``control``, the ControlConfig (else None) of one cell, with the folder's
    parameter values."""
    classes = _classes(command)
    given = {p: params[p] for p in manifest.runtime_params if p in params}
    sim = {k: params[k] for k in spec_keys(classes[0]) if k in params}
    sim["head"] = tuple(sim["head"])
    cfg: SwarmConfig = classes[0](**sim, params=manifest.param_values(given))
    cc: ControlConfig | None = None
    if command == "control":
        cc = classes[1](**{k: params[k] for k in spec_keys(classes[1]) if k in params})
    return cfg, cc


def check_cell(command: str, manifest: Manifest, params: dict[str, Any], grid_keys: list[str]) -> None:
    """Refuse a cell the command would refuse, naming the key (``grid.d`` or ``fixed.d``). A fixed key whose
    value is fine on its own but not with this cell's grid values (``ts`` beyond ``T``) is named with them:
    the grid is what made the cell bad."""
    try:
        cfg, cc = configs(command, manifest, params)
        cfg.validate()
        if cc is not None:
            cc.validate(cfg)
    except InputError as exc:
        name = getattr(exc, "param", None) or ""
        if name in grid_keys:
            raise SpecError(f"grid.{name}: {exc}") from None
        cell = ", ".join(f"{k} = {params[k]}" for k in grid_keys if k not in manifest.runtime_params)
        p = declaration(name, *_classes(command))
        alone = name in params and p is not None and not p.accepts(params[name])
        if alone or not cell:
            raise SpecError(f"fixed.{name}: {exc}" if name in params else str(exc)) from None
        # the grid made the cell bad: it leads, the fixed key it meets follows
        where = f"grid {cell} (with fixed.{name} = {params[name]})" if name in params else f"grid {cell}"
        raise SpecError(f"{where}: {exc}") from None
