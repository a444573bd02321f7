"""The one manifest type: it reads what generate wrote, and refuses a manifest that lies or is malformed."""

import json
import shutil

import pytest
from conftest import GENERATED

from geoswarm.codegen.errors import ManifestError
from geoswarm.codegen.manifest import Manifest


def _copy(tmp_path, name="sincos"):
    dest = tmp_path / name
    shutil.copytree(GENERATED / name, dest, ignore=shutil.ignore_patterns("build"))
    return dest


def _edit(folder, **changes):
    path = folder / "manifest.json"
    data = json.loads(path.read_text())
    data.update(changes)
    path.write_text(json.dumps(data))


def test_round_trip_is_byte_identical(tmp_path):
    folder = _copy(tmp_path)
    before = (folder / "manifest.json").read_bytes()
    Manifest.read(folder).write(tmp_path)
    assert (tmp_path / "manifest.json").read_bytes() == before


def test_runtime_parameters_and_values():
    m = Manifest.read(GENERATED / "sincos")
    assert m.runtime_params == ["a"]
    assert m.param_values() == [2.0] and m.param_values({"a": 3}) == [3.0]
    with pytest.raises(ManifestError.__mro__[1], match="not a runtime parameter"):
        m.param_values({"b": 1})
    assert Manifest.read(GENERATED / "wavy3").runtime_params == []


def test_source_is_rebuilt_by_the_parser():
    src = Manifest.read(GENERATED / "sincos").source()
    assert str(src.expr) == "sin(x/a) + cos(y/a)" and [c.name for c in src.coords] == ["x", "y"]


def test_digest_names_the_content(tmp_path):
    a, b = Manifest.read(GENERATED / "sincos"), Manifest.read(GENERATED / "elliptic")
    assert a.digest != b.digest and a.digest == Manifest.read(_copy(tmp_path)).digest
    assert len({a, b, Manifest.read(GENERATED / "sincos")}) == 2


@pytest.mark.parametrize(
    "changes, fragment",
    [
        ({"name": "../x"}, "not a C identifier"),
        ({"name": 7}, "name is not a string"),
        ({"kind": "torus"}, "kind must be one of"),
        ({"dim": 3}, "dim does not match coords"),
        ({"functions": {"metric": -4}}, "positive output lengths"),
        ({"functions": {"metric": "4"}}, "positive output lengths"),
        ({"files": {"sincos.c": "not-a-hash"}}, "sha256"),
        ({"domain": {"x": [0, 1]}}, "every coordinate"),
        ({"params": {"a": "2"}}, "numbers or null"),
        ({"expression": None}, "needs its expression"),
        ({"kernel": ["christoffel"]}, "kernel must list"),  # lengths no longer add up to functions["kernel"]
        ({"kernel": ["ricci", "metric"]}, "kernel must list"),  # not in API order
        ({"kernel": []}, "kernel must list"),  # a kernel function with no parts
        ({"kernel": "metric"}, "kernel must list"),
    ],
)
def test_a_lying_manifest_is_refused(tmp_path, changes, fragment):
    folder = _copy(tmp_path)
    _edit(folder, **changes)
    with pytest.raises(ManifestError, match=fragment):
        Manifest.read(folder)


def test_missing_fields_and_bad_json(tmp_path):
    folder = _copy(tmp_path)
    data = json.loads((folder / "manifest.json").read_text())
    del data["files"]
    (folder / "manifest.json").write_text(json.dumps(data))
    with pytest.raises(ManifestError, match="missing files"):
        Manifest.read(folder)
    (folder / "manifest.json").write_text("{not json")
    with pytest.raises(ManifestError, match="not valid JSON"):
        Manifest.read(folder)
    with pytest.raises(ManifestError, match=r"no manifest\.json"):
        Manifest.read(tmp_path)
    with pytest.raises(ManifestError, match="is not a folder"):
        Manifest.read(tmp_path / "nowhere")


def test_a_folder_from_before_the_kernel_still_reads(tmp_path):
    """No ``kernel`` field and no kernel function: an older folder, read as having no fused kernel."""
    folder = _copy(tmp_path)
    path = folder / "manifest.json"
    data = json.loads(path.read_text())
    del data["kernel"]
    del data["functions"]["kernel"]
    path.write_text(json.dumps(data))
    m = Manifest.read(folder)
    assert m.kernel == [] and "kernel" not in m.functions
