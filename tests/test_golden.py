"""generated/ is current: regenerating it changes no byte (SymForce-style golden files)."""

import difflib
import json

import pytest
from conftest import GENERATED

from geoswarm.codegen.golden import GOLDEN, PROVENANCE_KEYS, regenerate


def _files(root):
    return {
        p.relative_to(root).as_posix(): p.read_bytes()
        for p in root.rglob("*")
        if p.is_file() and not {"build", "__pycache__"} & set(p.relative_to(root).parts) and p.name != "__init__.py"
    }


def _content(path: str, data: bytes) -> bytes:
    """What a golden file says about its content: a manifest without the keys that only record who wrote it."""
    if not path.endswith("manifest.json"):
        return data
    manifest = json.loads(data)
    for key in PROVENANCE_KEYS:
        manifest.pop(key, None)
    return json.dumps(manifest, indent=2).encode()


def _diff(path: str, old: bytes, new: bytes) -> str:
    try:
        a, b = old.decode().splitlines(keepends=True), new.decode().splitlines(keepends=True)
    except UnicodeDecodeError:
        return f"{path}: binary content differs ({len(old)} vs {len(new)} bytes)"
    lines = list(difflib.unified_diff(a, b, f"committed/{path}", f"regenerated/{path}", n=2))
    return "".join(lines[:80]) + ("\n... (diff cut at 80 lines)" if len(lines) > 80 else "")


def test_generated_is_current(tmp_path):
    regenerate(tmp_path)
    fresh, committed = _files(tmp_path), _files(GENERATED)
    assert sorted({k.split("/")[0] for k in committed}) == sorted(GOLDEN)
    presence = sorted(set(committed) ^ set(fresh))
    assert not presence, f"files differ in presence: {presence} (run `make generated`)"
    changed = sorted(k for k in committed if _content(k, committed[k]) != _content(k, fresh[k]))
    assert not changed, f"generated/ is stale in {len(changed)} file(s): {changed}; run `make generated`.\n" + _diff(
        changed[0], committed[changed[0]], fresh[changed[0]]
    )


@pytest.mark.slow
def test_regeneration_is_deterministic(tmp_path):
    regenerate(tmp_path / "a")
    regenerate(tmp_path / "b")
    assert _files(tmp_path / "a") == _files(tmp_path / "b")


@pytest.mark.slow
def test_version_bump_alone_rewrites_no_golden_content(tmp_path, monkeypatch):
    """A release that changes nothing generated only changes the provenance keys of the manifests."""
    import geoswarm.codegen.folder as folder

    regenerate(tmp_path / "a")
    monkeypatch.setattr(folder, "__version__", "99.0.0")
    regenerate(tmp_path / "b")
    a, b = _files(tmp_path / "a"), _files(tmp_path / "b")
    differ = sorted(k for k in a if a[k] != b[k])
    assert differ == sorted(f"{name}/manifest.json" for name in GOLDEN)
    assert all(_content(k, a[k]) == _content(k, b[k]) for k in differ)


def test_the_golden_writer_refuses_a_flag_for_a_folder(tmp_path):
    """`python -m geoswarm.codegen.golden --help` prints its usage and writes nothing (it once made a folder
    named `--help`)."""
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-m", "geoswarm.codegen.golden", "--help"], cwd=tmp_path, capture_output=True, text=True
    )
    assert proc.returncode != 0 and "usage:" in proc.stderr
    assert list(tmp_path.iterdir()) == []
