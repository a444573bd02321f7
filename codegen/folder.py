"""A generated folder (docs/generated_folder.md): derive, emit and write it atomically; load its CasADi functions."""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Sequence
from importlib import metadata
from pathlib import Path

import casadi as ca

from .atomic import atomic_output
from .c_emit import FORMAT_VERSION, render_c
from .casadi_emit import build_functions, save_functions
from .errors import ManifestError
from .geometry import derive, kernel_parts
from .manifest import Manifest
from .potential import DEFAULT_BOX, Metric, Potential
from .version import __version__


def canonical_command(source: Potential | Metric, out_name: str, kernel: Sequence[str] | None = None) -> str:
    """The CLI command that regenerates ``source`` (``--out`` as the folder's base name only)."""
    chosen = f" --kernel {','.join(kernel)}" if kernel is not None else ""
    if isinstance(source, Metric):
        return f"geoswarm generate --from <file>.py:<attr>{chosen} --name {source.name} --out {out_name}"
    parts = ["geoswarm generate", f"'{source.expr}'", "--coords " + ",".join(c.name for c in source.coords)]
    for sym, val in source.params.items():
        parts.append(f"--param {sym.name}" if val is None else f"--param {sym.name}={val}")
    for key, val in source.defaults.items():
        parts.append(f"--default {key}={val}")
    for c in source.coords:
        lo, hi = source.domain[c.name]
        if (lo, hi) != DEFAULT_BOX:
            parts.append(f"--domain {c.name}={lo:g}:{hi:g}")
    if chosen:
        parts.append(chosen.strip())
    parts += [f"--name {source.name}", f"--out {out_name}"]
    return " ".join(parts)


def describe_source(source: Potential | Metric) -> str:
    """One line naming the input: ``graph of F(x, y) = ...`` or ``metric g(x, y) = [[...]]``, then baked values."""
    args = ", ".join(c.name for c in source.coords)
    if isinstance(source, Potential):
        text = f"graph of F({args}) = {source.expr}"
    else:
        text = f"metric g({args}) = {[[str(e) for e in row] for row in source.expr_matrix.tolist()]}"
    baked = ", ".join(f"{s.name}={v}" for s, v in source.baked.items())
    return text + (f" with {baked}" if baked else "")


def is_generated_folder(folder: Path) -> bool:
    """True when ``folder`` holds a valid geoswarm manifest: the only kind of folder ``generate --force`` replaces."""
    try:
        Manifest.read(folder)
    except ManifestError:
        return False
    return True


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def versions() -> dict[str, str]:
    """The versions a manifest records: geoswarm's own, and the two pinned tools whose output is committed."""
    return {
        "geoswarm_version": __version__,
        "sympy_version": metadata.version("sympy"),
        "casadi_version": metadata.version("casadi"),
    }


# The stages ``write_generated`` reports to its ``progress`` callback, in order (a progress bar's total).
STAGES = ("deriving geometry", "building CasADi functions", "printing C", "writing the manifest")


def write_generated(
    source: Potential | Metric,
    out: str | Path,
    force: bool = False,
    command: str | None = None,
    progress: Callable[[str], None] | None = None,
    kernel: Sequence[str] | None = None,
) -> dict[str, object]:
    """Derive, emit and write ``out`` in a temporary sibling, then rename it into place.

    Returns ``{"name", "out", "files"}``. An existing ``out`` is replaced only
    with ``force`` and only when it is itself a generated folder; on any
    failure it is left as it was. ``progress`` is called with each of :data:`STAGES` as it starts. ``kernel``
    chooses the point quantities of the fused ``kernel`` function (default: all of them).
    """
    out = Path(out)
    say = progress or (lambda msg: None)
    parts = kernel_parts(kernel, source.dim)  # checked before anything is written
    command = command or canonical_command(source, out.name, None if kernel is None else parts)
    what = "a folder geoswarm generated (with a valid manifest.json)"
    with atomic_output(out, is_generated_folder, what, force=force) as tmp:
        say("deriving geometry")
        geom = derive(source, kernel=parts)
        say("building CasADi functions")
        rel = save_functions(build_functions(geom), tmp)
        say("printing C")
        header = {
            "format_version": FORMAT_VERSION,
            **versions(),
            "command": command,
            "defaults": dict(source.defaults),
            "source": describe_source(source),
        }
        for name, text in render_c(geom, header).items():
            (tmp / name).write_text(text, encoding="utf-8")
            rel.append(name)
        say("writing the manifest")
        files = {r: _sha256(tmp / r) for r in sorted(rel)}
        lengths = {spec.name: spec.length for spec in geom.functions()}
        Manifest.for_source(source, lengths, files, command, versions(), kernel=parts).write(tmp)
    return {"name": source.name, "out": str(out), "files": ["manifest.json", *sorted(rel)]}


def load_casadi(
    folder: str | Path, allow_modified: bool = False, manifest: Manifest | None = None
) -> dict[str, ca.Function]:
    """Load every ``casadi/<fn>.casadi`` named in the manifest with plain ``casadi.Function.load``.

    The folder's files are checked against the manifest's sha256 first, unless ``allow_modified``; a caller
    that already read and checked the folder (the runtime's folder handle) passes its ``manifest``.
    """
    if manifest is None:
        manifest = Manifest.read(folder)
        manifest.check_files(folder, allow_modified)
    out = {}
    for name in manifest.functions:
        path = Path(folder) / "casadi" / f"{name}.casadi"
        if not path.is_file():
            raise ManifestError(f"{folder} is missing casadi/{path.name}, which its manifest lists")
        out[name] = ca.Function.load(str(path))
    return out
