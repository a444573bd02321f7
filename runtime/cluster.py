"""``geoswarm cluster start|stop|status``: a LocalCluster of worker processes on 127.0.0.1 kept running in a
background process between commands, found by them through a scheduler file (docs/sweep.md, "Workers: when
they pay"). ``--scheduler auto`` runs a command on it; a file whose scheduler is gone is stale: it is
ignored with one note on stderr, and replaced by the next ``start``.

The file is JSON, ``{"address", "pid", "workers", "started"}``, at ``--scheduler-file`` or
``$GEOSWARM_SCHEDULER_FILE``, else ``$XDG_CACHE_HOME/geoswarm/scheduler.json`` (``~/.cache/...``): per
user, like the build cache its workers share.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from geoswarm.codegen.errors import InputError
from geoswarm.runtime import extras

AUTO = "auto"  # the --scheduler value that means: the running cluster of the scheduler file
FILE_ENV = "GEOSWARM_SCHEDULER_FILE"
HOST = "127.0.0.1"
START_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 20.0
PROBE_S = 2.0
# The workers' profiler off, and the scheduler's developer logs short (the engine's settings, docs/sweep.md).
CLUSTER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.low-level-log-length": 10,
    "distributed.diagnostics.computations.max-history": 10,
}


_noted: set[str] = set()


@dataclass(frozen=True)
class ClusterState:
    """What ``geoswarm cluster`` reports: ``status`` running, stopped, stale or none, the scheduler's
    address, its worker count, the background process's pid and the scheduler file."""

    status: str
    scheduler_file: str
    address: str | None = None
    workers: int | None = None
    pid: int | None = None

    def to_json(self) -> dict[str, Any]:
        """The ``cluster --json`` record (docs/cli.md)."""
        return {
            "status": self.status,
            "address": self.address,
            "workers": self.workers,
            "pid": self.pid,
            "scheduler_file": self.scheduler_file,
        }


def scheduler_file(path: str | Path | None = None) -> Path:
    """The scheduler file: ``path``, else ``$GEOSWARM_SCHEDULER_FILE``, else the user's cache directory's."""
    if path:
        return Path(path)
    if os.environ.get(FILE_ENV):
        return Path(os.environ[FILE_ENV])
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(cache) / "geoswarm" / "scheduler.json"


def _read(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    ok = isinstance(data, dict) and isinstance(data.get("address"), str) and isinstance(data.get("pid"), int)
    return data if ok else None


def _answers(address: str) -> bool:
    """Whether a scheduler listens at ``tcp://127.0.0.1:PORT`` (it speaks first on a new connection)."""
    host, _, port = address.removeprefix("tcp://").rpartition(":")
    try:
        with socket.create_connection((host, int(port)), timeout=PROBE_S) as sock:
            sock.settimeout(PROBE_S)
            return bool(sock.recv(1))
    except (OSError, ValueError):
        return False


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def status(path: str | Path | None = None) -> ClusterState:
    """The cluster of the scheduler file: running (its process lives and its scheduler answers), stale (the
    file is there, the cluster is not) or none (no readable file)."""
    file = scheduler_file(path)
    data = _read(file)
    if data is None:
        return ClusterState("none", str(file))
    live = _alive(data["pid"]) and _answers(data["address"])
    return ClusterState("running" if live else "stale", str(file), data["address"], data.get("workers"), data["pid"])


def running_address(path: str | Path | None = None) -> str | None:
    """The address of the running cluster, for ``--scheduler auto``; None (with one note on stderr) when there
    is no scheduler file or its cluster is gone: the command then runs on local workers."""
    state = status(path)
    if state.status == "running":
        return state.address
    if state.scheduler_file in _noted:  # once per process (figures runs the engine four times)
        return None
    _noted.add(state.scheduler_file)
    why = "no cluster is running" if state.status == "none" else f"the cluster in it (pid {state.pid}) is gone"
    print(f"geoswarm: --scheduler auto: {state.scheduler_file}: {why}; running on local workers", file=sys.stderr)
    return None


def start(workers: int, path: str | Path | None = None) -> ClusterState:
    """Start a LocalCluster of ``workers`` processes on 127.0.0.1 in a background process and wait until its
    scheduler answers; a running one is refused in one line, a stale file replaced."""
    file = scheduler_file(path)
    state = status(file)
    if state.status == "running":
        raise InputError(
            f"a cluster is running already at {state.address} (pid {state.pid}, {file}); geoswarm cluster stop ends it",
            param="scheduler_file",
        )
    file.parent.mkdir(parents=True, exist_ok=True)
    file.unlink(missing_ok=True)
    log = file.with_suffix(".log")
    cmd = [sys.executable, "-m", "geoswarm.runtime.cluster", str(workers), str(file)]
    env = {
        **os.environ,
        "DASK_DISTRIBUTED__LOGGING__DISTRIBUTED": os.environ.get("DASK_DISTRIBUTED__LOGGING__DISTRIBUTED", "critical"),
    }
    with open(log, "wb") as err:
        proc = subprocess.Popen(
            cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=err, start_new_session=True, env=env
        )
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            last = (log.read_text(errors="replace").strip().splitlines() or ["no output"])[-1]
            raise InputError(f"the cluster did not start (exit {proc.returncode}: {last})", param="workers")
        state = status(file)
        if state.status == "running" and state.pid == proc.pid:
            return state
        time.sleep(0.1)
    proc.terminate()
    raise InputError(f"the cluster did not answer within {START_TIMEOUT_S:g} s", param="workers")


def stop(path: str | Path | None = None) -> ClusterState:
    """Stop the cluster of the scheduler file (SIGTERM to its background process, which closes it) and remove
    the file; a stale file is removed, no file is no error (status none)."""
    file = scheduler_file(path)
    state = status(file)
    if state.status == "running" and state.pid is not None:
        os.kill(state.pid, signal.SIGTERM)
        deadline = time.monotonic() + STOP_TIMEOUT_S
        while _alive(state.pid) and time.monotonic() < deadline:
            time.sleep(0.1)
    if state.status != "none":
        file.unlink(missing_ok=True)
        file.with_suffix(".log").unlink(missing_ok=True)
    return ClusterState(
        "stopped" if state.status == "running" else state.status, str(file), state.address, state.workers, state.pid
    )


def serve(workers: int, file: Path) -> None:
    """The background process: a LocalCluster of ``workers`` processes on 127.0.0.1, its address written to
    ``file`` (atomically) once it is up, closed on SIGTERM."""
    dask = extras.load("dask")
    dist: Any = extras.load("distributed")  # untyped: called through Any
    stopping: list[int] = []
    signal.signal(signal.SIGTERM, lambda signum, frame: stopping.append(signum))
    with (
        dask.config.set(CLUSTER_CONFIG),
        dist.LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, host=HOST, dashboard_address=None
        ) as cluster,
    ):
        record = {
            "address": cluster.scheduler_address,
            "pid": os.getpid(),
            "workers": workers,
            "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }
        tmp = file.with_name(f".{file.name}.tmp")
        tmp.write_text(json.dumps(record, indent=2), encoding="utf-8")
        tmp.rename(file)
        while not stopping:
            time.sleep(0.2)


if __name__ == "__main__":
    serve(int(sys.argv[1]), Path(sys.argv[2]))
