"""The build stamp: what a build was made from and what it made, each by sha256 (docs/trust.md).

A build's products are inputs of the next command as much as the folder's sources are: a ``libNAME.so``
copied over from another folder, a half-written copy or a stale self-test would otherwise be loaded or
run as if it were this folder's. Each build folder holds a ``stamp`` naming the build (the flags and
every input file's hash, :attr:`BuildStamp.key`) and the sha256 of every product. A product is used only
when it matches, and then through :func:`private_copy`: the bytes that were hashed are the bytes that are
loaded or run, so a writer of the build folder cannot swap the file between the check and the use.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import stat
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from geoswarm.codegen.errors import BuildError

FILENAME = "stamp"
FORMAT = 2  # format 1 was the bare key: such a stamp reads as stale, and the folder is rebuilt once


def sha256(data: bytes) -> str:
    """The hex sha256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


def cache_root() -> Path:
    """The user's geoswarm cache: ``$GEOSWARM_CACHE``, else ``$XDG_CACHE_HOME/geoswarm`` (``~/.cache/geoswarm``).

    The sweep's workers unpack folders into its ``sweep/``; a folder that cannot hold its own build (a
    read-only one) is built into its ``build/``. Per user, never shared between users.
    """
    env = os.environ.get("GEOSWARM_CACHE")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache" if "HOME" in os.environ else Path(tempfile.gettempdir())
    return base / "geoswarm"


@dataclass(frozen=True)
class Artifact:
    """A file and the sha256 it must have: a build product's from its stamp, a folder file's from the manifest."""

    path: Path
    sha256: str


@dataclass(frozen=True)
class BuildStamp:
    """What one build folder was made from (``flags``, ``inputs``: file → sha256) and what it holds
    (``artifacts``: file name → sha256). ``key`` names the build: two builds with one key compile the
    same bytes with the same flags."""

    key: str
    flags: tuple[str, ...]
    inputs: dict[str, str]
    artifacts: dict[str, str]

    @classmethod
    def of_inputs(cls, inputs: dict[str, bytes], flags: Sequence[str]) -> BuildStamp:
        """The stamp a build of ``inputs`` (relative path → the bytes compiled) with ``flags`` will have,
        before it has any artifact."""
        hashes = {rel: sha256(data) for rel, data in inputs.items()}
        text = json.dumps({"flags": list(flags), "inputs": hashes}, sort_keys=True)
        return cls(sha256(text.encode()), tuple(flags), hashes, {})

    def with_artifacts(self, dest: Path, names: Sequence[str]) -> BuildStamp:
        """This stamp with the sha256 of the files ``names`` of ``dest`` (what the build just made)."""
        return BuildStamp(self.key, self.flags, self.inputs, {n: sha256((dest / n).read_bytes()) for n in names})

    def artifact(self, dest: Path, name: str) -> Artifact:
        """The product ``name`` of the build folder ``dest`` with the hash this stamp lists for it."""
        return Artifact(dest / name, self.artifacts[name])

    def to_json(self) -> dict[str, Any]:
        """The stamp file's object: ``{"format", "key", "flags", "inputs", "artifacts"}``."""
        return {
            "format": FORMAT,
            "key": self.key,
            "flags": list(self.flags),
            "inputs": self.inputs,
            "artifacts": self.artifacts,
        }

    def write(self, dest: Path) -> None:
        """Write ``dest/stamp`` (sorted, indented: byte-deterministic for one build)."""
        (dest / FILENAME).write_text(json.dumps(self.to_json(), indent=2, sort_keys=True) + "\n")

    @classmethod
    def read(cls, dest: Path) -> BuildStamp | None:
        """The stamp of ``dest``, or None when there is none or it is not a stamp of this format."""
        try:
            data = json.loads((dest / FILENAME).read_text())
            ok = isinstance(data, dict) and data.get("format") == FORMAT
            return cls(data["key"], tuple(data["flags"]), dict(data["inputs"]), dict(data["artifacts"])) if ok else None
        except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError):
            return None


def current(dest: Path, want: BuildStamp, names: Sequence[str]) -> BuildStamp | None:
    """The stamp of ``dest`` when it is a build of ``want.key`` that lists exactly the products ``names`` and
    every one of them still hashes to what it lists; None otherwise (absent, stale, or a product changed)."""
    have = BuildStamp.read(dest)
    if have is None or have.key != want.key or sorted(have.artifacts) != sorted(names):
        return None
    for name, digest in have.artifacts.items():
        path = dest / name
        if not path.is_file() or sha256(path.read_bytes()) != digest:
            return None
    return have


def _private_parent() -> Path | None:
    """A folder for private copies: the user cache when it can be made (an executable place on most
    systems, unlike a ``noexec`` /tmp), else the system's temporary folder."""
    root = cache_root()
    try:
        root.mkdir(parents=True, exist_ok=True, mode=0o700)
    except OSError:
        return None
    return root if os.access(root, os.W_OK | os.X_OK) else None


@contextmanager
def private_copy(artifact: Artifact) -> Iterator[Path]:
    """The bytes of ``artifact`` in a file of a fresh folder only this user can write (mode 0700), after
    checking that those very bytes hash to ``artifact.sha256`` (its build stamp's, or the manifest's for
    a folder file); removed on exit.

    Load (``ctypes.CDLL``) or run the yielded path inside the ``with``: what runs is what was checked,
    whatever happens to the build folder meanwhile. A mismatch is a one-line :class:`BuildError`.
    """
    try:
        data = artifact.path.read_bytes()
    except OSError as exc:
        raise BuildError(f"cannot read {artifact.path}: {exc.strerror}") from None
    if sha256(data) != artifact.sha256:
        raise BuildError(f"{artifact.path} changed after it was checked (its sha256 differs); not using it")
    tmp = Path(tempfile.mkdtemp(prefix=".private-", dir=_private_parent()))
    try:
        path = tmp / artifact.path.name
        path.write_bytes(data)
        path.chmod(stat.S_IRWXU)
        yield path
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
