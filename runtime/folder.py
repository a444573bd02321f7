"""A generated folder opened once: its manifest read and validated, its files checked against it (the trust
decision), handed to everything that builds, loads or runs it (docs/architecture.md).

A folder on disk is untrusted input. Before this handle each layer re-read ``manifest.json`` and re-hashed
the files for itself, and ``allow_modified`` travelled through every signature to reach the one that
checked. Now :func:`open_folder` decides once and the :class:`Folder` carries the decision.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from geoswarm.codegen.manifest import Manifest


@dataclass(frozen=True)
class Folder:
    """A generated folder whose manifest is read and validated and whose files were checked once.

    ``allow_modified`` records the trust decision: True when the folder was accepted whatever its files
    hold (``--allow-modified``), False when every file matched the manifest's sha256 when it was opened
    (and then a build compiles only bytes that still match it). It covers the folder's files, never its
    build products: those are rebuilt when they do not match their stamp (docs/trust.md).
    """

    path: Path
    manifest: Manifest
    allow_modified: bool = False

    @property
    def name(self) -> str:
        """The folder's function prefix (the manifest's name)."""
        return self.manifest.name

    def __str__(self) -> str:
        return str(self.path)


def open_folder(path: str | Path | Folder, allow_modified: bool = False) -> Folder:
    """Read and validate ``path/manifest.json`` and check the files' hashes, once; a :class:`Folder` is
    returned as it is (its trust decision was made when it was opened).

    A folder whose files differ from its manifest is refused (a one-line
    :class:`~geoswarm.codegen.errors.ManifestError`) unless ``allow_modified``.
    """
    if isinstance(path, Folder):
        return path
    folder = Path(path)
    manifest = Manifest.read(folder)
    manifest.check_files(folder, allow_modified)
    return Folder(folder, manifest, allow_modified)
