"""A finite real number from untrusted text, without loading SymPy.

``2``, ``-0.25`` and ``1e-3`` are read by ``float`` directly; anything else
(``pi/2``, ``cos(pi/18)``) by the float evaluator over the whitelisted tree
(:mod:`geoswarm.codegen.floats`), or, when ``exact``, by the SymPy parser,
whose value is the nearest double of the exact one (``generate`` reads its
numbers so). The two agree to the last bit or two (docs/cli.md, "Numbers").
"""

from __future__ import annotations

import math
import re

from .errors import ParseError

DECIMAL = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$")


def real_value(text: str, exact: bool = False) -> float:
    """The finite real ``text`` denotes, through SymPy only when ``exact``; :class:`ParseError` (one line)
    when it is none."""
    if isinstance(text, str) and DECIMAL.match(text.strip()):
        value = float(text)
        if not math.isfinite(value):
            raise ParseError(f"'{text}' is not a finite real number")
        return value
    if exact:
        from .parser import parse_float

        return parse_float(text)
    from .floats import evaluate

    return evaluate(text)
