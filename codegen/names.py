"""The names of the generated API, with no heavy import: what a C identifier of ours may be, the point
quantities, and the format and ABI versions. The runtime reads folders through this module without loading
SymPy (a command's start-up time is part of its cost)."""

from __future__ import annotations

import re

from .errors import InputError

# Version of the generated-folder format, named in every generated header instead of geoswarm's own
# version, so that a release that changes nothing generated rewrites no golden file.
FORMAT_VERSION = 1
ABI_VERSION = 1

# The point quantities (input x only) in API order: what the fused kernel can concatenate.
POINT_QUANTITIES = (
    "metric",
    "metric_inv",
    "christoffel",
    "riemann",
    "ricci",
    "scalar_curvature",
    "gaussian_curvature",
)

# C99's keywords (ISO/IEC 9899:1999 §6.4.1; a test holds this equal to SymPy's C99CodePrinter.reserved_words,
# which adds the obsolete "entry"), plus what a C identifier of ours must not be either.
C_KEYWORDS = frozenset(
    [
        "auto",
        "break",
        "case",
        "char",
        "const",
        "continue",
        "default",
        "do",
        "double",
        "else",
        "entry",
        "enum",
        "extern",
        "float",
        "for",
        "goto",
        "if",
        "inline",
        "int",
        "long",
        "register",
        "restrict",
        "return",
        "short",
        "signed",
        "sizeof",
        "static",
        "struct",
        "switch",
        "typedef",
        "union",
        "unsigned",
        "void",
        "volatile",
        "while",
        "main",
    ]
)
# A generated NAME.h must not shadow a C99 standard header when the folder is on the include path.
C_HEADERS = frozenset(
    [
        "assert",
        "complex",
        "ctype",
        "errno",
        "fenv",
        "float",
        "inttypes",
        "iso646",
        "limits",
        "locale",
        "math",
        "setjmp",
        "signal",
        "stdarg",
        "stdbool",
        "stddef",
        "stdint",
        "stdio",
        "stdlib",
        "string",
        "tgmath",
        "time",
        "wchar",
        "wctype",
    ]
)
NAME_RE = re.compile(r"^[a-z][a-z0-9_]{0,31}$")


def check_name(name: str) -> str:
    """Return ``name`` if it is a lower-case C identifier ``[a-z][a-z0-9_]{0,31}`` and no C keyword."""
    if not isinstance(name, str) or not NAME_RE.match(name):
        raise InputError(f"name {name!r} is not a C identifier of the form [a-z][a-z0-9_]{{0,31}}")
    if name in C_KEYWORDS:
        raise InputError(f"name {name!r} is a C keyword")
    if name in C_HEADERS:
        raise InputError(f"name {name!r} would make {name}.h shadow the C standard header <{name}.h>")
    return name
