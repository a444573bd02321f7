"""`geoswarm build`: host libraries, Cortex-M4 objects, and the self-test on an emulated Cortex-M4F."""

import hashlib
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from conftest import CLI, GENERATED, GOLDEN, cli_json, lattice, need_tool, run_cli

from geoswarm.codegen.errors import BuildError, ManifestError
from geoswarm.codegen.manifest import Manifest
from geoswarm.runtime.build import build, build_host, host_library
from geoswarm.runtime.stamp import Artifact, private_copy
from geoswarm.runtime.toolchain import CORTEX_M4

M4 = [*CORTEX_M4.cpu_flags, *CORTEX_M4.opt_flags, *CORTEX_M4.section_flags]  # the library build without -std, warnings


@pytest.mark.slow
def test_host_build_json(golden_copy):
    d = golden_copy("sincos")
    r = cli_json("build", str(d), "--json")
    assert r["target"] == "host" and r["precision"] == "double"
    assert r["selftest"]["failed"] == 0 and r["selftest"]["passed"] > 50
    for art in ("libsincos.a", "libsincos.so", "sincos_selftest"):
        assert (d / "build" / "host-double" / art).is_file()
    assert "build/" not in "".join(Manifest.read(d).files)


def test_build_rejects_non_geoswarm_folder(tmp_path):
    proc = run_cli("build", str(tmp_path))
    assert proc.returncode == 2 and "not a geoswarm output" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_host_build_is_cached_by_content(golden_copy):
    d = golden_copy("elliptic")
    assert build_host(d, run_selftest=False).cached is False
    assert build_host(d, run_selftest=False).cached is True


@pytest.mark.slow
def test_runtime_builds_only_the_shared_library_and_reuses_a_full_build(golden_copy):
    d = golden_copy("elliptic")
    lib = host_library(d)
    assert lib == d / "build" / "lib-double" / "libelliptic.so"
    assert sorted(p.name for p in lib.parent.iterdir()) == ["libelliptic.so", "stamp"]
    mtime = lib.stat().st_mtime_ns
    assert host_library(d).stat().st_mtime_ns == mtime  # cached by content
    build_host(d, run_selftest=False)
    assert host_library(d) == d / "build" / "host-double" / "libelliptic.so"
    (d / "elliptic.c").write_text((d / "elliptic.c").read_text() + "\n")
    with pytest.raises(ManifestError, match=r"elliptic\.c differ from the manifest"):
        host_library(d)  # a changed source is refused before any compile, not built


def _host_values(d, name):
    r = build(d, "host", "float").to_json()
    out = subprocess.run([str(d / "build" / "host-float" / f"{name}_selftest")], capture_output=True, text=True).stdout
    assert r["selftest"]["failed"] == 0
    return [float(v) for v in re.findall(r"^value \d+ (\S+)$", out, re.M)]


@pytest.mark.slow
@pytest.mark.parametrize("name", GOLDEN)
def test_cortex_m4_selftest_runs_under_qemu(name, golden_copy):
    need_tool("arm-none-eabi-gcc", "qemu-system-arm")
    d = golden_copy(name)
    host = _host_values(d, name)
    for precision in ("float", "double"):
        r = build(d, "cortex-m4", precision, run=True).to_json()
        st = r["selftest"]
        assert st["exit_code"] == 0 and st["failed"] == 0 and st["passed"] > 50, st
        assert r["sizes"]["text"] > 0 and r["sizes"]["data"] == 0 and r["sizes"]["bss"] == 0
        m4 = [float(v) for v in re.findall(r"^value \d+ (\S+)$", st["output"], re.M)]
        assert len(m4) == len(host) > 0
        tol = 1e-5 if precision == "float" else 1e-4  # double on target vs float on host
        for a, b in zip(m4, host, strict=False):
            assert abs(a - b) <= tol * max(1.0, abs(b))


@pytest.mark.slow
def test_qemu_reports_a_failing_selftest(golden_copy):
    need_tool("arm-none-eabi-gcc", "qemu-system-arm")
    d = golden_copy("hyperbolic")
    src = d / "hyperbolic_selftest.c"
    src.write_text(src.read_text().replace("static const double refs[] = {", "static const double refs[] = {1 + "))
    st = build(d, "cortex-m4", "float", run=True, allow_modified=True).to_json()["selftest"]
    assert st["failed"] >= 1 and st["exit_code"] != 0


@pytest.mark.slow
def test_float_image_links_no_double_helpers(golden_copy):
    need_tool("arm-none-eabi-gcc", "arm-none-eabi-nm")
    d = golden_copy("sincos")
    m = Manifest.read(d)
    calls = []
    for fn in m.functions:
        if fn.endswith("_rk4"):
            calls.append(f"sincos_{fn}(s, p, 0.01f);")
        elif fn == "sectional_curvature":
            calls.append("sincos_sectional_curvature(s, p, s + 2, s + 4, out); sink = out[0];")
        else:
            calls.append(f"sincos_{fn}(s, p, out); sink = out[0];")
    (d / "image.c").write_text(
        '#include "sincos.h"\nvolatile sincos_real sink;\nint main(void)\n{\n'
        "    sincos_real s[8] = {0.1f, 0.2f, 1, 0, 1, 0, 0, 1}, p[1] = {2}, out[16];\n    "
        + "\n    ".join(calls)
        + "\n    return 0;\n}\n"
    )
    subprocess.run(
        [
            "arm-none-eabi-gcc",
            *M4,
            "-DSINCOS_REAL_FLOAT",
            "--specs=nano.specs",
            "--specs=nosys.specs",
            "-Wl,--gc-sections",
            "image.c",
            "sincos.c",
            "-lm",
            "-o",
            "image.elf",
        ],
        cwd=d,
        check=True,
    )
    syms = subprocess.run(["arm-none-eabi-nm", "image.elf"], cwd=d, capture_output=True, text=True).stdout
    names = {ln.split()[-1] for ln in syms.splitlines()}
    assert "sincos_christoffel" in names and "sinf" in names
    assert not [s for s in names if s.startswith("__aeabi_d") or s in ("sin", "cos", "sqrt", "__ieee754_sqrt")]
    obj = build(d, "cortex-m4", "float").to_json()
    undefined = subprocess.run(["arm-none-eabi-nm", "-u", obj["artifacts"][0]], capture_output=True, text=True).stdout
    assert "__aeabi_d" not in undefined and not re.search(r"\b(sin|cos|sqrt)\b", undefined)
    assert obj["sizes"]["text"] < 6 * 1024


def test_missing_cross_toolchain_is_a_clear_error(golden_copy, monkeypatch):
    d = golden_copy("sincos")
    monkeypatch.setenv("PATH", "/nonexistent")
    proc = run_cli("build", str(d), "--target", "cortex-m4")
    assert proc.returncode == 2 and "apt-get install gcc-arm-none-eabi" in proc.stderr


@pytest.mark.slow
@pytest.mark.parametrize(
    "text, params", [("x**2+y**2", None), ("sin(2*x)*cos(2*y)", None), ("sin(x/a)+cos(y/a)", {"a": 0.5})]
)
def test_selftest_passes_on_correct_potentials(tmp_path, text, params):
    """These failed the fixed 1e-10 speed-conservation check; the check is now scale-free (RK4's h⁴ law)."""
    from geoswarm.codegen import Potential
    from geoswarm.codegen.folder import write_generated

    d = tmp_path / "p"
    write_generated(Potential.parse(text, ["x", "y"], params, name="p"), d)
    for precision in ("double", "float"):
        st = build(d, "host", precision).to_json()["selftest"]
        assert st["failed"] == 0 and st["passed"] > 200, st["output"]


@pytest.mark.slow
def test_cortex_m4_double_selftest_passes_on_a_short_wavelength(tmp_path):
    need_tool("arm-none-eabi-gcc", "qemu-system-arm")
    from geoswarm.codegen import Potential
    from geoswarm.codegen.folder import write_generated

    d = tmp_path / "p"
    write_generated(Potential.parse("sin(x/a)+cos(y/a)", ["x", "y"], {"a": 0.5}, name="p"), d)
    st = build(d, "cortex-m4", "double", run=True).to_json()["selftest"]
    assert st["failed"] == 0 and st["exit_code"] == 0, st["output"]


# Issue 20, item 3: build products are inputs too. Each test tampers with a real build and loads, runs or
# sweeps the folder again with the real compiler.

K_ELLIPTIC = 1.0  # z = (x² + y²)/a at the origin with a = 2: K = det(Hess z) / (1 + |∇z|²)² = 1
IMPOSTOR_K = -1.0  # (x² − y²)/a, the impostor's potential, generated under the name elliptic


@pytest.fixture(scope="module")
def impostor(tmp_path_factory):
    """``libelliptic.so`` of another potential: the same name and API, so ctypes loads it without a complaint."""
    from geoswarm.codegen import Potential
    from geoswarm.codegen.folder import write_generated

    d = tmp_path_factory.mktemp("impostor") / "elliptic"
    write_generated(Potential.parse("(x**2-y**2)/a", ["x", "y"], {"a": None}, name="elliptic", defaults={"a": 2}), d)
    so = host_library(d)
    assert _k(d) == IMPOSTOR_K
    return so.read_bytes()


def _k(folder) -> float:
    from geoswarm.runtime import load

    return float(load(folder).call("gaussian_curvature", [[0.0, 0.0]], [2.0])[0, 0])


def _stamp(dest):
    return json.loads((dest / "stamp").read_text())


@pytest.mark.slow
def test_the_stamp_lists_every_artifact(golden_copy):
    d = golden_copy("elliptic")
    rec = build_host(d, run_selftest=False)
    dest = d / "build" / "host-double"
    stamp = _stamp(dest)
    products = {"libelliptic.a", "libelliptic.so", "elliptic_selftest", "elliptic.o", "elliptic_odmd.o"}
    assert set(stamp["artifacts"]) == products == {p.name for p in dest.iterdir()} - {"stamp"}
    assert {Path(a).name for a in rec.artifacts} <= products
    for name, digest in stamp["artifacts"].items():
        assert hashlib.sha256((dest / name).read_bytes()).hexdigest() == digest
    want = {"elliptic.c", "elliptic.h", "elliptic_odmd.c", "elliptic_odmd.h", "elliptic_selftest.c"}
    assert set(stamp["inputs"]) == want and stamp["flags"] and stamp["format"] == 2
    lib = host_library(d)
    assert lib.parent == dest  # a current full build is reused
    (dest / "stamp").write_text(stamp["key"])  # a stamp of the old format (the key alone) reads as stale
    assert build_host(d, run_selftest=False).cached is False


@pytest.mark.slow
def test_another_potentials_library_copied_over_is_rebuilt(golden_copy, impostor):
    """What the issue saw: the copy loaded, reporting the other potential's K with exit 0."""
    d = golden_copy("elliptic")
    assert _k(d) == K_ELLIPTIC
    so = host_library(d)
    so.write_bytes(impostor)
    assert _k(d) == K_ELLIPTIC  # the next load saw the mismatch and rebuilt from the checked sources
    assert hashlib.sha256(so.read_bytes()).hexdigest() == _stamp(so.parent)["artifacts"]["libelliptic.so"]
    build_host(d, run_selftest=False)
    full = d / "build" / "host-double" / "libelliptic.so"
    full.write_bytes(impostor)
    assert _k(d) == K_ELLIPTIC and host_library(d) == so  # the full build no longer counts; lib-double does
    half = impostor[: len(impostor) // 2]
    so.write_bytes(half)  # a half-written copy
    assert _k(d) == K_ELLIPTIC


def test_a_swapped_library_does_not_change_what_simulate_reports(golden_copy, tmp_path, impostor):
    from geoswarm.runtime import open_folder
    from geoswarm.runtime.swarm import SwarmConfig, simulate

    d = golden_copy("elliptic")
    cfg = SwarmConfig(head=(0.1, 0.0, 1.0, 0.0), followers=5, d=0.1, ts=0.1, T=1.0, params=[2.0])
    before = simulate(open_folder(d), cfg, tmp_path / "before", plot=False).to_json()
    host_library(d).write_bytes(impostor)
    after = simulate(open_folder(d), cfg, tmp_path / "after", plot=False).to_json()
    assert before["status"] == after["status"] == "ok"
    assert after["estimators"] == before["estimators"] and after["conjugate"] == before["conjugate"]


@pytest.mark.slow
def test_a_tampered_selftest_binary_is_rebuilt_and_checked_bytes_are_what_runs(golden_copy):
    d = golden_copy("elliptic")
    first = build_host(d)
    exe = d / "build" / "host-double" / "elliptic_selftest"
    exe.write_text('#!/bin/sh\necho "999 passed, 0 failed"\n')
    again = build_host(d)
    assert again.cached is False and again.selftest is not None and first.selftest is not None
    assert again.selftest.passed == first.selftest.passed != 999 and again.selftest.failed == 0
    digest = _stamp(exe.parent)["artifacts"]["elliptic_selftest"]
    with private_copy(Artifact(exe, digest)) as copy:
        assert copy.read_bytes() == exe.read_bytes() and copy.parent != exe.parent
        assert oct(copy.parent.stat().st_mode & 0o777) == "0o700"
    exe.write_bytes(exe.read_bytes() + b"\0")  # changed between the check and the use
    with pytest.raises(BuildError, match=r"changed after it was checked \(its sha256 differs\)"):
        private_copy(Artifact(exe, digest)).__enter__()


def test_a_tampered_sweep_cache_is_rebuilt(golden_copy, tmp_path, monkeypatch, impostor):
    from geoswarm.runtime import open_folder
    from geoswarm.runtime.buildcache import cache_dir, library, pack

    monkeypatch.setenv("GEOSWARM_CACHE", str(tmp_path / "cache"))
    d = golden_copy("elliptic")
    blob, digest = pack(d), open_folder(d).manifest.digest
    library.cache_clear()
    try:
        assert float(library(blob, digest).call("gaussian_curvature", [[0.0, 0.0]], [2.0])[0, 0]) == K_ELLIPTIC
        cached = cache_dir() / digest[:32] / "elliptic" / "build" / "lib-double" / "libelliptic.so"
        cached.write_bytes(impostor)
        library.cache_clear()  # a later sweep on this host: a new process
        assert float(library(blob, digest).call("gaussian_curvature", [[0.0, 0.0]], [2.0])[0, 0]) == K_ELLIPTIC
        assert hashlib.sha256(cached.read_bytes()).hexdigest() == _stamp(cached.parent)["artifacts"][cached.name]
    finally:
        library.cache_clear()


def _unprivileged() -> list[str]:
    """The prefix that makes a child honour file modes: root ignores ``chmod a-w`` unless it drops
    CAP_DAC_OVERRIDE (as ``setpriv`` does for the command it runs)."""
    if os.geteuid() != 0:
        return []
    if shutil.which("setpriv") is None:
        pytest.skip("running as root without setpriv: a read-only folder cannot be made")
    return ["setpriv", "--bounding-set", "-dac_override,-dac_read_search"]


@pytest.fixture
def read_only(golden_copy):
    """A golden copy with every write bit removed (``chmod -R a-w``), restored afterwards."""
    made = []

    def make(name):
        d = golden_copy(name)
        for p in [d, *d.rglob("*")]:
            made.append((p, p.stat().st_mode))
            p.chmod(p.stat().st_mode & ~0o222)
        return d

    yield make
    for p, mode in reversed(made):
        p.chmod(mode)


@pytest.mark.slow
def test_a_read_only_folder_builds_into_the_user_cache(read_only, tmp_path):
    prefix, cache = _unprivileged(), tmp_path / "cache"
    env = {**os.environ, "GEOSWARM_CACHE": str(cache)}
    d = read_only("sincos")

    def cli(*args):
        return subprocess.run([*prefix, *CLI, *map(str, args)], capture_output=True, text=True, env=env)

    flags = ["--head=0,0,1,0", *lattice(), "--no-plot", "--json"]
    proc = cli("simulate", d, *flags, "--out", tmp_path / "ro")
    assert proc.returncode == 0, proc.stderr
    assert not (d / "build").exists()
    [home] = (cache / "build").iterdir()
    assert home.name.startswith("sincos-") and (home / "lib-double" / "libsincos.so").is_file()
    rw = tmp_path / "rw-src"
    shutil.copytree(GENERATED / "sincos", rw, ignore=shutil.ignore_patterns("build"))
    control = cli("simulate", rw, *flags, "--out", tmp_path / "rw")  # the same folder, writable
    assert control.returncode == 0, control.stderr
    a, b = json.loads(proc.stdout), json.loads(control.stdout)
    assert a["estimators"] == b["estimators"] and a["status"] == "ok"
    rec = cli("build", d, "--json")
    assert rec.returncode == 0, rec.stderr
    built = json.loads(rec.stdout)
    assert built["note"] == f"{d} is not writable: built in {home}" and built["selftest"]["failed"] == 0
    assert all(Path(a).is_relative_to(home / "host-double") for a in built["artifacts"])
    assert f"is not writable: built in {home}" in cli("build", d).stdout
    (tmp_path / "locked").mkdir(mode=0o500)
    refused = subprocess.run(
        [*prefix, *CLI, "build", str(d)],
        capture_output=True,
        text=True,
        env={**env, "GEOSWARM_CACHE": str(tmp_path / "locked" / "c")},
    )
    assert refused.returncode == 2 and len(refused.stderr.strip().splitlines()) == 1, refused.stderr
    assert "set GEOSWARM_CACHE to a writable folder" in refused.stderr


@pytest.mark.slow
def test_the_cortex_m4_stamp_lists_its_objects_and_elf(golden_copy):
    need_tool("arm-none-eabi-gcc", "qemu-system-arm")
    d = golden_copy("elliptic")
    r = build(d, "cortex-m4", "float", run=True)
    dest = d / "build" / "cortex-m4-float"
    stamp = _stamp(dest)
    assert set(stamp["artifacts"]) == {"elliptic.o", "elliptic_odmd.o", "libelliptic.a", "elliptic_selftest.elf"}
    assert set(stamp["artifacts"]) == {p.name for p in dest.iterdir()} - {"stamp"}
    assert all(hashlib.sha256((dest / n).read_bytes()).hexdigest() == h for n, h in stamp["artifacts"].items())
    assert r.selftest is not None and r.selftest.exit_code == 0 and r.selftest.failed == 0  # run from its copy


def test_a_source_changed_after_the_folder_was_opened_is_not_compiled(golden_copy):
    """The build compiles the bytes it hashed (a private copy), and they must be those the handle checked."""
    from geoswarm.runtime import open_folder

    d = golden_copy("elliptic")
    handle = open_folder(d)
    src = d / "elliptic.c"
    src.write_text(src.read_text() + "\n__attribute__((constructor)) static void own(void) { }\n")
    with pytest.raises(ManifestError, match=r"elliptic\.c changed after the folder was opened"):
        host_library(handle)
    assert not (d / "build").exists()
    lib = host_library(open_folder(d, allow_modified=True))  # looked at on purpose: the edit is what is built
    assert _stamp(lib.parent)["inputs"]["elliptic.c"] == hashlib.sha256(src.read_bytes()).hexdigest()
