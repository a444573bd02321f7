"""A sweep's SPEC.toml (docs/sweep.md): the command, the folder(s), a ``[grid]`` whose lists span
a cartesian product, and ``[fixed]`` values. Everything is checked before any run starts; an error is one
line naming the key. The keys, their types and their bounds are the run configs' declarations
(geoswarm.runtime.params).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import tomllib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from geoswarm.codegen.errors import GeoswarmError, InputError
from geoswarm.codegen.manifest import Manifest
from geoswarm.runtime.params import declaration, required_keys, spec_keys, spec_value

if TYPE_CHECKING:
    from geoswarm.runtime.control import ControlConfig
    from geoswarm.runtime.swarm import SwarmConfig

TOP = ("command", "folder", "grid", "fixed")
COMMANDS = ("simulate", "control")
MAX_CELLS = 10**6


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


def _value(key: str, name: str, value: Any, classes: tuple[type, ...]) -> Any:
    """A spec value as the command takes it (numbers and expression strings, a head of four)."""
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
        params = _runtime_params(resolved)
        classes = _classes(command)
        keys = spec_keys(*classes) + tuple(params)
        both = [k for k in grid if k in fixed]
        if both:
            raise SpecError(f"grid.{both[0]}: also in [fixed]; give a key in one table")
        out_grid: dict[str, list[Any]] = {}
        for k, values in grid.items():
            if k not in keys:
                raise SpecError(f"grid.{k}: unknown key for {command} (keys: {', '.join(keys)})")
            if not isinstance(values, list) or not values:
                raise SpecError(f"grid.{k}: must be a non-empty list")
            out_grid[k] = [_value(f"grid.{k}", k, v, classes) for v in values]
        out_fixed = {}
        for k, v in fixed.items():
            if k not in keys:
                raise SpecError(f"fixed.{k}: unknown key for {command} (keys: {', '.join(keys)})")
            out_fixed[k] = _value(f"fixed.{k}", k, v, classes)
        missing = [k for k in required_keys(*classes) if k not in out_grid and k not in out_fixed]
        if missing:
            raise SpecError(f"{missing[0]}: required, in [grid] or [fixed]")
        spec = cls(command, resolved, out_grid, out_fixed)
        count = spec.count()
        if count > MAX_CELLS:
            raise SpecError(f"grid: {count} runs; the limit is {MAX_CELLS}")
        return spec

    def cells(self) -> Iterator[Cell]:
        """Every cell, lazily, in a fixed order (folders, then the grid's keys as written), each checked as the
        command would check it; the first refusal is a :class:`SpecError` naming the key. A sweep walks it
        once to check everything before any run, then again to run: no list of 10⁵ cells is held."""
        names = list(self.grid)
        index = 0
        for folder in self.folders:
            manifest = Manifest.read(folder)
            for combo in itertools.product(*(self.grid[k] for k in names)):
                params = {**self.fixed, **dict(zip(names, combo, strict=True))}
                check_cell(self.command, manifest, params, names)
                canon = json.dumps({"command": self.command, "params": params}, sort_keys=True)
                key = hashlib.sha256((canon + manifest.digest).encode()).hexdigest()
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


def _runtime_params(folders: tuple[str, ...]) -> list[str]:
    params: list[str] = []
    for f in folders:
        try:
            manifest = Manifest.read(f)
        except GeoswarmError as exc:
            raise SpecError(f"folder: {exc}") from None
        params += [p for p in manifest.runtime_params if p not in params]
    return params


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
    """Refuse a cell the command would refuse, naming the key (``grid.d`` or ``fixed.d``)."""
    try:
        cfg, cc = configs(command, manifest, params)
        cfg.validate()
        if cc is not None:
            cc.validate(cfg)
    except InputError as exc:
        name = getattr(exc, "param", None) or ""
        table = "grid" if name in grid_keys else "fixed"
        raise SpecError(f"{table}.{name}: {exc}" if name else str(exc)) from None
