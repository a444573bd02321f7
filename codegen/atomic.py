"""One way to write an output folder: build it in a temporary sibling, then rename it into place.

Every command that writes a folder (``generate``, ``simulate``, ``control``,
``figures``) goes through :func:`atomic_output`, so an interrupted or failed
command leaves the previous output as it was and no half-written folder.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from .errors import InputError


def check_target(out: Path, replaceable: Callable[[Path], bool], what: str) -> None:
    """Refuse ``out`` before any work starts: it exists, is not empty and is not ``what``, or its parent is
    missing or read-only. An empty folder holds nothing to lose, so it may be replaced."""
    if out.exists() and not (out.is_dir() and (not any(out.iterdir()) or replaceable(out))):
        raise InputError(f"{out} exists and is not {what}; not replacing it")
    parent = out.parent
    if not parent.is_dir():
        why = "is not a folder" if parent.exists() else "does not exist"
        raise InputError(f"cannot write {out}: {parent} {why}")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"cannot write {out}: folder {parent} is not writable")


def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o777 & ~mask


@contextmanager
def atomic_output(out: str | Path, replaceable: Callable[[Path], bool], what: str) -> Iterator[Path]:
    """Yield an empty temporary sibling of ``out``; on success it replaces ``out``, on any exception it is removed.

    ``replaceable(out)`` says whether an existing ``out`` is a folder this kind
    of command wrote (only such a folder is ever replaced); ``what`` names that
    kind in the error. The folder gets the mode the umask gives a new folder.
    """
    out = Path(out)
    check_target(out, replaceable, what)
    existed = out.exists()
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        tmp.chmod(_umask_mode())
        yield tmp
        _swap_into_place(tmp, out, existed, replaceable, what)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _swap_into_place(tmp: Path, out: Path, existed: bool, replaceable: Callable[[Path], bool], what: str) -> None:
    """Rename ``tmp`` to ``out``; if ``out`` appeared or changed kind meanwhile, the other command wins."""
    if not existed:
        try:
            tmp.rename(out)  # refuses a non-empty ``out`` that another command created meanwhile
        except OSError:
            raise InputError(f"{out} was created by another command while this one ran; not replacing it") from None
        return
    check_target(out, replaceable, what)  # it may have been replaced by something else meanwhile
    old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old.", dir=out.parent))
    old.rmdir()
    out.rename(old)
    tmp.rename(out)
    shutil.rmtree(old, ignore_errors=True)
