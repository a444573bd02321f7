"""The optional dependencies (pyproject's extras): code generation needs none of them; the sweep engine needs
``sweep`` (Dask, Parquet by pyarrow) and a curvature map ``maps`` (trimesh). Every import of theirs goes
through here, so a missing one is one line naming what to install, not a traceback."""

from __future__ import annotations

import importlib
import importlib.util
from typing import Any

from geoswarm.codegen.errors import InputError

# extra -> (what needs it, the top-level modules it installs)
EXTRAS: dict[str, tuple[str, tuple[str, ...]]] = {
    "sweep": ("the sweep engine", ("dask", "distributed", "pyarrow")),
    "maps": ("the curvature map", ("trimesh",)),
}
_EXTRA_OF = {module: extra for extra, (_, modules) in EXTRAS.items() for module in modules}


def missing(extra: str) -> InputError:
    """The one-line error for a missing ``extra``: what needs it and the pip command that installs it."""
    what = EXTRAS[extra][0]
    return InputError(f"{what} needs the '{extra}' extra: pip install 'geoswarm[{extra}]'")


def require(extra: str) -> None:
    """Refuse (:class:`InputError`, one line) unless every module of ``extra`` is installed; imports none
    of them (a command checks before it starts, not half-way through)."""
    for module in EXTRAS[extra][1]:
        if importlib.util.find_spec(module) is None:
            raise missing(extra)


def load(module: str) -> Any:
    """``import module`` (``pyarrow.parquet``, say) of an extra, or the one-line error naming that extra."""
    extra = _EXTRA_OF[module.split(".")[0]]
    try:
        return importlib.import_module(module)
    except ImportError:
        raise missing(extra) from None
