"""The one atomic-output helper: the previous output survives any failure, and only geoswarm's own is replaced."""

import os

import pytest

from geoswarm.codegen.atomic import atomic_output
from geoswarm.codegen.errors import InputError


def _mine(path):
    return (path / "mark").is_file()


def test_success_replaces_and_leaves_no_sibling(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "mark").write_text("old")
    with atomic_output(out, _mine, "mine") as tmp:
        (tmp / "mark").write_text("new")
    assert (out / "mark").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_failure_keeps_the_previous_output(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "mark").write_text("old")
    with pytest.raises(RuntimeError), atomic_output(out, _mine, "mine") as tmp:
        (tmp / "mark").write_text("half")
        raise RuntimeError("boom")
    assert (out / "mark").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_a_foreign_folder_is_never_replaced(tmp_path):
    out = tmp_path / "thesis"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    with pytest.raises(InputError, match="is not mine"), atomic_output(out, _mine, "mine"):
        pytest.fail("the body must not run")
    assert (out / "thesis.tex").read_text() == "precious"
    file_out = tmp_path / "a_file"
    file_out.write_text("x")
    with pytest.raises(InputError, match="is not mine"), atomic_output(file_out, _mine, "mine"):
        pass


def test_an_empty_folder_may_be_used(tmp_path):
    out = tmp_path / "empty"
    out.mkdir()
    with atomic_output(out, _mine, "mine") as tmp:
        (tmp / "f").write_text("1")
    assert (out / "f").read_text() == "1"


def test_missing_parent_or_a_file_in_the_way(tmp_path):
    with pytest.raises(InputError, match="does not exist"), atomic_output(tmp_path / "no" / "out", _mine, "mine"):
        pass
    (tmp_path / "f").write_text("x")
    with pytest.raises(InputError, match="is not a folder"), atomic_output(tmp_path / "f" / "out", _mine, "mine"):
        pass
    assert (tmp_path / "f").read_text() == "x"


def test_output_folder_respects_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        with atomic_output(tmp_path / "out", _mine, "mine"):
            pass
    finally:
        os.umask(old)
    assert (tmp_path / "out").stat().st_mode & 0o777 == 0o755


def test_a_folder_created_meanwhile_wins(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(InputError, match="created by another command"), atomic_output(out, _mine, "mine") as tmp:
        (tmp / "mark").write_text("second")
        out.mkdir()
        (out / "mark").write_text("first")
    assert (out / "mark").read_text() == "first"
