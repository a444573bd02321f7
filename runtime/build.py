"""Compile a generated folder for the host or a Cortex-M4 into ``DIR/build/`` (docs/generated_folder.md)."""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
from importlib import resources
from pathlib import Path
from typing import Any

from geoswarm.codegen.atomic import atomic_output
from geoswarm.codegen.errors import BuildError, InputError
from geoswarm.runtime.folder import Folder, open_folder

HOST_FLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic"]
M4_FLAGS = [
    "-mcpu=cortex-m4",
    "-mthumb",
    "-mfloat-abi=hard",
    "-mfpu=fpv4-sp-d16",
    "-Os",
    "-ffunction-sections",
    "-fdata-sections",
    "-std=c99",
    "-Wall",
    "-Wextra",
    "-Werror",
    "-pedantic",
]
QEMU = [
    "qemu-system-arm",
    "-M",
    "mps2-an386",
    "-cpu",
    "cortex-m4",
    "-nographic",
    "-monitor",
    "none",
    "-serial",
    "none",
    "-semihosting-config",
    "enable=on,target=native",
    "-kernel",
]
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


def _tool(name: str, package: str) -> str:
    path = shutil.which(name)
    if path is None:
        raise InputError(f"{name} not found; install it (Debian/Ubuntu: apt-get install {package})")
    return path


def _stamp(folder: Path, name: str, flags: list[str]) -> str:
    h = hashlib.sha256(" ".join(flags).encode())
    for f in (*_sources(folder, name), f"{name}.h", f"{name}_selftest.c"):
        h.update((folder / f).read_bytes())
    return h.hexdigest()


def _host_flags(name: str, precision: str) -> list[str]:
    return HOST_FLAGS + ([f"-D{name.upper()}_REAL_FLOAT"] if precision == "float" else [])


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


def _parse_selftest(text: str) -> dict[str, Any]:
    m = SELFTEST_LINE.findall(text)
    if not m:
        return {"passed": 0, "failed": 1, "output": text[-2000:]}
    passed, failed = map(int, m[-1])
    return {"passed": passed, "failed": failed, "output": text[-2000:]}


def _build_dir(dest: Path) -> Any:
    """The atomic output of one build: ``DIR/build/`` holds only build products, so geoswarm owns all of it."""
    dest.parent.mkdir(exist_ok=True)
    return atomic_output(dest, lambda _p: True, "a build folder")


def _host_record(precision: str, artifacts: list[Path], cached: bool) -> dict[str, Any]:
    return {
        "target": "host",
        "precision": precision,
        "artifacts": [str(a) for a in artifacts],
        "sizes": None,
        "cached": cached,
    }


def build_host(
    folder: str | Path | Folder,
    precision: str = "double",
    run_selftest: bool = True,
    force: bool = False,
) -> dict[str, Any]:
    """``cc -std=c99 -O2 -Wall -Wextra -Werror -pedantic`` → ``build/host-<precision>/``.

    Builds libNAME.a, libNAME.so and NAME_selftest, cached by the content of
    the sources and flags; ``force`` rebuilds. Returns the ``build --json`` record. A path is opened
    with :func:`~geoswarm.runtime.folder.open_folder` (and refused when modified); a handle is taken as it
    was opened.
    """
    handle = open_folder(folder)
    folder, name = handle.path, handle.name
    if not (folder / f"{name}.c").is_file():
        raise InputError(f"{folder} has no C sources ({name}.c); regenerate it with this geoswarm")
    cc = os.environ.get("CC") or _tool("cc", "gcc")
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
            _compile_lib(cc, flags, folder, name, tmp, "ar")
            srcs = [str((folder / f).resolve()) for f in _sources(folder, name)]
            _run([cc, *flags, "-fPIC", "-shared", *srcs, "-o", str(tmp / f"lib{name}.so"), "-lm"])
            selftest = [str(folder / f"{name}_selftest.c"), str(tmp / f"lib{name}.a"), "-lm"]
            _run([cc, *flags, *selftest, "-o", str(tmp / f"{name}_selftest")])
            (tmp / "stamp").write_text(stamp)
    result = _host_record(precision, artifacts, cached)
    if run_selftest:
        proc = _run([str(dest / f"{name}_selftest")], check=False)
        result["selftest"] = _parse_selftest(proc.stdout)
    return result


def _m4_startup() -> str:
    return resources.files("geoswarm.templates").joinpath("c", "m4_startup.c").read_text(encoding="utf-8")


def sizes(obj: Path) -> dict[str, int]:
    """``.text``/``.data``/``.bss`` in bytes from ``arm-none-eabi-size`` (Berkeley format)."""
    out = _run([_tool("arm-none-eabi-size", "gcc-arm-none-eabi"), str(obj)]).stdout.splitlines()
    text, data, bss = (int(v) for v in out[1].split()[:3])
    return {"text": text, "data": data, "bss": bss}


def build_m4(folder: str | Path | Folder, precision: str = "float", run: bool = False) -> dict[str, Any]:
    """Cross-compile for Cortex-M4F → ``build/cortex-m4-<precision>/``: NAME.o, libNAME.a, NAME_selftest.elf.

    The self-test links newlib's ``rdimon.specs`` (semihosting) with a minimal
    vector table whose reset handler enables the FPU; ``run=True`` executes it
    under ``qemu-system-arm -M mps2-an386``. A path is opened (and refused when modified) first.
    """
    handle = open_folder(folder)
    folder, name = handle.path, handle.name
    gcc = _tool("arm-none-eabi-gcc", "gcc-arm-none-eabi")
    flags = M4_FLAGS + ([f"-D{name.upper()}_REAL_FLOAT"] if precision == "float" else [])
    dest = folder / "build" / f"cortex-m4-{precision}"
    with _build_dir(dest) as tmp:
        _compile_lib(gcc, flags, folder, name, tmp, _tool("arm-none-eabi-ar", "gcc-arm-none-eabi"))
        # The start-up casts the stack address into the vector table, which ISO C
        # (and so -pedantic) forbids; it is tooling, compiled with the ABI flags only.
        (tmp / "m4_startup.c").write_text(_m4_startup())
        _run([gcc, *M4_FLAGS[:5], "-c", str(tmp / "m4_startup.c"), "-o", str(tmp / "m4_startup.o")])
        link = [
            "--specs=rdimon.specs",
            "-Wl,--gc-sections",
            "-Wl,--undefined=geoswarm_vectors",
            "-Wl,--section-start=.vectors=0x0",
        ]
        objs = [str(tmp / "m4_startup.o"), str(folder / f"{name}_selftest.c"), str(tmp / f"lib{name}.a"), "-lm"]
        _run([gcc, *flags, *link, *objs, "-o", str(tmp / f"{name}_selftest.elf")])
        for junk in ("m4_startup.c", "m4_startup.o"):
            (tmp / junk).unlink()
    result: dict[str, Any] = {
        "target": "cortex-m4",
        "precision": precision,
        "artifacts": [str(dest / f) for f in (f"{name}.o", f"lib{name}.a", f"{name}_selftest.elf")],
        "sizes": sizes(dest / f"{name}.o"),
    }
    if (dest / f"{name}_odmd.o").is_file():
        result["artifacts"].insert(1, str(dest / f"{name}_odmd.o"))
        result["odmd_sizes"] = sizes(dest / f"{name}_odmd.o")
    if run:
        result["selftest"] = run_qemu(dest / f"{name}_selftest.elf")
    return result


def run_qemu(elf: Path, timeout: float = 120) -> dict[str, Any]:
    """Run a semihosting ELF on an emulated Cortex-M4F; returns the self-test counts, exit code and output."""
    qemu = _tool("qemu-system-arm", "qemu-system-arm")
    proc = _run([qemu, *QEMU[1:], str(elf)], timeout=timeout, check=False)
    result = _parse_selftest(proc.stdout)
    result["exit_code"] = proc.returncode
    return result


def build(
    folder: str | Path | Folder,
    target: str = "host",
    precision: str = "double",
    run: bool = False,
    allow_modified: bool = False,
) -> dict[str, Any]:
    """Dispatch ``geoswarm build``: returns the ``build --json`` record of docs/cli.md. A path is opened here
    (refused when modified unless ``allow_modified``); a handle is taken as it was opened."""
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
    cc = os.environ.get("CC") or _tool("cc", "gcc")
    with _build_dir(dest) as tmp:
        srcs = [str((folder / f).resolve()) for f in _sources(folder, name)]
        _run([cc, *flags, "-fPIC", "-shared", *srcs, "-o", str(tmp / f"lib{name}.so"), "-lm"])
        (tmp / "stamp").write_text(stamp)
    return lib
