"""`geoswarm build`: host libraries, Cortex-M4 objects, and the self-test on an emulated Cortex-M4F."""

import re
import subprocess

import pytest
from conftest import GOLDEN, cli_json, need_tool, run_cli

from geoswarm.codegen.errors import ManifestError
from geoswarm.codegen.manifest import Manifest
from geoswarm.runtime.build import build, build_host, host_library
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
