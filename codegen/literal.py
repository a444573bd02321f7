"""A finite real number from untrusted text, without loading SymPy for a plain decimal.

``2``, ``-0.25`` and ``1e-3`` are read by ``float`` directly; anything else
(``pi/2``, ``cos(pi/18)``) goes through the whitelist parser, which loads
SymPy. Both give the same double: the parser reads ``0.1`` as the exact
rational 1/10, whose nearest double is ``float("0.1")``.
"""

from __future__ import annotations

import math
import re

from .errors import ParseError

DECIMAL = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$")


def real_value(text: str) -> float:
    """The finite real ``text`` denotes; :class:`ParseError` (one line) when it is none."""
    if isinstance(text, str) and DECIMAL.match(text.strip()):
        value = float(text)
        if not math.isfinite(value):
            raise ParseError(f"'{text}' is not a finite real number")
        return value
    from .parser import parse_float

    return parse_float(text)
