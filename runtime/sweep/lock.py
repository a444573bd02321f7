"""One writer per sweep folder (docs/sweep.md): an OS lock (``fcntl.flock``) on ``DIR/.sweep.lock``, with the
holder's PID, host and start time written in it for the refusal a second sweep gets.

The kernel releases the lock when its holder exits, also when it is killed, so a crashed sweep never leaves a
stale lock behind; the file itself stays (unlinking a lock file others may have opened would let two
processes hold "the" lock on two inodes).
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path

from geoswarm.codegen.errors import InputError

LOCK = ".sweep.lock"
READ_SECONDS = 1.0  # how long a refused sweep waits for the holder to have written its name


def _holder(fd: int) -> str:
    """The holder's line from the lock file (it writes it just after it takes the lock)."""
    deadline = time.monotonic() + READ_SECONDS
    while True:
        text = os.pread(fd, 4096, 0).decode("utf-8", "replace")
        try:
            info = json.loads(text)
            return f"pid {info['pid']} on {info['host']}, since {info['since']}"
        except (ValueError, KeyError, TypeError):
            if time.monotonic() > deadline:
                return "another process"
            time.sleep(0.02)


@contextmanager
def hold(out: Path, cleanup: bool = False, marker: str = "sweep.json") -> Iterator[None]:
    """Hold the sweep folder ``out`` (it exists) for this process, or refuse in one line naming the holder.
    ``cleanup``: ``out`` was made for this sweep; when the block fails before ``sweep.json`` was written, the
    lock file and the folder go again (nothing else was written), so a refusal leaves no half-made folder."""
    # ``marker`` is the sweep's record (table.MARKER), passed in: this module sits below the table's.
    path = out / LOCK
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except FileNotFoundError:  # a sweep that made the folder was refused and removed it meanwhile
            raise InputError(f"out {out} was removed while this sweep started; run it again", param="out") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            raise InputError(
                f"out {out} is in use by another sweep ({holder}); wait for it to finish, or choose a new --out",
                param="out",
            ) from None
        try:
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)  # the file was replaced between open and lock: lock the one on disk now
    since = datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    os.ftruncate(fd, 0)
    os.pwrite(fd, json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "since": since}).encode(), 0)
    try:
        yield
    except BaseException:
        if cleanup and not (out / marker).exists():
            _remove_made(out, path)
        raise
    finally:
        os.ftruncate(fd, 0)
        os.close(fd)


def _remove_made(out: Path, lock: Path) -> None:
    """Remove the lock file and ``out`` (still held, so no one else is inside), only if nothing else is there."""
    if any(p != lock for p in out.iterdir()):
        return
    lock.unlink()
    out.rmdir()
