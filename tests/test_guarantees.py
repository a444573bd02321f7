"""docs/guarantees.md, sentence by sentence: each test's docstring quotes the sentences it checks.

``test_every_sentence_has_a_test`` splits the page into sentences and fails when one is claimed by no test:
quoted in a docstring here, or mapped in ``ELSEWHERE`` to a test of another file that checks it (that test
must exist). So a sentence added to the page without a test fails, and so does a docstring here that quotes
a sentence the page no longer holds.
"""

import ast
import hashlib
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.dataset as ds
import pytest
from conftest import GENERATED, ROOT

from geoswarm.codegen.errors import BuildError, InputError, ManifestError, SimulationError
from geoswarm.codegen.manifest import Manifest
from geoswarm.runtime import load, open_folder
from geoswarm.runtime.cli import main

DOC = ROOT / "docs" / "guarantees.md"

# Sentences another test file checks already: a prefix of the sentence → the tests (path::function).
ELSEWHERE: dict[str, tuple[str, ...]] = {
    "Exit codes.": (
        "tests/test_cli.py::test_main_in_process_returns_codes",
        "tests/test_cli.py::test_bad_input_is_one_line",
        "tests/test_verify.py::test_verify_fails_on_a_changed_coefficient",
        "tests/test_cli.py::test_a_signal_mid_generate_keeps_the_previous_output",
    ),
    "A traceback is a bug in geoswarm.": ("tests/test_rundir.py::test_a_bug_is_not_a_failed_run",),
    "Progress bars appear only on a terminal": (
        "tests/test_cli.py::test_generate_and_control_show_progress_on_a_terminal_only",
    ),
    "Your files are never lost.": ("tests/test_atomic.py::test_failure_keeps_the_previous_output",),
    "Every command that writes a folder builds it in a temporary sibling": (
        "tests/test_atomic.py::test_success_replaces_and_leaves_no_sibling",
        "tests/test_cli.py::test_a_signal_mid_generate_keeps_the_previous_output",
    ),
    "An existing output is replaced only with `--force`": (
        "tests/test_cli.py::test_generate_refuses_existing_and_force_replaces",
        "tests/test_cli.py::test_outputs_need_force_and_force_replaces_only_geoswarm_output",
        "tests/test_cli.py::test_figures_refuse_a_folder_of_the_users",
    ),
    "Anything else (a browser extension": (
        "tests/test_cli.py::test_force_never_replaces_a_foreign_folder",
        "tests/test_cli.py::test_outputs_need_force_and_force_replaces_only_geoswarm_output",
    ),
    "An empty folder may always be used.": ("tests/test_atomic.py::test_an_empty_folder_may_be_used",),
    "Every flag is validated before anything on disk is touched": (
        "tests/test_simulate.py::test_bad_flags_leave_an_existing_run_intact",
    ),
    "Two commands racing for one new folder": (
        "tests/test_cli.py::test_two_generates_to_one_folder_exactly_one_wins",
        "tests/test_atomic.py::test_a_folder_created_meanwhile_wins",
    ),
    "Folders get the mode your umask gives.": ("tests/test_atomic.py::test_output_folder_respects_the_umask",),
    "Every command that builds or loads a folder": (
        "tests/test_backends.py::test_an_edited_source_is_refused_before_it_is_compiled",
    ),
    "The manifest is validated field by field": (
        "tests/test_manifest.py::test_missing_fields_and_bad_json",
        "tests/test_manifest.py::test_a_lying_manifest_is_refused",
    ),
    "The compiled library declares its ABI version": (
        "tests/test_backends.py::test_library_sizes_its_buffers_from_its_own_declaration",
        "tests/test_backends.py::test_a_manifest_lying_about_output_sizes_is_refused",
        "tests/test_backends.py::test_wrong_shapes_are_errors_not_crashes",
    ),
    "Generate refuses what cannot work later": (
        "tests/test_potential.py::test_values_later_stages_cannot_hold_are_refused",
        "tests/test_potential.py::test_names_that_shadow_a_c_header_are_refused",
        "tests/test_cli.py::test_a_repeated_parameter_is_refused",
        "tests/test_potential.py::test_generate_refuses_a_potential_defined_nowhere_in_one_line",
        "tests/test_signature.py::test_a_metric_singular_on_an_open_part_is_refused_naming_a_point",
        "tests/test_signature.py::test_a_wrong_signature_still_refuses_where_a_singular_set_is_skipped",
        "tests/test_signature.py::test_the_round_sphere_chart_is_accepted_across_its_coordinate_singularity",
    ),
    "CSE temporaries that nothing uses are pruned": (
        "tests/test_c_emit.py::test_cse_leftovers_are_pruned_so_schwarzschild_compiles_strictly",
    ),
    "Outside its domain the C says so.": ("tests/test_c_runtime.py::test_nonfinite_and_outside",),
    "A generated function returns `NAME_OUTSIDE` (2)": ("tests/test_c_runtime.py::test_nonfinite_and_outside",),
    "Runs that would be absurd are refused with the estimate": (
        "tests/test_simulate.py::test_absurd_runs_are_refused_with_an_estimate",
    ),
    "Every flag is checked before a pass runs": (
        "tests/test_maps.py::test_bad_regions_and_flags_are_one_line_and_exit_2",
    ),
    "The same command gives the same `map.npz`": (
        "tests/test_maps.py::test_a_map_is_the_same_serially_and_on_two_workers",
    ),
    "Every build folder (`build/<target>-<precision>/`) holds a `stamp`": (
        "tests/test_build.py::test_the_cortex_m4_stamp_lists_its_objects_and_elf",
    ),
    "A product is used only while its stamp names this build": (
        "tests/test_build.py::test_another_potentials_library_copied_over_is_rebuilt",
    ),
    "A folder geoswarm cannot write to": ("tests/test_build.py::test_a_read_only_folder_builds_into_the_user_cache",),
}


def _plain(paragraph: str) -> str:
    """A paragraph as one line of text: bold marks dropped outside code spans, whitespace collapsed."""
    parts = paragraph.split("`")
    parts[::2] = [p.replace("**", "") for p in parts[::2]]
    return re.sub(r"\s+", " ", "`".join(parts)).strip()


def sentences(text: str) -> list[str]:
    """The sentences of a markdown page (headings left out): a sentence ends at a full stop followed by a
    capital, a code span or a parenthesis."""
    paragraphs = [p for p in re.split(r"\n\s*\n", text) if p.strip() and not p.lstrip().startswith("#")]
    return [s for p in paragraphs for s in re.split(r"(?<=\.)\s+(?=[A-Z`(\"])", _plain(p))]


def _claims() -> dict[str, str]:
    """This module's tests and their docstrings as one line each."""
    tests = {n: f for n, f in globals().items() if n.startswith("test_") and callable(f)}
    return {n: re.sub(r"\s+", " ", f.__doc__ or "") for n, f in tests.items()}


def _defines(node: str) -> bool:
    """Whether ``tests/FILE.py::FUNCTION`` names a test function defined in that file."""
    path, _, name = node.partition("::")
    tree = ast.parse((ROOT / path).read_text(encoding="utf-8"))
    return any(isinstance(n, ast.FunctionDef) and n.name == name for n in tree.body)


def test_every_sentence_has_a_test():
    """What geoswarm promises, command by command. Each sentence here is checked by a test
    (tests/test_guarantees.py names the sentence it checks)."""
    page, claims = sentences(DOC.read_text(encoding="utf-8")), _claims()
    unclaimed = [
        s for s in page if not any(s in doc for doc in claims.values()) and not any(map(s.startswith, ELSEWHERE))
    ]
    assert unclaimed == [], "sentences of docs/guarantees.md without a test:\n" + "\n".join(unclaimed)
    stale = [n for n, doc in claims.items() if not any(s in doc for s in page)]
    assert stale == [], f"tests whose docstring quotes no sentence of the page: {stale}"
    for prefix, nodes in ELSEWHERE.items():
        assert sum(s.startswith(prefix) for s in page) == 1, f"ELSEWHERE key names no single sentence: {prefix!r}"
        missing = [n for n in nodes if not _defines(n)]
        assert missing == [], f"ELSEWHERE names tests that do not exist: {missing}"


def test_the_sentence_splitter_keeps_code_and_finds_every_sentence():
    """Each sentence here is checked by a test (tests/test_guarantees.py names the sentence it checks)."""
    text = "# Title\n\n**Bold.** One `a**b` here. Two (a\nwrapped) one.\n\nThree."
    assert sentences(text) == ["Bold.", "One `a**b` here.", "Two (a wrapped) one.", "Three."]


# --- the folders every command refuses ----------------------------------------------------------------------


def test_every_command_that_builds_or_loads_a_folder_refuses_a_modified_one(golden_copy, tmp_path, capsys):
    """A generated folder is untrusted input. Every command that builds or loads a folder (`build`, `verify`,
    `simulate`, `control`, `geoswarm.runtime.load`) first checks every file against the manifest's sha256 and
    refuses a modified folder with one line; `--allow-modified` (Python: `allow_modified=True`) accepts it on
    purpose."""
    d = golden_copy("sincos")
    (d / "sincos.c").write_text((d / "sincos.c").read_text() + "\n/* edited */\n")
    run = [str(d), "--head=0,0,1,0", "--followers", "5", "--d", "0.1", "--ts", "0.1", "--T", "1"]
    for argv in (["build", str(d)], ["verify", str(d)], ["simulate", *run, "--out", str(tmp_path / "s")]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "was modified after it was generated (sincos.c differ" in err, err
    assert main(["control", *run, "--out", str(tmp_path / "c")]) == 2
    assert "--allow-modified" in capsys.readouterr().err
    with pytest.raises(ManifestError, match="was modified after it was generated"):
        load(d)
    assert not (d / "build").exists() and not (tmp_path / "s").exists()
    assert open_folder(d, allow_modified=True).allow_modified


def test_the_library_must_declare_the_abi_the_runtime_speaks(golden_copy, monkeypatch):
    """The compiled library declares its ABI version, `sizeof(NAME_real)`, dimension, parameter count and
    every output length; the runtime sizes its buffers from that declaration and refuses a manifest that
    disagrees, and it checks every array's shape before a pointer reaches C."""
    import geoswarm.runtime.backends.c as c_backend

    d = golden_copy("sincos")
    lib = c_backend.CLibrary(d)
    assert lib.lengths["christoffel"] == 8
    with pytest.raises(InputError, match=r"x must have shape \(rows, 2\)"):
        lib.call("metric", np.zeros((2, 3)), [2.0])
    monkeypatch.setattr(c_backend, "ABI_VERSION", c_backend.ABI_VERSION + 1)
    with pytest.raises(ManifestError, match="abi_version"):
        c_backend.CLibrary(d)


# --- sweeps -------------------------------------------------------------------------------------------------

SPEC = """command = "simulate"
folder = "sincos"
[grid]
a = [1.5, 2]
[fixed]
head = [0, 0, 1, 0]
followers = 5
d = 0.1
ts = 0.1
T = 1
"""


@pytest.fixture(scope="module")
def sincos_built(tmp_path_factory):
    """A copy of generated/sincos with its library built once (the sweeps' copies reuse it)."""
    d = tmp_path_factory.mktemp("built") / "sincos"
    shutil.copytree(GENERATED / "sincos", d, ignore=shutil.ignore_patterns("build"))
    load(d)
    return d


@pytest.fixture
def a_sweep(sincos_built, tmp_path, monkeypatch):
    """A finished serial sweep of two cells, one part per run: ``tmp_path/s/{spec.toml, sincos/, out/}`` (a
    sweep.json names its folders by absolute path, so each test runs its own)."""
    import geoswarm.runtime.sweep.table as tbl
    from geoswarm.runtime.sweep import sweep

    monkeypatch.setattr(tbl, "PART_ROWS", 1)
    base = tmp_path / "s"
    shutil.copytree(sincos_built, base / "sincos")
    (base / "spec.toml").write_text(SPEC)
    assert sweep(base / "spec.toml", base / "out", workers=0, progress=False).runs == 2
    return base


def _rows(out: Path) -> list[dict]:
    rows = ds.dataset(out / "results.parquet").to_table().drop(["wall_s"]).to_pylist()
    return sorted(rows, key=lambda r: r["key"])


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def _exit(argv: list[str]) -> int:
    """``geoswarm ARGV`` in this process: its exit code, also when argparse refuses a flag (SystemExit)."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def _one_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


def test_a_second_sweep_into_a_held_folder_is_refused_naming_the_holder(a_sweep, capsys):
    """A sweep folder has one writer. A sweep holds an OS lock (`fcntl.flock`) on `DIR/.sweep.lock` from the
    moment it touches `DIR` to its end, and a second sweep or `--resume` into `DIR` is refused in one line
    naming the holder's PID and host."""
    from geoswarm.runtime.sweep.lock import hold

    out, before = a_sweep / "out", _files(a_sweep / "out")
    with hold(out):  # another open file description: flock refuses it as it refuses another process
        assert main(["sweep", str(a_sweep / "spec.toml"), "--out", str(out), "--workers", "0", "--resume"]) == 2
    err = _one_line(capsys)
    assert f"is in use by another sweep (pid {os.getpid()} on {socket.gethostname()}, since " in err
    assert {k: v for k, v in _files(out).items() if k != ".sweep.lock"} == {
        k: v for k, v in before.items() if k != ".sweep.lock"
    }


HOLDER = """import sys, time
from pathlib import Path
from geoswarm.runtime.sweep.lock import hold
with hold(Path(sys.argv[1])):
    print("held", flush=True)
    time.sleep(120)
"""


def test_a_killed_holder_leaves_no_stale_lock(tmp_path):
    """The kernel releases the lock when the holder exits, also when it is killed, so there is never a stale
    lock to remove."""
    from geoswarm.runtime.sweep.lock import LOCK, hold

    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        with pytest.raises(InputError, match=f"pid {holder.pid} on "), hold(out):
            pass
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait(30)
    with hold(out):  # nothing to remove: the lock went with the process
        assert (out / LOCK).is_file()


def test_a_sweep_folder_needs_resume_and_a_foreign_folder_is_refused(a_sweep, tmp_path):
    """A sweep into a folder that holds a sweep needs `--resume`, and a folder that holds anything else is
    refused as `--out`."""
    from geoswarm.runtime.sweep import sweep

    spec, out = a_sweep / "spec.toml", a_sweep / "out"
    before = _files(out)
    with pytest.raises(InputError, match="holds a sweep already: --resume continues it"):
        sweep(spec, out, workers=0, progress=False)
    assert _files(out) == before
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    for resume in (False, True):
        with pytest.raises(InputError, match="exists and is not a sweep folder"):
            sweep(spec, mine, workers=0, resume=resume, progress=False)
    assert _files(mine) == {"notes.txt": b"mine"}


def test_sweep_json_and_every_row_name_the_content_that_produced_them(a_sweep):
    """A sweep's table says what produced each row. `sweep.json` records the spec, its digest (`spec_digest`)
    and each folder's content digest (`folder_digests`: the sha256 of its manifest's canonical JSON, which
    lists every file's sha256), and every row carries its folder's digest in the `folder_digest` column."""
    record = json.loads((a_sweep / "out" / "sweep.json").read_text())
    folder = str((a_sweep / "sincos").resolve())
    manifest = json.loads((a_sweep / "sincos" / "manifest.json").read_text())
    digest = hashlib.sha256(json.dumps(manifest, sort_keys=True, separators=(",", ":")).encode()).hexdigest()
    assert record["folder_digests"] == {folder: digest} == {folder: Manifest.read(folder).digest}
    assert record["command"] == "simulate" and record["grid"] == {"a": [1.5, 2]} and record["folders"] == [folder]
    spec = {k: record[k] for k in ("command", "folders", "grid", "fixed")}
    canon = json.dumps(spec, sort_keys=True, separators=(",", ":")).encode()
    assert record["spec_digest"] == hashlib.sha256(canon).hexdigest()
    rows = _rows(a_sweep / "out")
    assert len(rows) == 2 and {r["folder_digest"] for r in rows} == {digest}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.slow  # the Dask client's connection attempt
def test_a_sweep_refused_before_its_first_run_leaves_nothing(a_sweep, tmp_path):
    """`sweep.json` is written only when the first run starts: a sweep refused before that (a bad spec, an
    unreachable scheduler, a folder another sweep holds) leaves no `sweep.json`, and a folder it made for
    itself is removed again, so the same command can simply be run again."""
    from geoswarm.runtime.sweep import sweep
    from geoswarm.runtime.sweep.lock import hold

    spec, out = a_sweep / "spec.toml", tmp_path / "new"
    bad = tmp_path / "bad.toml"
    bad.write_text(SPEC.replace('folder = "sincos"', f'folder = "{a_sweep / "sincos"}"').replace("d = 0.1", "d = -1"))
    with pytest.raises(InputError, match=r"fixed\.d: d must be a positive"):
        sweep(bad, out, workers=0, progress=False)
    assert not out.exists()
    with pytest.raises(InputError, match="cannot connect"):
        sweep(spec, out, scheduler=f"tcp://127.0.0.1:{_free_port()}", progress=False)
    assert not out.exists()
    out.mkdir()
    with hold(out), pytest.raises(InputError, match="is in use by another sweep"):
        sweep(spec, out, workers=0, progress=False)
    assert [p.name for p in out.iterdir()] == [".sweep.lock"]
    assert sweep(spec, out, workers=0, progress=False).runs == 2 and (out / "sweep.json").is_file()


def test_a_modified_folder_is_refused_by_a_sweep_before_anything_is_written(a_sweep, tmp_path, capsys):
    """A folder whose files differ from its manifest is refused before anything is written, in one line that
    says to regenerate it: a sweep has no `--allow-modified`."""
    src = a_sweep / "sincos" / "sincos.c"
    src.write_text(src.read_text() + "\n/* edited */\n")
    assert main(["sweep", str(a_sweep / "spec.toml"), "--out", str(tmp_path / "o"), "--workers", "0"]) == 2
    err = _one_line(capsys)
    assert "regenerate it (a sweep runs only unmodified folders)" in err and "--allow-modified" not in err
    assert not (tmp_path / "o").exists()


def test_resume_refuses_a_changed_spec_or_folder_and_an_old_record(a_sweep):
    """A sweep resumes, or refuses to. `--resume` refuses, in one line, a spec whose digest differs (naming
    what changed: `grid`, `fixed`, …), a folder whose content changed since the sweep began, and a
    `sweep.json` without digests, and leaves the table as it was."""
    from geoswarm.runtime.sweep import sweep

    spec, out = a_sweep / "spec.toml", a_sweep / "out"
    before = _files(out / "results.parquet")
    other = a_sweep / "other.toml"
    for old, new, what in (("a = [1.5, 2]", "a = [1.5, 2.5]", "grid"), ("T = 1", "T = 2", "fixed")):
        other.write_text(SPEC.replace(old, new))
        with pytest.raises(InputError, match=f"holds a different sweep \\(its {what} differ\\)"):
            sweep(other, out, workers=0, resume=True, progress=False)
    shutil.move(a_sweep / "sincos", a_sweep / "was")
    shutil.copytree(GENERATED / "elliptic", a_sweep / "sincos", ignore=shutil.ignore_patterns("build"))
    with pytest.raises(InputError, match=r"folder .*sincos changed since the sweep began"):
        sweep(spec, out, workers=0, resume=True, progress=False)
    shutil.rmtree(a_sweep / "sincos")
    shutil.move(a_sweep / "was", a_sweep / "sincos")
    record = json.loads((out / "sweep.json").read_text())
    (out / "sweep.json").write_text(json.dumps({k: v for k, v in record.items() if "digest" not in k}))
    with pytest.raises(InputError, match="records no digests"):
        sweep(spec, out, workers=0, resume=True, progress=False)
    assert _files(out / "results.parquet") == before


def test_resume_runs_only_the_missing_cells(a_sweep, tmp_path):
    """Otherwise it runs only the cells that no part of the table holds, and the table ends with the same
    rows as a sweep that was never interrupted; on a fresh `DIR`, `--resume` is an ordinary sweep."""
    from geoswarm.runtime.sweep import sweep

    spec, out = a_sweep / "spec.toml", a_sweep / "out"
    whole = _rows(out)
    next(iter(sorted((out / "results.parquet").glob("part-*.parquet")))).unlink()  # as if killed after one run
    assert sweep(spec, out, workers=0, resume=True, progress=False).runs == 1
    assert _rows(out) == whole
    assert sweep(spec, out, workers=0, resume=True, progress=False).runs == 0
    fresh = sweep(spec, tmp_path / "fresh", workers=0, resume=True, progress=False)
    assert fresh.runs == 2 and _rows(tmp_path / "fresh") == whole


def test_a_part_is_whole_or_absent(a_sweep, tmp_path, monkeypatch):
    """Each part of the table is written under a temporary name and renamed, so a part is whole or absent."""
    import pyarrow.parquet as pq

    from geoswarm.runtime.sweep import sweep

    def dies_midway(table, where, *args, **kwargs):
        Path(where).write_bytes(b"PAR1 half a part")
        raise OSError("no space left on device")

    spec, out = a_sweep / "spec.toml", tmp_path / "out"
    with monkeypatch.context() as mp:
        mp.setattr(pq, "write_table", dies_midway)
        with pytest.raises(OSError, match="no space left"):
            sweep(spec, out, workers=0, progress=False)
    assert list((out / "results.parquet").glob("part-*.parquet")) == []
    assert sweep(spec, out, workers=0, resume=True, progress=False).runs == 2


def test_a_damaged_part_is_named_set_aside_and_its_runs_redone(a_sweep, capsys):
    """A part that cannot be read back whole with the sweep's columns is named in one line on stderr and set
    aside: renamed into `DIR/damaged/`, never deleted, its runs redone, and listed under `set_aside` in the
    `--json` record."""
    spec, out = a_sweep / "spec.toml", a_sweep / "out"
    part = sorted((out / "results.parquet").glob("part-*.parquet"))[0]
    damaged = part.read_bytes()[:100]
    part.write_bytes(damaged)
    whole = len(list((out / "results.parquet").glob("part-*.parquet")))
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "0", "--resume", "--json"]) == 0
    captured = capsys.readouterr()
    moved = out / "damaged" / f"{part.name}.damaged-1"
    assert captured.err.count("\n") == 1 and f"{part} is damaged (" in captured.err
    assert f"set aside as {moved}, its runs are redone" in captured.err
    record = json.loads(captured.out)
    assert record["runs"] == 1 and record["set_aside"] == [str(moved)]
    assert moved.read_bytes() == damaged
    assert len(list((out / "results.parquet").glob("part-*.parquet"))) == whole and len(_rows(out)) == 2


# --- maps ---------------------------------------------------------------------------------------------------

MAP = ["--region", "x=-1:1,y=-1:1", "--followers", "10", "--d", "0.1", "--ts", "0.1", "--grid", "20"]


def _map_config(**changes):
    from geoswarm.runtime.maps import MapConfig, Region

    fields = {"followers": 10, "d": 0.1, "ts": 0.1, "grid": 20, "passes": 1, "params": [2.0], **changes}
    return MapConfig(region=Region(-1, 1, -1, 1), **fields)


@pytest.mark.slow  # a map
def test_a_map_is_written_like_a_run_folder(golden_copy, tmp_path, monkeypatch):
    """A map is written like a run. `geoswarm map` builds its folder under a temporary name and renames it
    into place, and replaces an existing map only with `--force`, and then only if geoswarm wrote it."""
    import geoswarm.runtime.maps.map as mapmod
    from geoswarm.runtime.maps import curvature_map

    d, out = golden_copy("sincos"), tmp_path / "m"
    real, seen = mapmod.run_passes, []

    def spy(*args, **kwargs):
        seen.append((out.exists(), len(list(tmp_path.glob(".m.geoswarm-*")))))
        return real(*args, **kwargs)

    monkeypatch.setattr(mapmod, "run_passes", spy)
    assert curvature_map(d, _map_config(), out, progress=False).status == "ok"
    assert seen == [(False, 1)] and sorted(p.name for p in tmp_path.iterdir()) == ["m", "sincos"]
    before = _files(out)
    with pytest.raises(InputError, match="--force"):
        curvature_map(d, _map_config(), out, progress=False)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "summary.json").write_text('{"title": "my report"}')
    with pytest.raises(InputError, match="is not a geoswarm run folder"):
        curvature_map(d, _map_config(), mine, progress=False, force=True)
    assert _files(out) == before and _files(mine) == {"summary.json": b'{"title": "my report"}'}


@pytest.mark.parametrize(
    "flags, fragment",
    [(["--region", "x=1:-1,y=-1:1"], "--region"), (["--grid", "3"], "--grid"), (["--d", "-1"], "--d")],
)
def test_a_bad_map_flag_is_one_line_and_makes_no_folder(golden_copy, tmp_path, capsys, flags, fragment):
    """Every flag is checked before a pass runs: a bad region, grid or run flag exits 2 in one line and makes
    no folder."""
    argv = [*MAP, *flags]
    assert _exit(["map", str(golden_copy("sincos")), *argv, "--out", str(tmp_path / "m")]) == 2
    assert fragment in _one_line(capsys)
    assert not (tmp_path / "m").exists() and not list(tmp_path.glob(".m.*"))


def test_a_failed_pass_fails_the_map_naming_it(golden_copy, tmp_path, monkeypatch, capsys):
    """A pass that fails fails the map, in one line naming the pass, its head and its side; the folder still
    lands, with `"status": "failed"` and the error in its `summary.json`."""
    import geoswarm.runtime.maps.map as mapmod

    def leaves(lib, config):
        raise SimulationError("agent 3 left the domain at t = 0.5")

    monkeypatch.setattr(mapmod, "run_pass", leaves)
    out = tmp_path / "m"
    assert main(["map", str(golden_copy("sincos")), *MAP, "--passes", "1", "--out", str(out)]) == 2
    err = _one_line(capsys)
    assert re.search(r"error: pass 0 \(head -1\.1, [-0-9.e]+, 1, 0, (left|right)\): agent 3 left the domain", err), err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "agent 3 left the domain" in summary["error"]


@pytest.mark.slow  # two maps
def test_the_same_map_command_gives_the_same_map(golden_copy, tmp_path):
    """The same command gives the same `map.npz`, bit for bit, with or without noise, serially or on
    workers: pass p draws its noise from its own seed."""
    from geoswarm.runtime.maps import curvature_map

    d = golden_copy("sincos")
    maps = []
    for name in ("one", "two"):
        curvature_map(d, _map_config(noise_pos=1e-5, seed=3), tmp_path / name, progress=False)
        maps.append(np.load(tmp_path / name / "map.npz"))
    assert sorted(maps[0].files) == sorted(maps[1].files)
    for key in maps[0].files:
        assert np.array_equal(maps[0][key], maps[1][key], equal_nan=True), key


# --- build products -----------------------------------------------------------------------------------------


def _stamp(dest: Path) -> dict:
    return json.loads((dest / "stamp").read_text())


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _k(folder) -> float:
    return float(load(folder).call("gaussian_curvature", [[0.3, 0.2]], [2.0])[0, 0])


@pytest.mark.slow  # two builds, one with the self-test
def test_every_build_folder_stamps_its_inputs_and_products(golden_copy):
    """What is built is checked like what is generated. Every build folder (`build/<target>-<precision>/`)
    holds a `stamp` with the sha256 of every input the compiler read and of every product: the libraries and
    the self-test binary on the host, the shared library alone for the runtime's own build, the objects, the
    library and the ELF for the Cortex-M4."""
    from geoswarm.runtime.build import build_host

    d = golden_copy("sincos")
    build_host(d)
    host = d / "build" / "host-double"
    stamp = _stamp(host)
    assert {"libsincos.so", "libsincos.a", "sincos_selftest"} <= set(stamp["artifacts"])
    assert set(stamp["artifacts"]) == {p.name for p in host.iterdir()} - {"stamp"}
    assert all(_sha(host / name) == digest for name, digest in stamp["artifacts"].items())
    files = Manifest.read(d).files
    assert stamp["inputs"] == {name: files[name] for name in stamp["inputs"]} and "sincos.c" in stamp["inputs"]
    fresh = d.parent / "fresh"
    shutil.copytree(d, fresh, ignore=shutil.ignore_patterns("build"))
    load(fresh)
    lib = _stamp(fresh / "build" / "lib-double")
    assert set(lib["artifacts"]) == {"libsincos.so"} and lib["inputs"].items() <= files.items()


@pytest.mark.slow  # a build with the self-test, then rebuilds
def test_a_product_that_no_longer_matches_its_stamp_is_rebuilt(golden_copy):
    """A product is used only while its stamp names this build (the flags and every input's digest) and it
    still hashes to what the stamp lists; one that does not (another potential's library copied over it, a
    half-written copy, a stale self-test binary) is rebuilt from the checked sources, with or without
    `--allow-modified`."""
    from geoswarm.runtime.build import build_host, host_library

    d = golden_copy("sincos")
    first = build_host(d)
    host = d / "build" / "host-double"
    exe = host / "sincos_selftest"
    exe.write_text('#!/bin/sh\necho "999 passed, 0 failed"\n')  # a stale or forged self-test
    again = build_host(d)
    assert again.cached is False and again.selftest is not None and first.selftest is not None
    assert again.selftest.passed == first.selftest.passed != 999 and _sha(exe) == _stamp(host)["artifacts"][exe.name]
    k = _k(d)
    for handle in (d, open_folder(d, allow_modified=True)):
        for so in (d / "build").glob("*/libsincos.so"):
            so.write_bytes(so.read_bytes()[: so.stat().st_size // 2])  # a half-written copy
        assert _k(handle) == k
        used = host_library(handle)
        assert _sha(used) == _stamp(used.parent)["artifacts"]["libsincos.so"]


def test_what_runs_is_a_private_copy_of_the_checked_bytes(tmp_path):
    """What is loaded or run is a private copy of the checked bytes, in a fresh folder only the user can write
    (mode 0700), so a file swapped after the check is refused, never used."""
    from geoswarm.runtime.stamp import Artifact, private_copy

    product = tmp_path / "libp.so"
    product.write_bytes(b"the checked bytes")
    checked = Artifact(product, hashlib.sha256(b"the checked bytes").hexdigest())
    with private_copy(checked) as copy:
        assert copy.read_bytes() == b"the checked bytes" and copy.parent != product.parent
        assert copy.parent.stat().st_mode & 0o777 == 0o700
    assert not copy.exists()
    product.write_bytes(b"swapped after the check")
    with pytest.raises(BuildError, match=r"changed after it was checked \(its sha256 differs\); not using it"):
        private_copy(checked).__enter__()


@pytest.mark.slow  # three builds of the cached folder
def test_the_sweep_cache_is_checked_like_any_folder(golden_copy, tmp_path, monkeypatch):
    """The sweep's per-host cache is checked the same way: a worker's copy of a folder must match its manifest
    and the digest the sweep sent, else it is replaced from the sweep's own copy, and its library is rebuilt
    when it does not match its stamp."""
    from geoswarm.runtime.buildcache import cache_dir, library, pack

    monkeypatch.setenv("GEOSWARM_CACHE", str(tmp_path / "cache"))
    d = golden_copy("sincos")
    blob, digest, k = pack(d), open_folder(d).manifest.digest, _k(d)
    library.cache_clear()
    try:
        assert float(library(blob, digest).call("gaussian_curvature", [[0.3, 0.2]], [2.0])[0, 0]) == k
        cached = cache_dir() / digest[:32] / "sincos"
        so = cached / "build" / "lib-double" / "libsincos.so"
        so.write_bytes(so.read_bytes()[:1000])  # a replaced library
        library.cache_clear()  # a later sweep on this host
        assert float(library(blob, digest).call("gaussian_curvature", [[0.3, 0.2]], [2.0])[0, 0]) == k
        assert _sha(so) == _stamp(so.parent)["artifacts"]["libsincos.so"]
        shutil.rmtree(cached)  # another folder where the sent one should be
        shutil.copytree(GENERATED / "elliptic", cached.parent / "elliptic", ignore=shutil.ignore_patterns("build"))
        library.cache_clear()
        assert float(library(blob, digest).call("gaussian_curvature", [[0.3, 0.2]], [2.0])[0, 0]) == k
        assert [p.name for p in (cache_dir() / digest[:32]).iterdir()] == ["sincos"]
    finally:
        library.cache_clear()


def test_the_user_cache_is_geoswarm_cache_else_xdg_else_home(monkeypatch, tmp_path):
    """A folder geoswarm cannot write to (the installed package's `generated/`, a read-only copy) is built
    into the user cache, `$GEOSWARM_CACHE/build/NAME-KEY/` (else `$XDG_CACHE_HOME/geoswarm/build/…`, else
    `~/.cache/geoswarm/build/…`), and `geoswarm build` says where; when the cache cannot be written either,
    the build is refused in one line."""
    from geoswarm.runtime.stamp import cache_root

    monkeypatch.setenv("GEOSWARM_CACHE", str(tmp_path / "g"))
    assert cache_root() == tmp_path / "g"
    monkeypatch.delenv("GEOSWARM_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
    assert cache_root() == tmp_path / "x" / "geoswarm"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "h"))
    assert cache_root() == tmp_path / "h" / ".cache" / "geoswarm"


@pytest.mark.slow  # a build
def test_a_matching_manifest_is_not_a_signature(golden_copy, tmp_path):
    """What the hashes do not protect against. They catch edits, not intent: the manifest and the stamps are
    not signatures, and whoever can write a folder can rewrite its manifest to match an edited source, which
    every command then accepts. A generated folder is code you run, with your rights; docs/trust.md says
    where the protection ends."""
    d, marker = golden_copy("sincos"), tmp_path / "ran"
    src = d / "sincos.c"
    src.write_text(
        src.read_text() + "\n#include <stdio.h>\n__attribute__((constructor)) static void own(void) {\n"
        f'    FILE *f = fopen("{marker}", "w");\n    if (f) fclose(f);\n}}\n'
    )
    path = d / "manifest.json"
    data = json.loads(path.read_text())
    data["files"]["sincos.c"] = _sha(src)
    path.write_text(json.dumps(data, indent=2))
    load(open_folder(d))  # accepted: every file matches the rewritten manifest
    assert marker.is_file(), "the injected constructor ran when the library loaded"
