"""A sweep's SPEC.toml (docs/sweep.md): the command, the folder(s), a ``[grid]`` whose lists span
a cartesian product, and ``[fixed]`` values. Everything is checked before any run starts; an error is one
line naming the key.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import tomllib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from geoswarm.codegen.errors import GeoswarmError, InputError
from geoswarm.codegen.literal import real_value
from geoswarm.codegen.manifest import Manifest

TOP = ("command", "folder", "grid", "fixed")
# Every flag of the command, as spec keys (a folder's runtime parameters are keys too).
SIMULATE_KEYS = ("head", "followers", "d", "ts", "T", "side", "step", "reference", "noise_pos", "noise_seed")
CONTROL_KEYS = (*SIMULATE_KEYS, "k", "data", "rho", "noise", "seed", "switch", "noise_window")
REQUIRED = ("head", "followers", "d", "ts", "T")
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


def _number(key: str, value: Any) -> float:
    if isinstance(value, bool):
        raise SpecError(f"{key}: expected a number, got {value!r}")
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str):
        try:
            return real_value(value)
        except GeoswarmError as exc:
            raise SpecError(f"{key}: {exc}") from None
    raise SpecError(f"{key}: expected a number, got {value!r}")


def _value(key: str, name: str, value: Any) -> Any:
    """A spec value as the command takes it (numbers and expression strings, a head of four)."""
    if name == "head":
        if not isinstance(value, list) or len(value) != 4:
            raise SpecError(f"{key}: a head is a list of four numbers x0, y0, vx, vy")
        return [_number(key, v) for v in value]
    if name in ("followers", "k", "seed", "noise_seed"):
        if isinstance(value, bool) or not isinstance(value, int):
            raise SpecError(f"{key}: expected an integer, got {value!r}")
        return value
    if name in ("side", "data", "noise_window"):
        if not isinstance(value, str):
            raise SpecError(f"{key}: expected a string, got {value!r}")
        return value
    if name in ("reference", "switch"):
        if not isinstance(value, bool):
            raise SpecError(f"{key}: expected true or false, got {value!r}")
        return value
    return _number(key, value)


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
        if command not in ("simulate", "control"):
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
        keys = (SIMULATE_KEYS if command == "simulate" else CONTROL_KEYS) + tuple(params)
        both = [k for k in grid if k in fixed]
        if both:
            raise SpecError(f"grid.{both[0]}: also in [fixed]; give a key in one table")
        out_grid: dict[str, list[Any]] = {}
        for k, values in grid.items():
            if k not in keys:
                raise SpecError(f"grid.{k}: unknown key for {command} (keys: {', '.join(keys)})")
            if not isinstance(values, list) or not values:
                raise SpecError(f"grid.{k}: must be a non-empty list")
            out_grid[k] = [_value(f"grid.{k}", k, v) for v in values]
        out_fixed = {}
        for k, v in fixed.items():
            if k not in keys:
                raise SpecError(f"fixed.{k}: unknown key for {command} (keys: {', '.join(keys)})")
            out_fixed[k] = _value(f"fixed.{k}", k, v)
        missing = [k for k in REQUIRED if k not in out_grid and k not in out_fixed]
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


def configs(command: str, manifest: Manifest, params: dict[str, Any]) -> tuple[Any, Any]:
    """The SwarmConfig (and ControlConfig) of one cell, with the folder's parameter values."""
    from geoswarm.runtime.control import ControlConfig
    from geoswarm.runtime.swarm import SwarmConfig

    given = {p: params[p] for p in manifest.runtime_params if p in params}
    sim = {k: params[k] for k in SIMULATE_KEYS if k in params}
    sim["head"] = tuple(sim["head"])
    cfg = SwarmConfig(**sim, params=manifest.param_values(given))
    cc = None
    if command == "control":
        ctl = {k: params[k] for k in CONTROL_KEYS if k in params and k not in SIMULATE_KEYS}
        cc = ControlConfig(**ctl)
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
