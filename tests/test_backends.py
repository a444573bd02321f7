"""Backends take a generated folder as untrusted input: a lying manifest, edited files or wrong shapes are errors."""

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import lattice, run_cli

from geoswarm.codegen.errors import InputError, ManifestError
from geoswarm.runtime.backends import CasadiLibrary, CLibrary, load


def _rewrite_manifest(folder, **changes):
    path = folder / "manifest.json"
    data = json.loads(path.read_text())
    for key, value in changes.items():
        data[key] = value(data[key]) if callable(value) else value
    path.write_text(json.dumps(data, indent=2))


@pytest.mark.slow
def test_library_sizes_its_buffers_from_its_own_declaration(golden_copy):
    lib = CLibrary(golden_copy("sincos"))
    assert lib.lengths["christoffel"] == 8 and lib.lengths["riemann"] == 16 and lib.lengths["jacobi_rk4"] == 8


@pytest.mark.slow
@pytest.mark.parametrize("fn, lie", [("christoffel", 800), ("riemann", 2), ("metric", 1)])
def test_a_manifest_lying_about_output_sizes_is_refused(golden_copy, fn, lie):
    d = golden_copy("sincos")
    # the kernel's length follows, so that the manifest is consistent in itself and only the library disagrees
    _rewrite_manifest(d, functions=lambda f: {**f, fn: lie, "kernel": f["kernel"] - f[fn] + lie})
    with pytest.raises(ManifestError, match=f"the manifest says {fn}_len = {lie} but the compiled library says"):
        CLibrary(d)


@pytest.mark.slow
def test_a_lie_does_not_crash_the_process(golden_copy, tmp_path):
    """What segfaulted before: a call through a folder whose manifest lies about sizes, and simulate on it."""
    d = golden_copy("sincos")
    _rewrite_manifest(d, functions=lambda f: {**f, "christoffel": 1, "jacobi_rk4": 2, "kernel": f["kernel"] - 7})
    code = f"from geoswarm.runtime import load\nload({str(d)!r}).call('christoffel', [[0.1, 0.2]], [2.0])"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 1 and "ManifestError" in proc.stderr
    sim = run_cli("simulate", str(d), "--head=0,0,1,0", *lattice(), "--out", str(tmp_path / "r"))
    assert sim.returncode == 2 and "Traceback" not in sim.stderr and "compiled library says" in sim.stderr


@pytest.mark.slow
def test_an_edited_source_is_refused_before_it_is_compiled(golden_copy):
    d = golden_copy("sincos")
    src = d / "sincos.c"
    src.write_text(src.read_text() + "\n__attribute__((constructor)) static void own(void) { }\n")
    with pytest.raises(ManifestError, match=r"was modified after it was generated \(sincos\.c differ"):
        load(d)
    assert not (d / "build").exists(), "nothing was compiled"
    assert load(d, allow_modified=True).call("gaussian_curvature", [[0.1, 0.2]], [2.0]).shape == (1, 1)


def test_edited_casadi_files_and_unlisted_sources_are_refused(golden_copy):
    d = golden_copy("sincos")
    (d / "casadi" / "metric.casadi").write_bytes(b"not casadi")
    with pytest.raises(ManifestError, match=r"casadi/metric\.casadi"):
        CasadiLibrary(d)
    d2 = golden_copy("elliptic")
    _rewrite_manifest(d2, files=lambda f: {k: v for k, v in f.items() if k != "elliptic.c"})
    with pytest.raises(ManifestError, match=r"does not list elliptic\.c"):
        load(d2, allow_modified=True)


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["c", "casadi"])
def test_wrong_shapes_are_errors_not_crashes(golden_copy, backend):
    lib = load(golden_copy("sincos"), backend)
    with pytest.raises(InputError, match="sectional_curvature takes"):
        lib.call("sectional_curvature", [[0.1, 0.2]], [2.0])
    with pytest.raises(InputError, match=r"x must have shape \(rows, 2\), got \(2, 3\)"):
        lib.call("metric", np.zeros((2, 3)), [2.0])
    with pytest.raises(InputError, match="same number of rows"):
        lib.call("sectional_curvature", np.zeros((3, 2)), [2.0], np.ones((2, 2)), np.ones((3, 2)))
    with pytest.raises(InputError, match="has no function 'nope'"):
        lib.call("nope", [[0.1, 0.2]], [2.0])
    with pytest.raises(InputError, match=r"states must have shape \(rows, 4\)"):
        lib.step("geodesic_rk4", np.zeros((1, 3)), [2.0], 0.01)
    with pytest.raises(InputError, match="runtime parameter"):
        lib.call("metric", [[0.1, 0.2]], [2.0, 3.0])
    one_row = lib.call("metric", [0.1, 0.2], [2.0])
    assert one_row.shape == (1, 4)


def test_a_casadi_file_changed_after_the_folder_was_opened_is_not_loaded(golden_copy):
    """The CasADi backend loads a private copy of bytes that hash to the manifest's sha256, not the path."""
    from geoswarm.codegen.errors import BuildError
    from geoswarm.runtime import open_folder

    d = golden_copy("sincos")
    handle = open_folder(d)
    assert CasadiLibrary(handle).call("gaussian_curvature", [[0.1, 0.2]], [2.0]).shape == (1, 1)
    other = golden_copy("elliptic") / "casadi" / "metric.casadi"
    (d / "casadi" / "metric.casadi").write_bytes(other.read_bytes())  # a valid function, of another potential
    with pytest.raises(BuildError, match=r"metric\.casadi changed after it was checked"):
        CasadiLibrary(handle)
