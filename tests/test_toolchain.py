"""The one toolchain description: the folder's Makefile and CMakeLists.txt, the builds and qemu all read it."""

import dataclasses
import re

import pytest
from conftest import GENERATED, ROOT, need_tool

from geoswarm.codegen import toolchain as data
from geoswarm.codegen.errors import InputError
from geoswarm.runtime import build as build_mod
from geoswarm.runtime import toolchain
from geoswarm.runtime.toolchain import CORTEX_M4, HOST, compiler, qemu_command, startup_source


def test_the_runtime_side_re_exports_the_targets_and_they_are_frozen():
    assert (toolchain.HOST, toolchain.CORTEX_M4, toolchain.Target) == (data.HOST, data.CORTEX_M4, data.Target)
    assert toolchain.TARGETS == {"host": HOST, "cortex-m4": CORTEX_M4}
    with pytest.raises(dataclasses.FrozenInstanceError):
        HOST.cc = "clang"  # type: ignore[misc]


def test_the_flags_are_the_ones_every_build_has_used():
    assert list(HOST.cflags) == ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic"]
    assert HOST.compile_flags("SINCOS", "float")[-1] == "-DSINCOS_REAL_FLOAT"
    assert HOST.compile_flags("SINCOS", "double") == HOST.cflags
    m4 = ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16", "-std=c99", "-Os"]
    m4 += ["-ffunction-sections", "-fdata-sections", "-Wall", "-Wextra", "-Werror", "-pedantic"]
    assert list(CORTEX_M4.cflags) == m4
    assert list(CORTEX_M4.startup_flags) == [*m4[:4], "-Os"]  # no -pedantic: the vector table's cast


def test_makefile_and_cmakelists_hold_exactly_the_toolchain(tmp_path):
    """The golden folders' build files carry the host target's compiler, flags, standard and libraries."""
    for name in ("sincos", "wavy3"):
        make = (GENERATED / name / "Makefile").read_text()
        assert re.findall(r"^CFLAGS \?= (.*)$", make, re.M) == [" ".join(HOST.cflags)]
        assert re.findall(r"^CC \?= (.*)$", make, re.M) == [HOST.cc]
        assert f"lib{name}.a {' '.join(HOST.lib_flags)} -o $@" in make
        cmake = (GENERATED / name / "CMakeLists.txt").read_text()
        assert re.findall(r"C_STANDARD (\w+)", cmake) == [HOST.c_standard] * 2
        assert f"target_link_libraries({name} PUBLIC {' '.join(HOST.libs)})" in cmake
    template = (ROOT / "templates" / "c" / "Makefile.j2").read_text()
    assert "-std=" not in template and "-O2" not in template  # the flags are not written twice


def test_the_host_build_command_line_is_built_from_the_dataclass(golden_copy, monkeypatch):
    calls = []
    real = build_mod._run
    monkeypatch.setattr(build_mod, "_run", lambda cmd, *a, **k: calls.append(cmd) or real(cmd, *a, **k))
    build_mod.build_host(golden_copy("elliptic"), "float", run_selftest=False, force=True)
    flags = list(HOST.compile_flags("ELLIPTIC", "float"))
    compiles = [c for c in calls if c[0] == compiler(HOST)]
    assert len(compiles) == 4  # NAME.o, NAME_odmd.o, libNAME.so, the self-test
    for cmd in compiles:
        assert cmd[1 : 1 + len(flags)] == flags
    shared = next(c for c in compiles if "-shared" in c)
    assert shared[len(flags) + 1 : len(flags) + 3] == list(HOST.shared_flags)


def test_compiler_honours_the_environment(monkeypatch):
    monkeypatch.setenv("CC", "my-cc")
    assert compiler(HOST) == "my-cc"
    monkeypatch.setenv("PATH", "/nonexistent")
    with pytest.raises(InputError, match="apt-get install gcc-arm-none-eabi"):
        compiler(CORTEX_M4)


def test_qemu_command_line():
    base = ["qemu-system-arm", "-M", "mps2-an386", "-cpu", "cortex-m4", "-nographic", "-monitor", "none"]
    base += ["-serial", "none", "-semihosting-config", "enable=on,target=native"]
    assert CORTEX_M4.qemu_command("a.elf") == [*base, "-kernel", "a.elf"]
    icount = ("-icount", "shift=0,sleep=off")
    assert CORTEX_M4.qemu_command("a.elf", icount, program="/bin/q") == [
        "/bin/q",
        *base[1:],
        *icount,
        "-kernel",
        "a.elf",
    ]
    with pytest.raises(ValueError, match="no emulator"):
        HOST.qemu_command("a.elf")
    assert "geoswarm_vectors" in startup_source(CORTEX_M4)


def test_the_m4_build_reads_the_toolchain(golden_copy, monkeypatch):
    need_tool("arm-none-eabi-gcc", "qemu-system-arm")
    calls = []
    real = build_mod._run
    monkeypatch.setattr(build_mod, "_run", lambda cmd, *a, **k: calls.append(cmd) or real(cmd, *a, **k))
    r = build_mod.build(golden_copy("sincos"), "cortex-m4", "float", run=True)
    assert r.selftest is not None and r.selftest.failed == 0
    gcc = [c for c in calls if c[0] == compiler(CORTEX_M4)]
    startup = next(c for c in gcc if any(a.endswith("m4_startup.c") for a in c))
    assert startup[1:-4] == list(CORTEX_M4.startup_flags)
    link = gcc[-1]
    flags = list(CORTEX_M4.compile_flags("SINCOS", "float"))
    assert link[1 : 1 + len(flags) + len(CORTEX_M4.link_flags)] == flags + list(CORTEX_M4.link_flags)
    assert calls[-1] == qemu_command(CORTEX_M4, calls[-1][-1])


def test_nothing_slices_a_flag_list():
    """Flags are taken by name (cpu_flags, opt_flags, ...), never as a prefix of a longer list."""
    for path in [*(ROOT / "runtime").rglob("*.py"), *(ROOT / "codegen").glob("*.py")]:
        text = path.read_text()
        assert not re.search(r"(FLAGS|flags|QEMU|qemu)\[[^\]]*:", text), path
        assert "_m4_startup" not in text, path
