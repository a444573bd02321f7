"""One cell of a sweep, as a worker runs it: the generated folder arrives as bytes, is unpacked and built
once per worker process into a cache keyed by its content, and the command's library function runs."""

from __future__ import annotations

import io
import os
import tarfile
import tempfile
import time
from functools import lru_cache
from pathlib import Path
from typing import Any

from geoswarm.codegen.errors import GeoswarmError

CACHE = Path(tempfile.gettempdir()) / "geoswarm-sweep-cache"


def pack(folder: str | Path) -> bytes:
    """The folder as a gzipped tar (its ``build/`` left out: each worker builds its own)."""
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
    """Unpack and load the folder once per worker process (its own directory: no shared filesystem, and no
    two processes building in one place)."""
    from geoswarm.runtime.backends import load

    root = CACHE / f"{digest[:16]}-{os.getpid()}"
    if not root.exists():
        tmp = Path(tempfile.mkdtemp(prefix=".unpack-", dir=CACHE if CACHE.exists() else _make_cache()))
        with tarfile.open(fileobj=io.BytesIO(blob), mode="r:gz") as tar:
            tar.extractall(tmp, filter="data")
        tmp.rename(root)
    (folder,) = [p for p in root.iterdir() if p.is_dir()]
    return load(folder)


def _make_cache() -> Path:
    CACHE.mkdir(parents=True, exist_ok=True)
    return CACHE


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


def run_cell(command: str, params: dict[str, Any], blob: bytes, digest: str) -> dict[str, Any]:
    """Run one cell; a run that fails is a row with ``status = "failed"`` and the one-line reason."""
    from .spec import configs

    t0 = time.perf_counter()
    row: dict[str, Any] = {}
    try:
        lib = _library(blob, digest)
        cfg, cc = configs(command, lib.manifest, params)
        if command == "simulate":
            from geoswarm.runtime.swarm import run_swarm

            r = run_swarm(lib.folder, cfg, lib=lib)
            row = flatten({"estimators": r["estimators"], "conjugate": r["conjugate"]})
            row = {k.removeprefix("estimators_"): v for k, v in row.items()}
        else:
            from geoswarm.runtime.control import run_control

            r = run_control(lib, cfg, cc)
            first = [x for x in r["rows"] if x["follower"] == 1]
            row = {
                f"{x['predictor']}_{k}": v for x in first for k, v in x.items() if k not in ("follower", "predictor")
            }
        status, error = "ok", ""
    except GeoswarmError as exc:
        status, error = "failed", str(exc).splitlines()[0]
    return {**row, "status": status, "error": error, "wall_s": time.perf_counter() - t0}
