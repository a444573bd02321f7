"""``simulate``'s figure drawn by a forked process that imports matplotlib while the run computes.

matplotlib's import is longer than the paper case's run; a process forked when the run starts spends that
import on the other core, then draws the figure from the arrays it is sent (the same code and bytes as
drawing here: :func:`geoswarm.runtime.plots.formation_figure`). Where a fork is not safe or not possible
(not Linux, other Python threads running, ``GEOSWARM_FIGURE_PROCESS=0``), or the process fails, the
figure is drawn in this process as before.
"""

from __future__ import annotations

import os
import pickle
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # no NumPy for --help: this module loads with the command line
    import numpy as np

OK = b"ok"


def _read_all(fd: int) -> bytes:
    """Everything written to the pipe ``fd`` until its writer closes it."""
    parts = []
    while chunk := os.read(fd, 1 << 20):
        parts.append(chunk)
    return b"".join(parts)


def _serve(arrays_fd: int, done_fd: int) -> None:
    """The drawer's life: import what the figure needs, wait for the arrays (none: the run failed), draw."""
    from matplotlib.backends import backend_agg  # noqa: F401  (savefig's canvas: imported before it is needed)

    from geoswarm.runtime import plots

    plots.print_figure(1.0)  # the rest of matplotlib's Figure machinery
    data = _read_all(arrays_fd)
    if data:
        x, K, path, title = pickle.loads(data)
        plots.formation_figure({"x": x, "K": K}, Path(path), title)
        os.write(done_fd, OK)


class Drawer:
    """A forked drawer process, sent one figure's arrays by :meth:`draw`; :meth:`close` lets it go."""

    def __init__(self) -> None:
        arrays_r, self._arrays_w = os.pipe()
        self._done_r, done_w = os.pipe()
        self._pid: int | None = os.fork()
        if self._pid == 0:  # the drawer: never returns into the caller's code (no atexit, no buffers flushed)
            os.close(self._arrays_w)
            os.close(self._done_r)
            code = 1
            try:
                _serve(arrays_r, done_w)
                code = 0
            finally:
                os._exit(code)
        os.close(arrays_r)
        os.close(done_w)

    def draw(self, arrays: dict[str, np.ndarray], path: Path, title: str) -> bool:
        """Send the drawer the figure's arrays and wait until it has written ``path``; False when it could
        not (the caller then draws it)."""
        import numpy as np

        if self._arrays_w < 0:
            return False
        payload = pickle.dumps((np.asarray(arrays["x"]), np.asarray(arrays["K"]), str(path), title), protocol=5)
        try:
            with os.fdopen(self._arrays_w, "wb") as f:
                self._arrays_w = -1
                f.write(payload)
            done = _read_all(self._done_r) == OK
        except OSError:
            done = False
        return self._reap() == 0 and done and path.is_file()

    def _reap(self) -> int | None:
        """The drawer's exit code once it has ended (waited for), None when it already was."""
        if self._pid is None:
            return None
        _, status = os.waitpid(self._pid, 0)
        self._pid = None
        return os.waitstatus_to_exitcode(status)

    def close(self) -> None:
        """End a drawer that was sent no figure (the run failed or drew none: it need not finish its import)
        and close the pipes."""
        if self._pid is not None and self._arrays_w >= 0:
            os.kill(self._pid, signal.SIGKILL)
        for fd in (self._arrays_w, self._done_r):
            if fd >= 0:
                os.close(fd)
        self._arrays_w = self._done_r = -1
        self._reap()


def forking_is_safe() -> bool:
    """Whether a drawer may be forked here: on Linux (macOS's system libraries are not fork-safe, and
    Windows has no fork), with no other Python thread running (a lock one holds would stay held in the
    child), and ``GEOSWARM_FIGURE_PROCESS`` not ``0``."""
    wanted = os.environ.get("GEOSWARM_FIGURE_PROCESS", "1") != "0"
    return wanted and sys.platform.startswith("linux") and threading.active_count() == 1


@contextmanager
def figure_drawer(enabled: bool) -> Iterator[None]:
    """Within the block, ``simulate``'s formation figure is drawn by a drawer process forked now, when
    ``enabled`` and :func:`forking_is_safe`; otherwise the block runs as it would without this."""
    if not (enabled and forking_is_safe()):
        yield
        return
    from geoswarm.runtime.plots import formation_drawn_by

    drawer = Drawer()
    try:
        with formation_drawn_by(drawer.draw):
            yield
    finally:
        drawer.close()
