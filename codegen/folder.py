"""A generated folder (DESIGN §6.2): write it atomically, read its manifest back, load its CasADi functions."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path

import casadi as ca
import sympy as sp

from . import __version__
from .c_emit import render_c
from .casadi_emit import build_functions, save_functions
from .geometry import Geometry, derive
from .potential import InputError, Metric, Potential


def _number(value: sp.Expr | None):
    if value is None:
        return None
    return int(value) if value.is_Integer else float(value)


def canonical_command(source: Potential | Metric, out_name: str) -> str:
    """The CLI command that regenerates ``source`` (``--out`` as the folder's base name only)."""
    if isinstance(source, Metric):
        return f"geoswarm generate --from <file>.py:<attr> --name {source.name} --out {out_name}"
    parts = ["geoswarm generate", f"'{source.expr}'", "--coords " + ",".join(c.name for c in source.coords)]
    for sym, val in source.params.items():
        parts.append(f"--param {sym.name}" if val is None else f"--param {sym.name}={val}")
    for key, val in source.defaults.items():
        parts.append(f"--default {key}={val}")
    for c in source.coords:
        lo, hi = source.domain[c.name]
        if (lo, hi) != (-2.0, 2.0):
            parts.append(f"--domain {c.name}={lo:g}:{hi:g}")
    parts += [f"--name {source.name}", f"--out {out_name}"]
    return " ".join(parts)


def manifest_for(source: Potential | Metric, geom: Geometry, files: dict[str, str], command: str) -> dict:
    """The manifest of DESIGN §6.2; expressions are stored as text the whitelist parser reads back."""
    n = source.dim
    lengths = {spec.name: spec.length for spec in geom.functions()}
    return {
        "name": source.name,
        "kind": source.kind,
        "expression": str(source.expr) if isinstance(source, Potential) else None,
        "metric": None if isinstance(source, Potential) else
        [[str(source.expr_matrix[i, j]) for j in range(n)] for i in range(n)],
        "coords": [c.name for c in source.coords],
        "params": {s.name: _number(v) for s, v in source.params.items()},
        "defaults": dict(source.defaults),
        "dim": n,
        "domain": {k: list(v) for k, v in source.domain.items()},
        "functions": lengths,
        "command": command,
        "geoswarm_version": __version__,
        "sympy_version": sp.__version__,
        "casadi_version": ca.__version__,
        "files": files,
    }


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _prepare_target(out: Path, force: bool) -> None:
    if out.exists():
        if not force:
            raise InputError(f"{out} already exists; pass --force to replace it")
        if not (out / "manifest.json").is_file():
            raise InputError(f"{out} exists and is not a geoswarm output (no manifest.json); not replacing it")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"cannot write {out}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise InputError(f"cannot write {out}: folder {parent} is not writable")


def write_generated(source: Potential | Metric, out: str | Path, force: bool = False,
                    command: str | None = None, progress=None) -> dict:
    """Derive, emit and write ``out`` in a temporary sibling, then rename it into place.

    Returns ``{"name", "out", "files"}`` (DESIGN §6.5). Nothing is left half
    written: on any failure the temporary folder is removed and an existing
    ``out`` is untouched.
    """
    out = Path(out)
    _prepare_target(out, force)
    say = progress or (lambda msg: None)
    say("deriving geometry")
    geom = derive(source)
    command = command or canonical_command(source, out.name)
    header = {"geoswarm_version": __version__, "sympy_version": sp.__version__, "casadi_version": ca.__version__,
              "command": command, "defaults": dict(source.defaults), "source": describe_source(source)}
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        say("building CasADi functions")
        rel = save_functions(build_functions(geom), tmp)
        say("printing C")
        for name, text in render_c(geom, header).items():
            (tmp / name).write_text(text, encoding="utf-8")
            rel.append(name)
        files = {r: _sha256(tmp / r) for r in sorted(rel)}
        manifest = manifest_for(source, geom, files, command)
        (tmp / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
        _swap_into_place(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return {"name": source.name, "out": str(out), "files": ["manifest.json", *sorted(rel)]}


def _swap_into_place(tmp: Path, out: Path) -> None:
    if out.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old.", dir=out.parent))
        old.rmdir()
        out.rename(old)
        tmp.rename(out)
        shutil.rmtree(old, ignore_errors=True)
    else:
        tmp.rename(out)


def describe_source(source: Potential | Metric) -> str:
    """One line naming the input: ``F(x, y) = ...`` for a graph, ``g = [[...]]`` for a metric."""
    args = ", ".join(c.name for c in source.coords)
    if isinstance(source, Potential):
        text = f"graph of F({args}) = {source.expr}"
    else:
        text = f"metric g({args}) = {[[str(e) for e in row] for row in source.expr_matrix.tolist()]}"
    baked = ", ".join(f"{s.name}={v}" for s, v in source.baked.items())
    return text + (f" with {baked}" if baked else "")


def read_manifest(folder: str | Path) -> dict:
    """Read ``folder/manifest.json``; a one-line :class:`InputError` when it is not a geoswarm output."""
    path = Path(folder) / "manifest.json"
    if not Path(folder).is_dir():
        raise InputError(f"{folder} is not a folder")
    if not path.is_file():
        raise InputError(f"{folder} is not a geoswarm output (no manifest.json)")
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(f"{path} is not valid JSON: {exc}") from None
    for key in ("name", "kind", "coords", "params", "functions"):
        if key not in manifest:
            raise InputError(f"{path} is not a geoswarm manifest (no '{key}')")
    return manifest


def source_from_manifest(manifest: dict) -> Potential | Metric:
    """Rebuild the Potential or Metric from a manifest with the whitelist parser (manifests are untrusted)."""
    params = {k: (None if v is None else sp.nsimplify(v, rational=True) if isinstance(v, float) else v)
              for k, v in manifest["params"].items()}
    kw = dict(name=manifest["name"], domain={k: tuple(v) for k, v in manifest.get("domain", {}).items()},
              defaults=manifest.get("defaults") or {})
    if manifest["kind"] == "graph":
        return Potential.parse(manifest["expression"], manifest["coords"], params, **kw)
    if manifest["kind"] == "metric":
        return Metric.parse(manifest["metric"], manifest["coords"], params, **kw)
    raise InputError(f"unknown manifest kind {manifest['kind']!r}")


def load_casadi(folder: str | Path) -> dict[str, ca.Function]:
    """Load every ``casadi/<fn>.casadi`` named in the manifest with plain ``casadi.Function.load``."""
    manifest = read_manifest(folder)
    out = {}
    for name in manifest["functions"]:
        path = Path(folder) / "casadi" / f"{name}.casadi"
        if not path.is_file():
            raise InputError(f"{folder} is missing {path.name}")
        out[name] = ca.Function.load(str(path))
    return out
