"""The one error hierarchy of geoswarm: every error a user can cause is a :class:`GeoswarmError`.

The CLI turns any ``GeoswarmError`` into one line on stderr and exit code 2;
anything else is a bug and shows as a traceback. Library messages name the
library's parameter (``followers must be at least 3``); an error that carries
``param`` lets the CLI name the flag instead (``--followers must be ...``).
"""

from __future__ import annotations


class GeoswarmError(Exception):
    """Base of every error geoswarm raises on purpose; the message is one line."""

    def __init__(self, message: str, *, param: str | None = None) -> None:
        super().__init__(message)
        self.param = param

    def for_cli(self) -> str:
        """The message with the library parameter name replaced by its CLI flag (``d`` → ``--d``)."""
        text = str(self)
        if self.param and names_param(text, self.param):
            return "--" + self.param.replace("_", "-") + text[len(self.param) :]
        return text


def names_param(text: str, name: str) -> bool:
    """Whether ``text`` opens with the word ``name`` (a value that merely starts with it, ``outputs_x`` for
    ``out``, is no parameter name and stays as it is)."""
    rest = text[len(name) : len(name) + 1]
    return text.startswith(name) and not (rest.isalnum() or rest in ("_", "-", ".", "/"))


class InputError(GeoswarmError, ValueError):
    """An input geoswarm refuses: a value, a flag, a file or a folder."""


class ParseError(InputError):
    """An expression text that the whitelist parser rejects; the message names the token and column."""


class ManifestError(InputError):
    """A ``manifest.json`` that is missing, malformed, or inconsistent with its folder."""


class BuildError(GeoswarmError):
    """A compiler or tool failure; the message carries the tool's first error line."""


class SimulationError(GeoswarmError):
    """A run that cannot go on (left the domain, non-finite state); the message names agent and time."""


class NonFiniteError(GeoswarmError, ArithmeticError):
    """A generated function returned a non-finite value; ``row`` is the 0-based row that did."""

    def __init__(self, fn: str, row: int) -> None:
        super().__init__(f"{fn} returned a non-finite value at row {row}")
        self.fn, self.row = fn, row


def check_positive(name: str, value: float) -> float:
    """``value`` if it is a finite number > 0, else an :class:`InputError` naming ``name``."""
    if not (value == value and abs(value) != float("inf") and value > 0):
        raise InputError(f"{name} must be a positive finite number (got {value})", param=name)
    return value
