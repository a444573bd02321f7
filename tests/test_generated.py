"""generated/ is current: regenerating it changes no byte (SymForce-style golden files)."""

from geoswarm.runtime.regenerate import regenerate

from conftest import GENERATED, GOLDEN


def _files(root):
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in root.rglob("*")
            if p.is_file() and not {"build", "__pycache__"} & set(p.relative_to(root).parts) and p.name != "__init__.py"}


def test_generated_is_current(tmp_path):
    regenerate(tmp_path)
    fresh, committed = _files(tmp_path), _files(GENERATED)
    assert sorted({k.split("/")[0] for k in committed}) == sorted(GOLDEN)
    missing = sorted(set(committed) ^ set(fresh))
    assert not missing, f"files differ in presence: {missing} (run `make generated`)"
    changed = sorted(k for k in committed if committed[k] != fresh[k])
    assert not changed, f"generated/ is stale in {changed}: run `make generated`"


def test_regeneration_is_deterministic(tmp_path):
    regenerate(tmp_path / "a")
    regenerate(tmp_path / "b")
    assert _files(tmp_path / "a") == _files(tmp_path / "b")
