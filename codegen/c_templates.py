"""The text under ``templates/c/``: the one Jinja2 environment, and the static C of ``templates/c/runtime/``.

Every C, Makefile and CMake text geoswarm writes, the generated folder's and
the benchmarks' programs alike, is rendered by :func:`render`. Hand-written C
is not a template: it lives in real ``.c``/``.h`` files under
``templates/c/runtime/`` with the placeholder prefix ``gs_``/``GS_``, compiled
and tested on its own (tests/test_c_runtime.py), and :func:`static_c` renames
the prefix at emit, as CasADi does with its ``runtime/casadi_*.hpp`` files.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Mapping
from importlib import resources
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # Jinja2 loads when a template is first rendered: a run that only loads a library needs none
    import jinja2

__all__ = ["PLACEHOLDER", "environment", "render", "static_c", "template_text"]

PLACEHOLDER = "gs"  # the prefix of the static C: gs_ for names, GS_ for macros
_TOKEN = re.compile(r"\b(?:gs|GS)(?:_\w*)?\b")  # gs, GS, gs_x, GS_X as whole words (gs.h too)
_INCLUDE = re.compile(r'#include "(\w+\.c)"')  # a sibling runtime file, inlined at emit


def template_text(*path: str) -> str:
    """The text of ``templates/c/<path…>`` (package data, so an installed geoswarm reads it too)."""
    return resources.files("geoswarm.templates").joinpath("c", *path).read_text(encoding="utf-8")


@functools.cache
def environment() -> jinja2.Environment:
    """The one Jinja2 environment over ``templates/c/``: strict (an unknown name fails), blocks trimmed,
    no escaping (the output is C, not HTML); a template in a subfolder is named ``bench/x.c.j2``."""
    import jinja2

    loader = jinja2.FunctionLoader(lambda name: template_text(*name.split("/")))
    return jinja2.Environment(
        loader=loader,
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
        autoescape=False,
    )


def render(name: str, **context: Any) -> str:
    """Render the template ``templates/c/<name>`` with ``context``."""
    return environment().get_template(name).render(**context)


def _lines(name: str) -> list[str]:
    """The lines of ``runtime/<name>`` to emit: ``//`` lines (notes on the static file itself) dropped, and
    an ``#include`` of a sibling ``.c`` replaced by that file's lines, so an emitted file stands alone."""
    out: list[str] = []
    for line in template_text("runtime", name).splitlines():
        if line.startswith("//"):
            continue
        inc = _INCLUDE.fullmatch(line)
        out.extend(_lines(inc.group(1)) if inc else [line])
    return out


def static_c(name: str, prefix: str, renames: Mapping[str, str] | None = None) -> str:
    """The static C file ``templates/c/runtime/<name>`` as emitted for the folder ``prefix``.

    Every ``gs``/``gs_…`` word becomes ``prefix``/``prefix_…`` and every
    ``GS``/``GS_…`` word ``PREFIX``/``PREFIX_…``; a word in ``renames`` becomes
    its value instead (a name the emitter decides, or a number such as a
    metric's signature). The text carries no final newline: the template's line
    break after ``{{ … }}`` ends it.
    """
    renames = renames or {}
    macro = prefix.upper()

    def rename(m: re.Match[str]) -> str:
        word = m.group(0)
        if word in renames:
            return renames[word]
        return (prefix if word.startswith(PLACEHOLDER) else macro) + word[len(PLACEHOLDER) :]

    return _TOKEN.sub(rename, "\n".join(_lines(name)))
