"""The runtime side of the toolchain: the targets of ``geoswarm.codegen.toolchain``, and finding their tools.

The targets are data in ``codegen`` (the emitter renders a folder's Makefile
and CMakeLists.txt from them and may not import the runtime); what needs the
machine, the tools on PATH and the files to link, is here.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from geoswarm.codegen.c_templates import template_text
from geoswarm.codegen.errors import InputError
from geoswarm.codegen.toolchain import CORTEX_M4, HOST, TARGETS, Target

__all__ = ["CORTEX_M4", "HOST", "TARGETS", "Target", "compiler", "qemu_command", "startup_source", "tool"]


def tool(name: str, package: str) -> str:
    """The path of the program ``name`` on PATH, or an :class:`InputError` naming the package to install."""
    path = shutil.which(name)
    if path is None:
        raise InputError(f"{name} not found; install it (Debian/Ubuntu: apt-get install {package})")
    return path


def compiler(target: Target) -> str:
    """The C compiler of ``target``: its ``cc_env`` variable when set (``CC`` for the host), else its
    ``cc`` found on PATH."""
    override = os.environ.get(target.cc_env) if target.cc_env else None
    return override or tool(target.cc, target.package)


def startup_source(target: Target) -> str:
    """The text of ``target``'s start-up file (its vector table and reset handler)."""
    if target.startup is None:
        raise ValueError(f"target {target.name} has no start-up file")
    return template_text(target.startup)


def qemu_command(target: Target, elf: str | Path, extra: tuple[str, ...] = ()) -> list[str]:
    """``target``'s qemu command line for ``elf``, with the emulator found on PATH; ``extra`` goes before
    ``-kernel``."""
    if target.qemu is None:
        raise ValueError(f"target {target.name} has no emulator")
    return target.qemu_command(str(elf), extra, program=tool(target.qemu, target.qemu))
