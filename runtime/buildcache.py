"""The per-host build cache of the engine's workers: a generated folder travels as bytes (:func:`pack`), and
each host unpacks and builds it once into a cache keyed by its content (:func:`library`)."""

from __future__ import annotations

import fcntl
import io
import shutil
import tarfile
import tempfile
from functools import lru_cache
from pathlib import Path

from geoswarm.codegen.errors import GeoswarmError, ManifestError
from geoswarm.runtime.backends import CasadiLibrary, CLibrary, load
from geoswarm.runtime.stamp import cache_root


def cache_dir() -> Path:
    """Where workers unpack and build folders: the ``sweep/`` of the user cache
    (:func:`~geoswarm.runtime.stamp.cache_root`: ``$GEOSWARM_CACHE``, else ``$XDG_CACHE_HOME/geoswarm``,
    ``~/.cache/geoswarm``); per user, never shared between users."""
    return cache_root() / "sweep"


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
def library(blob: bytes, digest: str) -> CLibrary | CasadiLibrary:
    """The folder of ``blob``, unpacked and built once per host into the cache, keyed by the manifest digest
    (no shared filesystem is assumed; a lock file makes the other workers of the host wait for the one
    build, and a later sweep of the same folder builds nothing). A cached copy is untrusted like any folder:
    one that no longer matches its manifest or ``digest`` is replaced from the blob, and its library is
    loaded only while it matches its build stamp (one that does not is rebuilt, docs/trust.md)."""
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


def _load_cached(root: Path, blob: bytes, digest: str) -> CLibrary | CasadiLibrary:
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
