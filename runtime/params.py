"""Run parameters declared once (docs/cli.md, docs/sweep.md).

Each field of a run's config (SwarmConfig, ControlConfig, MapConfig) carries a :class:`Param` in its
``dataclasses.field`` metadata: its flag, its help text with units, its kind and its bounds. The argparse
flags (:func:`add_arguments`), the config a namespace describes (:func:`from_args`), the sweep keys
(:func:`spec_keys`, :func:`spec_value`) and the bounds checks (:func:`validate`) are all derived from it, so a
parameter is written in one place. Checks across fields (``ts ≤ T``, the cost limits) stay explicit code in
each config's ``validate``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Callable, Iterator
from dataclasses import MISSING, dataclass
from typing import Any

from geoswarm.codegen.errors import GeoswarmError, InputError, names_param
from geoswarm.codegen.literal import real_value

KEY = "geoswarm"  # the metadata key of a field's Param
KINDS = ("float", "int", "str", "bool", "vector", "assign", "text")
_WORDS = {2: "two", 3: "three", 4: "four", 5: "five", 6: "six"}


@dataclass(frozen=True)
class Param:
    """How one config field is given and checked.

    ``kind``: ``float`` (a finite real), ``int``, ``str`` (one of ``choices``), ``bool``, ``vector`` (finite
    reals named by ``components``; the flag is their comma list), ``assign`` (``--param NAME=VALUE`` items,
    turned into values by the command with the folder's manifest) or ``text`` (parsed by the command, e.g. a
    region). ``flag`` is None for a field no flag sets. ``label`` names the parameter in messages and in
    ``InputError.param`` (default: the field name). ``rule`` replaces the derived words after "must be";
    ``why`` follows the value. ``cli_choices=False`` leaves a choice to :func:`validate` (one message for
    the CLI and the library). ``negate``: a bool whose flag turns it off (``--no-switch``). ``optional``:
    None is allowed (and means what the help says). ``spec``: a sweep key.
    """

    kind: str
    help: str
    flag: str | None = None
    label: str = ""
    minimum: float | None = None
    maximum: float | None = None
    positive: bool = False
    choices: tuple[str, ...] = ()
    cli_choices: bool = True
    components: tuple[str, ...] = ()
    rule: str = ""
    why: str = ""
    negate: bool = False
    optional: bool = False
    spec: bool = True
    metavar: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"Param kind must be one of {', '.join(KINDS)} (got {self.kind!r})")

    @property
    def dest(self) -> str:
        """The argparse attribute of the flag (``--noise-pos`` → ``noise_pos``)."""
        return (self.flag or "").lstrip("-").replace("-", "_")

    def must(self) -> str:
        """The words after "must be" in a refusal: declared, or derived from the kind and the bounds."""
        if self.rule:
            return self.rule
        if self.kind == "str":
            return " or ".join(self.choices) if len(self.choices) == 2 else "one of " + ", ".join(self.choices)
        if self.kind == "bool":
            return "true or false"
        if self.kind == "vector":
            n = len(self.components)
            return f"{_WORDS.get(n, str(n))} finite numbers {','.join(self.components)}"
        if self.kind == "assign":
            return "finite numbers"
        lo, hi = self.minimum, self.maximum
        if self.kind == "int":
            if lo is not None and hi is not None:
                return f"between {lo:g} and {hi:g}"
            return f"at least {lo:g}" if lo is not None else "an integer"
        if self.positive:
            return f"in (0, {hi:g}]" if hi is not None else "a positive finite number"
        if lo is not None:
            return f"a finite number >= {lo:g}" if hi is None else f"in [{lo:g}, {hi:g}]"
        return "a finite number"

    def accepts(self, value: Any) -> bool:
        """Whether ``value`` is within the declaration (a None only when ``optional``)."""
        if self.kind == "assign" and isinstance(value, (list, tuple)):  # the Python API: the values themselves
            return all(_real(v) and math.isfinite(v) for v in value)
        if self.kind in ("assign", "text"):  # the command parses these (and refuses what it cannot read)
            return True
        if value is None:
            return self.optional
        if self.kind == "str":
            return value in self.choices
        if self.kind == "bool":
            return isinstance(value, bool)
        if self.kind == "vector":
            return (
                isinstance(value, (tuple, list))
                and len(value) == len(self.components)
                and all(_real(v) and math.isfinite(v) for v in value)
            )
        if not (_real(value) and math.isfinite(value)) or (self.kind == "int" and not isinstance(value, int)):
            return False
        return not (
            (self.positive and value <= 0)
            or (self.minimum is not None and value < self.minimum)
            or (self.maximum is not None and value > self.maximum)
        )

    def refusal(self, label: str, value: Any) -> InputError:
        """The one-line error for a value :meth:`accepts` refuses, naming ``label``."""
        got = "" if self.kind == "vector" else f" (got {value!r})" if self.kind == "str" else f" (got {value})"
        if self.kind == "int" and _real(value) and not isinstance(value, int):
            return InputError(f"{label} must be an integer{got}", param=label)
        return InputError(f"{label} must be {self.must()}{got}{self.why}", param=label)

    def help_text(self, default: Any) -> str:
        """The ``--help`` line: the declared text (units and bounds) and the default, when there is one."""
        text = self.help
        if default is not MISSING and default is not None and not isinstance(default, (bool, list)):
            text = f"{text[:-1]}; default {default})" if text.endswith(")") else f"{text} (default {default})"
        return text.replace("%", "%%")


def _real(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def param(default: Any = MISSING, *, factory: Callable[[], Any] | None = None, **declaration: Any) -> Any:
    """A ``dataclasses.field`` carrying a :class:`Param` (``declaration`` is its keywords); no ``default``
    (and no ``factory``) makes the parameter required."""
    meta = {KEY: Param(**declaration)}
    if factory is not None:
        return dataclasses.field(default_factory=factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def same(cls: type, name: str, default: Any = MISSING, **changes: Any) -> Any:
    """A field declared like ``cls.name`` (its flag, kind and bounds), with ``changes`` (a help text, say) and
    ``cls.name``'s default unless ``default`` is given: one declaration for a parameter two configs share."""
    f = next(f for f in dataclasses.fields(cls) if f.name == name)
    meta = {KEY: dataclasses.replace(f.metadata[KEY], **changes)}
    if default is MISSING and f.default_factory is not MISSING:
        return dataclasses.field(default_factory=f.default_factory, metadata=meta)
    return dataclasses.field(default=f.default if default is MISSING else default, metadata=meta)


def declared(cls: type) -> Iterator[tuple[dataclasses.Field[Any], Param]]:
    """Every declared field of the config class ``cls`` with its Param, in field order."""
    for f in dataclasses.fields(cls):
        if KEY in f.metadata:
            yield f, f.metadata[KEY]


def field_names(cls: type) -> tuple[str, ...]:
    """The names of every field of ``cls`` (what a task passes on to rebuild it)."""
    return tuple(f.name for f in dataclasses.fields(cls))


def required(f: dataclasses.Field[Any]) -> bool:
    """Whether the field has no default (its flag is required, and so is its sweep key)."""
    return f.default is MISSING and f.default_factory is MISSING


def validate(obj: Any) -> None:
    """Refuse the first field of ``obj`` outside its declaration, with an InputError naming its label (the CLI
    turns the label into the flag, a sweep into ``grid.KEY``)."""
    for f, p in declared(type(obj)):
        value = getattr(obj, f.name)
        if not p.accepts(value):
            raise p.refusal(p.label or f.name, value)


def flags(cls: type, exclude: tuple[str, ...] = ()) -> dict[str, str]:
    """The flag of each field of ``cls`` that has one (field name → ``--flag``), ``exclude`` left out."""
    return {f.name: p.flag for f, p in declared(cls) if p.flag and f.name not in exclude}


NON_FINITE = ("nan", "inf", "infinity", "oo")  # spellings of a non-finite value: refused by name, not as names


def number(text: str) -> float:
    """argparse ``type=``: a finite real number read by the whitelist parser (``pi/2``, ``1e-3``)."""
    if text.strip().lstrip("+-").lower() in NON_FINITE:
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite real number")
    try:
        return real_value(text)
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


def _argument(f: dataclasses.Field[Any], p: Param) -> dict[str, Any]:
    """argparse keywords of one flag: an int's minimum is the flag's type, other bounds are validate's."""
    kw: dict[str, Any] = {"help": p.help_text(f.default)}
    if p.kind == "bool":
        return {**kw, "action": "store_true"}
    if p.kind == "assign":
        return {**kw, "action": "append", "metavar": p.metavar or "NAME=VALUE"}
    if required(f):
        kw["required"] = True
    else:
        kw["default"] = f.default
    if p.kind == "float":
        kw["type"] = number
    elif p.kind == "int":
        kw["type"] = count(int(p.minimum or 0))
    elif p.kind == "str" and p.cli_choices:
        kw["choices"] = list(p.choices)
    if p.kind == "vector":
        kw["metavar"] = ",".join(p.components)
    if p.metavar:
        kw["metavar"] = p.metavar
    return kw


def add_arguments(parser: argparse.ArgumentParser, cls: type, exclude: tuple[str, ...] = ()) -> None:
    """Add a flag for every field of ``cls`` that declares one (``exclude`` left out), in field order."""
    for f, p in declared(cls):
        if p.flag and f.name not in exclude:
            parser.add_argument(p.flag, **_argument(f, p))


def from_args(cls: type, args: argparse.Namespace, exclude: tuple[str, ...] = (), **given: Any) -> Any:
    """The ``cls`` the flags in ``args`` describe (as :func:`add_arguments` added them, ``exclude`` left out);
    ``given`` sets the fields a command builds itself (``assign`` and ``text`` kinds). Not validated."""
    values = dict(given)
    for f, p in declared(cls):
        if not p.flag or f.name in exclude or f.name in given:
            continue
        if p.kind in ("assign", "text"):
            raise TypeError(f"{cls.__name__}.{f.name}: the command gives it")
        value = getattr(args, p.dest)
        if p.kind == "bool" and p.negate:
            value = not value
        elif p.kind == "vector":
            value = _vector(p.label or f.name, value)
        values[f.name] = value
    return cls(**values)


def _vector(label: str, text: str) -> tuple[float, ...]:
    try:
        return tuple(real_value(v) for v in text.split(","))
    except GeoswarmError as exc:
        raise InputError(f"{label} {text!r}: {exc}", param=label) from None


def for_cli(exc: InputError, *classes: type) -> InputError:
    """``exc`` naming the flag where a label of ``classes`` is set by a flag of another name (simulate's
    ``noise_seed`` is ``--seed``); else ``exc`` itself (its ``for_cli`` names ``--label``)."""
    for cls in classes:
        for f, p in declared(cls):
            label = p.label or f.name
            if p.flag and exc.param == label and p.flag != "--" + label.replace("_", "-"):
                text = str(exc)
                return InputError(p.flag + text[len(label) :] if names_param(text, label) else text)
    return exc


def spec_keys(*classes: type) -> tuple[str, ...]:
    """The sweep keys of the configs ``classes`` (their declared spec fields, in order)."""
    return tuple(f.name for cls in classes for f, p in declared(cls) if p.spec)


def required_keys(*classes: type) -> tuple[str, ...]:
    """The sweep keys a spec must give (the fields without a default)."""
    return tuple(f.name for cls in classes for f, p in declared(cls) if p.spec and required(f))


def declaration(name: str, *classes: type) -> Param | None:
    """The Param of the field ``name`` of the first of ``classes`` that has it."""
    for cls in classes:
        for f, p in declared(cls):
            if f.name == name:
                return p
    return None


def spec_number(key: str, value: Any) -> float:
    """A TOML number, or an expression string read by the whitelist parser; ``key`` names it in an error."""
    if _real(value):
        return float(value)
    if isinstance(value, str):
        try:
            return real_value(value)
        except GeoswarmError as exc:
            raise InputError(f"{key}: {exc}") from None
    raise InputError(f"{key}: expected a number, got {value!r}")


def spec_value(p: Param | None, key: str, value: Any) -> Any:
    """A TOML value as the config takes it (``p`` None: a folder's runtime parameter, a number); the bounds
    are checked later, by the config's ``validate``."""
    kind = p.kind if p is not None else "float"
    if p is not None and kind == "vector":
        n = len(p.components)
        if not isinstance(value, list) or len(value) != n:
            raise InputError(
                f"{key}: a {p.label or key.rpartition('.')[2]} is a list of {_WORDS.get(n, str(n))} numbers "
                + ", ".join(p.components)
            )
        return [spec_number(key, v) for v in value]
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(f"{key}: expected an integer, got {value!r}")
        return value
    if kind == "str":
        if not isinstance(value, str):
            raise InputError(f"{key}: expected a string, got {value!r}")
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise InputError(f"{key}: expected true or false, got {value!r}")
        return value
    return spec_number(key, value)
