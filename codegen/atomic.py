"""One way to write an output folder: build it in a temporary sibling, then rename it into place.

Every command that writes a folder (``generate``, ``build``, ``simulate``,
``control``, ``figures``) goes through :func:`atomic_output`, so an
interrupted or failed command leaves the previous output as it was and no
half-written folder. The temporary sibling is named ``.OUT.geoswarm-PID-*``:
one left behind by a killed process (SIGKILL gives no chance to clean up) is
removed by the next command that writes ``OUT``, once that PID is gone.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from .errors import InputError


def _is_empty_dir(path: Path) -> bool:
    return path.is_dir() and not any(path.iterdir())


def check_target(out: Path, replaceable: Callable[[Path], bool], what: str, force: bool = True) -> None:
    """Refuse ``out`` before any work starts.

    An existing non-empty ``out`` needs ``force`` and must be ``what``
    (``replaceable(out)``); an empty folder holds nothing to lose. The parent
    must be a writable folder.
    """
    if out.exists() and not _is_empty_dir(out):
        if not force:
            raise InputError(f"{out} already exists; pass --force to replace it (only {what} is replaced)")
        if not (out.is_dir() and replaceable(out)):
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


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def remove_stale_siblings(out: Path) -> list[Path]:
    """Remove ``.OUT.geoswarm-PID-*`` folders whose process no longer exists; returns what was removed."""
    pattern = re.compile(rf"^\.{re.escape(out.name)}\.geoswarm-(\d+)-")
    removed = []
    for sibling in out.parent.glob(f".{out.name}.geoswarm-*"):
        m = pattern.match(sibling.name)
        if m and sibling.is_dir() and not _alive(int(m.group(1))):
            shutil.rmtree(sibling, ignore_errors=True)
            removed.append(sibling)
    return removed


def _sibling(out: Path, kind: str) -> Path:
    return Path(tempfile.mkdtemp(prefix=f".{out.name}.geoswarm-{os.getpid()}-{kind}", dir=out.parent))


@contextmanager
def atomic_output(
    out: str | Path, replaceable: Callable[[Path], bool], what: str, force: bool = True
) -> Iterator[Path]:
    """Yield an empty temporary sibling of ``out``; on success it replaces ``out``, on any exception it is removed.

    ``replaceable(out)`` says whether an existing ``out`` is a folder this kind
    of command wrote (only such a folder is ever replaced, and only with
    ``force``); ``what`` names that kind in errors. The folder gets the mode
    the umask gives a new folder.
    """
    out = Path(out)
    check_target(out, replaceable, what, force)
    remove_stale_siblings(out)
    existed = out.exists()
    tmp = _sibling(out, "new-")
    try:
        tmp.chmod(_umask_mode())
        yield tmp
        _swap_into_place(tmp, out, existed, replaceable, what)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _swap_into_place(tmp: Path, out: Path, existed: bool, replaceable: Callable[[Path], bool], what: str) -> None:
    """Rename ``tmp`` to ``out``; if ``out`` appeared or changed kind meanwhile, the other command wins."""
    if not existed or not out.exists():
        try:
            tmp.rename(out)  # refuses a non-empty ``out`` that another command created meanwhile
        except OSError:
            raise InputError(f"{out} was created by another command while this one ran; not replacing it") from None
        return
    check_target(out, replaceable, what)  # it may have been replaced by something else meanwhile
    old = _sibling(out, "old-")
    old.rmdir()
    out.rename(old)
    tmp.rename(out)
    shutil.rmtree(old, ignore_errors=True)
