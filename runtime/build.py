"""Compile a generated folder for the host or a Cortex-M4 into ``DIR/build/`` (docs/generated_folder.md)."""

from __future__ import annotations

import hashlib
import re
import subprocess
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from geoswarm.codegen.atomic import atomic_output
from geoswarm.codegen.errors import BuildError, InputError
from geoswarm.runtime.folder import Folder, open_folder

from .toolchain import CORTEX_M4, HOST, compiler, qemu_command, startup_source, tool

SELFTEST_LINE = re.compile(r"^(\d+) passed, (\d+) failed$", re.M)


def _run(cmd: list[str], timeout: float = 300, check: bool = True) -> subprocess.CompletedProcess[str]:
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except FileNotFoundError:
        raise InputError(f"{cmd[0]} not found") from None
    except subprocess.TimeoutExpired:
        raise BuildError(f"{cmd[0]} timed out after {timeout:.0f} s") from None
    if check and proc.returncode != 0:
        first = next((ln for ln in proc.stderr.splitlines() if "error" in ln), proc.stderr.strip()[:300])
        raise BuildError(f"{' '.join(cmd[:2])} failed: {first}")
    return proc


def _stamp(folder: Path, name: str, flags: list[str]) -> str:
    h = hashlib.sha256(" ".join(flags).encode())
    for f in (*_sources(folder, name), f"{name}.h", f"{name}_selftest.c"):
        h.update((folder / f).read_bytes())
    return h.hexdigest()


def _host_flags(name: str, precision: str) -> list[str]:
    return list(HOST.compile_flags(name.upper(), precision))


def _sources(folder: Path, name: str) -> list[str]:
    """The library's C sources: NAME.c and, in folders generated since the DMD issue, NAME_odmd.c."""
    return [f for f in (f"{name}.c", f"{name}_odmd.c") if (folder / f).is_file()]


def _compile_lib(cc: str, flags: list[str], folder: Path, name: str, tmp: Path, ar: str) -> list[Path]:
    objs = []
    for src in _sources(folder, name):
        obj = tmp / (Path(src).stem + ".o")
        _run([cc, *flags, "-c", str((folder / src).resolve()), "-o", str(obj)])
        objs.append(obj)
    _run([ar, "rcs", str(tmp / f"lib{name}.a"), *map(str, objs)])
    return objs


@dataclass(frozen=True)
class SelftestRecord:
    """The counts the self-test printed, the tail of its output, and (under qemu) its exit code."""

    passed: int
    failed: int
    output: str
    exit_code: int | None = None

    def to_json(self) -> dict[str, Any]:
        """``{"passed", "failed", "output"}``, and ``exit_code`` for a run under qemu."""
        rec: dict[str, Any] = {"passed": self.passed, "failed": self.failed, "output": self.output}
        if self.exit_code is not None:
            rec["exit_code"] = self.exit_code
        return rec


@dataclass(frozen=True)
class BuildRecord:
    """One build: its artifacts, the object's section sizes (Cortex-M4 only), whether a host build came from
    the cache, and the self-test when it ran. ``error`` is set by the command line on a failed self-test."""

    target: str
    precision: str
    artifacts: tuple[str, ...]
    sizes: dict[str, int] | None
    cached: bool | None = None
    odmd_sizes: dict[str, int] | None = None
    selftest: SelftestRecord | None = None
    error: str | None = None

    def to_json(self) -> dict[str, Any]:
        """The ``build --json`` record of docs/cli.md (the optional keys only when they apply)."""
        rec: dict[str, Any] = {
            "target": self.target,
            "precision": self.precision,
            "artifacts": list(self.artifacts),
            "sizes": self.sizes,
        }
        if self.cached is not None:
            rec["cached"] = self.cached
        if self.odmd_sizes is not None:
            rec["odmd_sizes"] = self.odmd_sizes
        if self.selftest is not None:
            rec["selftest"] = self.selftest.to_json()
        if self.error is not None:
            rec["error"] = self.error
        return rec


def _parse_selftest(text: str) -> SelftestRecord:
    m = SELFTEST_LINE.findall(text)
    if not m:
        return SelftestRecord(0, 1, text[-2000:])
    passed, failed = map(int, m[-1])
    return SelftestRecord(passed, failed, text[-2000:])


def _build_dir(dest: Path) -> Any:
    """The atomic output of one build: ``DIR/build/`` holds only build products, so geoswarm owns all of it."""
    dest.parent.mkdir(exist_ok=True)
    return atomic_output(dest, lambda _p: True, "a build folder")


def build_host(
    folder: str | Path | Folder,
    precision: str = "double",
    run_selftest: bool = True,
    force: bool = False,
) -> BuildRecord:
    """``cc -std=c99 -O2 -Wall -Wextra -Werror -pedantic`` → ``build/host-<precision>/``.

    Builds libNAME.a, libNAME.so and NAME_selftest, cached by the content of
    the sources and flags; ``force`` rebuilds. Returns the build's record. A path is opened
    with :func:`~geoswarm.runtime.folder.open_folder` (and refused when modified); a handle is taken as it
    was opened.
    """
    handle = open_folder(folder)
    folder, name = handle.path, handle.name
    if not (folder / f"{name}.c").is_file():
        raise InputError(f"{folder} has no C sources ({name}.c); regenerate it with this geoswarm")
    cc = compiler(HOST)
    flags = _host_flags(name, precision)
    dest = folder / "build" / f"host-{precision}"
    stamp = _stamp(folder, name, flags)
    artifacts = [dest / f"lib{name}.a", dest / f"lib{name}.so", dest / f"{name}_selftest"]
    cached = (
        not force
        and all(a.is_file() for a in artifacts)
        and (dest / "stamp").is_file()
        and (dest / "stamp").read_text() == stamp
    )
    if not cached:
        with _build_dir(dest) as tmp:
            _compile_lib(cc, flags, folder, name, tmp, HOST.ar)
            srcs = [str((folder / f).resolve()) for f in _sources(folder, name)]
            _run([cc, *flags, *HOST.shared_flags, *srcs, "-o", str(tmp / f"lib{name}.so"), *HOST.lib_flags])
            selftest = [str(folder / f"{name}_selftest.c"), str(tmp / f"lib{name}.a"), *HOST.lib_flags]
            _run([cc, *flags, *selftest, "-o", str(tmp / f"{name}_selftest")])
            (tmp / "stamp").write_text(stamp)
    ran = _parse_selftest(_run([str(dest / f"{name}_selftest")], check=False).stdout) if run_selftest else None
    return BuildRecord("host", precision, tuple(map(str, artifacts)), None, cached=cached, selftest=ran)


def sizes(obj: Path) -> dict[str, int]:
    """``.text``/``.data``/``.bss`` in bytes from ``arm-none-eabi-size`` (Berkeley format)."""
    out = _run([tool(CORTEX_M4.size, CORTEX_M4.package), str(obj)]).stdout.splitlines()
    text, data, bss = (int(v) for v in out[1].split()[:3])
    return {"text": text, "data": data, "bss": bss}


def build_m4(folder: str | Path | Folder, precision: str = "float", run: bool = False) -> BuildRecord:
    """Cross-compile for Cortex-M4F → ``build/cortex-m4-<precision>/``: NAME.o, libNAME.a, NAME_selftest.elf.

    The self-test links newlib's ``rdimon.specs`` (semihosting) with a minimal
    vector table whose reset handler enables the FPU; ``run=True`` executes it
    under ``qemu-system-arm -M mps2-an386``. A path is opened (and refused when modified) first.
    """
    handle = open_folder(folder)
    folder, name = handle.path, handle.name
    gcc = compiler(CORTEX_M4)
    flags = list(CORTEX_M4.compile_flags(name.upper(), precision))
    dest = folder / "build" / f"cortex-m4-{precision}"
    with _build_dir(dest) as tmp:
        _compile_lib(gcc, flags, folder, name, tmp, tool(CORTEX_M4.ar, CORTEX_M4.package))
        (tmp / "m4_startup.c").write_text(startup_source(CORTEX_M4))
        _run([gcc, *CORTEX_M4.startup_flags, "-c", str(tmp / "m4_startup.c"), "-o", str(tmp / "m4_startup.o")])
        objs = [str(tmp / "m4_startup.o"), str(folder / f"{name}_selftest.c"), str(tmp / f"lib{name}.a")]
        link = [*CORTEX_M4.link_flags, *objs, *CORTEX_M4.lib_flags]
        _run([gcc, *flags, *link, "-o", str(tmp / f"{name}_selftest.elf")])
        for junk in ("m4_startup.c", "m4_startup.o"):
            (tmp / junk).unlink()
    artifacts = [str(dest / f) for f in (f"{name}.o", f"lib{name}.a", f"{name}_selftest.elf")]
    lib_sizes, odmd_sizes = sizes(dest / f"{name}.o"), None
    if (dest / f"{name}_odmd.o").is_file():
        artifacts.insert(1, str(dest / f"{name}_odmd.o"))
        odmd_sizes = sizes(dest / f"{name}_odmd.o")
    selftest = run_qemu(dest / f"{name}_selftest.elf") if run else None
    return BuildRecord("cortex-m4", precision, tuple(artifacts), lib_sizes, odmd_sizes=odmd_sizes, selftest=selftest)


def run_qemu(elf: Path, timeout: float = 120) -> SelftestRecord:
    """Run a semihosting ELF on an emulated Cortex-M4F; returns the self-test counts, exit code and output."""
    proc = _run(qemu_command(CORTEX_M4, elf), timeout=timeout, check=False)
    return replace(_parse_selftest(proc.stdout), exit_code=proc.returncode)


def build(
    folder: str | Path | Folder,
    target: str = "host",
    precision: str = "double",
    run: bool = False,
    allow_modified: bool = False,
) -> BuildRecord:
    """Dispatch ``geoswarm build``: returns the build's record (``to_json()``: ``build --json`` of docs/cli.md). A
    path is opened here (refused when modified unless ``allow_modified``); a handle is taken as it was opened."""
    if target not in ("host", "cortex-m4"):
        raise InputError(f"target must be host or cortex-m4 (got {target!r})", param="target")
    handle = open_folder(folder, allow_modified)
    if target == "host":
        return build_host(handle, precision, run_selftest=True, force=True)
    return build_m4(handle, precision, run=run)


def host_library(folder: str | Path | Folder, precision: str = "double") -> Path:
    """Path of the host shared library the runtime loads, building it on demand.

    A current ``geoswarm build`` (``build/host-<precision>/``) is reused; otherwise only
    ``libNAME.so`` is compiled, into ``build/lib-<precision>/`` (one compiler call instead of three:
    the first ``simulate`` of a folder and every sweep worker wait for it), cached by the same stamp.
    A path is opened (and its files checked) first; a handle is taken as it was opened.
    """
    handle = open_folder(folder)
    folder, name = handle.path, handle.name
    flags = _host_flags(name, precision)
    stamp = _stamp(folder, name, flags)
    for dest in (folder / "build" / f"host-{precision}", folder / "build" / f"lib-{precision}"):
        lib = dest / f"lib{name}.so"
        if lib.is_file() and (dest / "stamp").is_file() and (dest / "stamp").read_text() == stamp:
            return lib
    if not (folder / f"{name}.c").is_file():
        raise InputError(f"{folder} has no C sources ({name}.c); regenerate it with this geoswarm")
    cc = compiler(HOST)
    with _build_dir(dest) as tmp:
        srcs = [str((folder / f).resolve()) for f in _sources(folder, name)]
        _run([cc, *flags, *HOST.shared_flags, *srcs, "-o", str(tmp / f"lib{name}.so"), *HOST.lib_flags])
        (tmp / "stamp").write_text(stamp)
    return lib
