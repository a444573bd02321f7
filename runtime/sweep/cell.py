"""One cell of a sweep, as a worker runs it: the generated folder arrives as bytes, is unpacked and built
once per worker process into a cache keyed by its content, and the command's library function runs."""

from __future__ import annotations

import fcntl
import io
import os
import shutil
import tarfile
import tempfile
import time
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path
from typing import Any

from geoswarm.codegen.errors import GeoswarmError

Task = Callable[[Any, dict[str, Any]], dict[str, Any]]


def cache_dir() -> Path:
    """Where workers unpack and build folders: ``$GEOSWARM_CACHE``, else ``$XDG_CACHE_HOME/geoswarm``
    (``~/.cache/geoswarm``), each with a ``sweep/`` inside; per user, never shared between users."""
    env = os.environ.get("GEOSWARM_CACHE")
    if env:
        return Path(env) / "sweep"
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache" if "HOME" in os.environ else Path(tempfile.gettempdir())
    return base / "geoswarm" / "sweep"


def pack(folder: str | Path) -> bytes:
    """The folder as a gzipped tar (its ``build/`` left out: each host builds its own)."""
    folder = Path(folder)
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as tar:
        for path in sorted(folder.rglob("*")):
            rel = path.relative_to(folder)
            if path.is_file() and rel.parts[0] != "build":
                tar.add(path, arcname=str(Path(folder.name) / rel))
    return buf.getvalue()


@lru_cache(maxsize=16)
def _library(blob: bytes, digest: str) -> Any:
    """The folder of ``blob``, unpacked and built once per host into the cache, keyed by the manifest digest
    (no shared filesystem is assumed; a lock file makes the other workers of the host wait for the one
    build, and a later sweep of the same folder builds nothing). A cached copy is untrusted like any folder:
    one that no longer matches its manifest or ``digest`` is replaced from the blob."""
    cache = cache_dir()
    cache.mkdir(parents=True, exist_ok=True, mode=0o700)
    root = cache / digest[:32]
    with open(cache / f"{digest[:32]}.lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes, also if this process dies
        try:
            return _load_cached(root, blob, digest)
        except GeoswarmError:
            if not root.is_dir():
                raise
            stale = Path(tempfile.mkdtemp(prefix=".stale-", dir=cache))
            root.rename(stale / "old")
            shutil.rmtree(stale)
            return _load_cached(root, blob, digest)


def _load_cached(root: Path, blob: bytes, digest: str) -> Any:
    from geoswarm.codegen.errors import ManifestError
    from geoswarm.runtime.backends import load

    if not root.is_dir():
        tmp = Path(tempfile.mkdtemp(prefix=".unpack-", dir=root.parent))
        with tarfile.open(fileobj=io.BytesIO(blob), mode="r:gz") as tar:
            tar.extractall(tmp, filter="data")
        tmp.rename(root)
    folders = [p for p in root.iterdir() if p.is_dir()]
    if len(folders) != 1:
        raise ManifestError(f"{root}: not one unpacked folder")
    lib = load(folders[0])
    if lib.manifest.digest != digest:
        raise ManifestError(f"{root}: the cached folder is not the one sent")
    return lib


def flatten(summary: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"estimators": {"metric": {"median_pct": 1}}}`` → ``{"metric_median_pct": 1}`` (docs/sweep.md)."""
    out: dict[str, Any] = {}
    for k, v in summary.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, f"{name}_"))
        else:
            out[name] = v
    return out


def run_cell(command: str | Task, params: dict[str, Any], blob: bytes, digest: str) -> dict[str, Any]:
    """Run one cell: ``command`` is simulate or control (a row of the flattened summary), or a library
    function ``task(lib, params) -> dict`` (a curvature map's pass). A run that fails is a row with
    ``status = "failed"`` and the one-line reason."""
    t0 = time.perf_counter()
    row: dict[str, Any] = {}
    try:
        lib = _library(blob, digest)
        row = command(lib, params) if callable(command) else _command_row(command, lib, params)
        status, error = "ok", ""
    except GeoswarmError as exc:
        status, error = "failed", str(exc).splitlines()[0]
    return {**row, "status": status, "error": error, "wall_s": time.perf_counter() - t0}


def _command_row(command: str, lib: Any, params: dict[str, Any]) -> dict[str, Any]:
    from .spec import configs

    cfg, cc = configs(command, lib.manifest, params)
    if command == "simulate":
        from geoswarm.runtime.swarm import run_swarm

        r = run_swarm(lib.folder, cfg, lib=lib)
        row = flatten({"estimators": r["estimators"], "conjugate": r["conjugate"]})
        return {k.removeprefix("estimators_"): v for k, v in row.items()}
    from geoswarm.runtime.control import run_control

    r = run_control(lib, cfg, cc)
    first = [x for x in r["rows"] if x["follower"] == 1]
    return {f"{x['predictor']}_{k}": v for x in first for k, v in x.items() if k not in ("follower", "predictor")}


def run_cells(command: str | Task, params: list[dict[str, Any]], blob: bytes, digest: str) -> list[dict[str, Any]]:
    """Several cells of one folder as one task (the engine groups short runs): their rows, in order."""
    return [run_cell(command, p, blob, digest) for p in params]
