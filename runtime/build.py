"""Compile a generated folder for the host or a Cortex-M4 into ``DIR/build/`` (docs/generated_folder.md).

Every build folder holds a stamp (:mod:`.stamp`) of its inputs, flags and products; a product is reused
only while it matches its stamp, and loaded or run only from a checked private copy (docs/trust.md). A
folder that cannot hold its build (a read-only one) is built into the user cache instead.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from collections.abc import Iterator
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from geoswarm.codegen.atomic import atomic_output
from geoswarm.codegen.errors import BuildError, InputError, ManifestError
from geoswarm.runtime.folder import Folder, open_folder

from .stamp import Artifact, BuildStamp, cache_root, current, private_copy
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


def _want(handle: Folder, flags: list[str]) -> tuple[BuildStamp, dict[str, bytes]]:
    """The stamp a build of the folder with ``flags`` gets, and the bytes it hashed: every file the
    compiler reads, read once here. They must still be what the folder held when it was opened (unless
    it was opened ``allow_modified``); the build compiles these bytes (:func:`_staged`), not the folder."""
    folder, name = handle.path, handle.name
    if not (folder / f"{name}.c").is_file():
        raise InputError(f"{folder} has no C sources ({name}.c); regenerate it with this geoswarm")
    headers = [f for f in (f"{name}.h", f"{name}_odmd.h") if (folder / f).is_file()]
    data = {rel: (folder / rel).read_bytes() for rel in [*_sources(folder, name), *headers, f"{name}_selftest.c"]}
    stamp = BuildStamp.of_inputs(data, flags)
    changed = [rel for rel, h in stamp.inputs.items() if h != handle.manifest.files.get(rel, h)]
    if changed and not handle.allow_modified:
        raise ManifestError(f"{folder}: {', '.join(changed)} changed after the folder was opened; not building it")
    return stamp, data


@contextmanager
def _staged(tmp: Path, data: dict[str, bytes]) -> Iterator[Path]:
    """The checked bytes as files of a private folder inside the build folder, removed after the build:
    a writer of the generated folder cannot swap a source between the check and the compiler's read."""
    src = tmp / ".src"
    src.mkdir(mode=0o700)
    try:
        for rel, content in data.items():
            (src / rel).write_bytes(content)
        yield src
    finally:
        shutil.rmtree(src, ignore_errors=True)


def _writable(folder: Path) -> bool:
    build = folder / "build"
    return os.access(build if build.exists() else folder, os.W_OK | os.X_OK)


def _cached_home(handle: Folder, want: BuildStamp) -> Path:
    """The user cache's home of this build: keyed by the build's key (the flags, so the precision, and
    the bytes of every input), so a modified folder never shares it with the one it was made from."""
    return cache_root() / "build" / f"{handle.name}-{want.key[:32]}"


def _home(handle: Folder, want: BuildStamp) -> tuple[Path, str | None]:
    """Where a new build goes: ``DIR/build/``, or the user cache when the folder cannot hold it (then with
    the note that says so)."""
    if _writable(handle.path):
        return handle.path / "build", None
    home = _cached_home(handle, want)
    return home, f"{handle.path} is not writable: built in {home}"


def _host_flags(name: str, precision: str) -> list[str]:
    return list(HOST.compile_flags(name.upper(), precision))


def _sources(folder: Path, name: str) -> list[str]:
    """The library's C sources: NAME.c and, in folders generated since the DMD issue, NAME_odmd.c."""
    return [f for f in (f"{name}.c", f"{name}_odmd.c") if (folder / f).is_file()]


def _objects(folder: Path, name: str) -> list[str]:
    """The objects :func:`_compile_lib` leaves beside the archive, one per source."""
    return [Path(src).stem + ".o" for src in _sources(folder, name)]


def _compile_lib(cc: str, flags: list[str], src: Path, name: str, tmp: Path, ar: str) -> list[Path]:
    objs = []
    for c in _sources(src, name):
        obj = tmp / (Path(c).stem + ".o")
        _run([cc, *flags, "-c", str(src / c), "-o", str(obj)])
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
    the cache, and the self-test when it ran. ``note`` says where a read-only folder was built (the user
    cache); ``error`` is set by the command line on a failed self-test."""

    target: str
    precision: str
    artifacts: tuple[str, ...]
    sizes: dict[str, int] | None
    cached: bool | None = None
    odmd_sizes: dict[str, int] | None = None
    selftest: SelftestRecord | None = None
    error: str | None = None
    note: str | None = None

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
        if self.note is not None:
            rec["note"] = self.note
        if self.error is not None:
            rec["error"] = self.error
        return rec


def _parse_selftest(text: str) -> SelftestRecord:
    m = SELFTEST_LINE.findall(text)
    if not m:
        return SelftestRecord(0, 1, text[-2000:])
    passed, failed = map(int, m[-1])
    return SelftestRecord(passed, failed, text[-2000:])


def _build_dir(dest: Path) -> AbstractContextManager[Path]:
    """The atomic output of one build: ``DIR/build/`` holds only build products, so geoswarm owns all of it
    (as it owns the user cache, created private)."""
    try:
        if dest.is_relative_to(cache_root()):
            cache_root().mkdir(parents=True, exist_ok=True, mode=0o700)
            dest.parent.mkdir(parents=True, exist_ok=True)
        else:
            dest.parent.mkdir(exist_ok=True)
    except OSError as exc:
        raise BuildError(
            f"cannot build into {dest.parent}: {exc.strerror}; set GEOSWARM_CACHE to a writable folder"
        ) from None
    return atomic_output(dest, lambda _p: True, "a build folder")


def _run_selftest(exe: Artifact) -> SelftestRecord:
    with private_copy(exe) as path:
        return _parse_selftest(_run([str(path)], check=False).stdout)


def build_host(
    folder: str | Path | Folder,
    precision: str = "double",
    run_selftest: bool = True,
    force: bool = False,
) -> BuildRecord:
    """``cc -std=c99 -O2 -Wall -Wextra -Werror -pedantic`` → ``build/host-<precision>/``.

    Builds libNAME.a, libNAME.so and NAME_selftest, cached by the content of the sources and flags while
    every product still matches its stamp (one that does not is rebuilt); ``force`` rebuilds. The self-test
    runs from a checked private copy. A folder that is not writable is built into the user cache (the
    record's ``note`` says where). Returns the build's record. A path is opened with
    :func:`~geoswarm.runtime.folder.open_folder` (and refused when modified); a handle is taken as it was opened.
    """
    handle = open_folder(folder)
    folder, name = handle.path, handle.name
    cc = compiler(HOST)
    flags = _host_flags(name, precision)
    want, data = _want(handle, flags)
    names = [f"lib{name}.a", f"lib{name}.so", f"{name}_selftest"]
    home, note = _home(handle, want)
    dest = home / f"host-{precision}"
    stamp = None if force else current(dest, want, [*names, *_objects(folder, name)])
    cached = stamp is not None
    if stamp is None:
        with _build_dir(dest) as tmp, _staged(tmp, data) as src:
            _compile_lib(cc, flags, src, name, tmp, HOST.ar)
            srcs = [str(src / f) for f in _sources(src, name)]
            _run([cc, *flags, *HOST.shared_flags, *srcs, "-o", str(tmp / names[1]), *HOST.lib_flags])
            selftest = [str(src / f"{name}_selftest.c"), str(tmp / names[0]), *HOST.lib_flags]
            _run([cc, *flags, *selftest, "-o", str(tmp / names[2])])
            stamp = want.with_artifacts(tmp, [*names, *_objects(folder, name)])
            stamp.write(tmp)
    ran = _run_selftest(stamp.artifact(dest, names[2])) if run_selftest else None
    arts = tuple(str(dest / n) for n in names)
    return BuildRecord("host", precision, arts, None, cached=cached, selftest=ran, note=note)


def sizes(obj: Path) -> dict[str, int]:
    """``.text``/``.data``/``.bss`` in bytes from ``arm-none-eabi-size`` (Berkeley format)."""
    out = _run([tool(CORTEX_M4.size, CORTEX_M4.package), str(obj)]).stdout.splitlines()
    text, data, bss = (int(v) for v in out[1].split()[:3])
    return {"text": text, "data": data, "bss": bss}


def build_m4(folder: str | Path | Folder, precision: str = "float", run: bool = False) -> BuildRecord:
    """Cross-compile for Cortex-M4F → ``build/cortex-m4-<precision>/``: NAME.o, libNAME.a, NAME_selftest.elf.

    The self-test links newlib's ``rdimon.specs`` (semihosting) with a minimal
    vector table whose reset handler enables the FPU; ``run=True`` executes it
    under ``qemu-system-arm -M mps2-an386`` (from a checked private copy). The stamp lists every object
    and the ELF. A folder that is not writable is built into the user cache. A path is opened (and
    refused when modified) first.
    """
    handle = open_folder(folder)
    folder, name = handle.path, handle.name
    gcc = compiler(CORTEX_M4)
    flags = list(CORTEX_M4.compile_flags(name.upper(), precision))
    want, data = _want(handle, [*flags, *CORTEX_M4.startup_flags, *CORTEX_M4.link_flags])
    home, note = _home(handle, want)
    dest = home / f"cortex-m4-{precision}"
    names = [*_objects(folder, name), f"lib{name}.a", f"{name}_selftest.elf"]
    with _build_dir(dest) as tmp, _staged(tmp, data) as src:
        _compile_lib(gcc, flags, src, name, tmp, tool(CORTEX_M4.ar, CORTEX_M4.package))
        (tmp / "m4_startup.c").write_text(startup_source(CORTEX_M4))
        _run([gcc, *CORTEX_M4.startup_flags, "-c", str(tmp / "m4_startup.c"), "-o", str(tmp / "m4_startup.o")])
        objs = [str(tmp / "m4_startup.o"), str(src / f"{name}_selftest.c"), str(tmp / f"lib{name}.a")]
        link = [*CORTEX_M4.link_flags, *objs, *CORTEX_M4.lib_flags]
        _run([gcc, *flags, *link, "-o", str(tmp / f"{name}_selftest.elf")])
        for junk in ("m4_startup.c", "m4_startup.o"):
            (tmp / junk).unlink()
        stamp = want.with_artifacts(tmp, names)
        stamp.write(tmp)
    artifacts = [str(dest / f) for f in (f"{name}.o", f"lib{name}.a", f"{name}_selftest.elf")]
    lib_sizes, odmd_sizes = sizes(dest / f"{name}.o"), None
    if (dest / f"{name}_odmd.o").is_file():
        artifacts.insert(1, str(dest / f"{name}_odmd.o"))
        odmd_sizes = sizes(dest / f"{name}_odmd.o")
    selftest = None
    if run:
        with private_copy(stamp.artifact(dest, names[-1])) as elf:
            selftest = run_qemu(elf)
    return BuildRecord(
        "cortex-m4", precision, tuple(artifacts), lib_sizes, odmd_sizes=odmd_sizes, selftest=selftest, note=note
    )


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
    """Path of the host shared library the runtime loads, building it on demand (:func:`built_library`)."""
    return built_library(folder, precision).path


def _host_candidates(handle: Folder, want: BuildStamp, precision: str) -> list[tuple[Path, list[str]]]:
    """The build folders that may hold a current libNAME.so, with the products each one's stamp lists."""
    name, folder = handle.name, handle.path
    full = [f"lib{name}.a", f"lib{name}.so", f"{name}_selftest", *_objects(folder, name)]
    return [
        (base / sub, names)
        for base in (folder / "build", _cached_home(handle, want))
        for sub, names in ((f"host-{precision}", full), (f"lib-{precision}", [f"lib{name}.so"]))
    ]


def built_library(folder: str | Path | Folder, precision: str = "double") -> Artifact:
    """The host shared library the runtime loads and the sha256 its stamp lists, building it on demand.

    A current ``geoswarm build`` (``build/host-<precision>/``) is reused; otherwise only
    ``libNAME.so`` is compiled, into ``build/lib-<precision>/`` (one compiler call instead of three:
    the first ``simulate`` of a folder and every sweep worker wait for it), cached by the same stamp.
    A build is reused only while each of its products matches its stamp; a library copied over, half
    written or stale is rebuilt from the (checked) sources. A folder that is not writable is built into
    the user cache. Load it with :func:`~geoswarm.runtime.stamp.private_copy` (the bytes checked are the
    bytes loaded). A path is opened (and its files checked) first; a handle is taken as it was opened.
    """
    handle = open_folder(folder)
    folder, name = handle.path, handle.name
    flags = _host_flags(name, precision)
    want, data = _want(handle, flags)
    so = f"lib{name}.so"
    for dest, names in _host_candidates(handle, want, precision):
        stamp = current(dest, want, names)
        if stamp is not None:
            return stamp.artifact(dest, so)
    cc = compiler(HOST)
    dest = _home(handle, want)[0] / f"lib-{precision}"
    try:
        with _build_dir(dest) as tmp, _staged(tmp, data) as src:
            srcs = [str(src / f) for f in _sources(src, name)]
            _run([cc, *flags, *HOST.shared_flags, *srcs, "-o", str(tmp / so), *HOST.lib_flags])
            stamp = want.with_artifacts(tmp, [so])
            stamp.write(tmp)
    except InputError:
        won = current(dest, want, [so])  # another process built it first (two runs of a fresh folder)
        if won is None:
            raise
        stamp = won
    return stamp.artifact(dest, so)
