"""The two compile targets, host and Cortex-M4F, as data: one description every build reads.

``runtime.build`` compiles with it, the generated folder's ``Makefile`` and
``CMakeLists.txt`` are rendered from it and ``bench m4`` counts instructions
with it; ``runtime.toolchain`` adds what needs the machine (finding the tools).
It lives in ``codegen`` because the emitter, which may not import the
runtime, renders the build files of a folder.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["CORTEX_M4", "HOST", "TARGETS", "Target"]

WARN_FLAGS = ("-Wall", "-Wextra", "-Werror", "-pedantic")


@dataclass(frozen=True)
class Target:
    """A C compiler target: tools, flags by purpose, and for an emulated board its start-up and qemu.

    The full compile line is :attr:`cflags` (cpu, standard, optimisation,
    sections, warnings, in that order); every other use takes the named parts
    it needs, so nothing slices a flag list.
    """

    name: str
    cc: str  # the compiler's program name
    package: str  # the Debian/Ubuntu package with cc, ar and size
    ar: str = "ar"
    size: str = "size"  # Berkeley-format section sizes
    cc_env: str | None = None  # an environment variable that overrides cc (make's CC)
    c_standard: str = "99"
    cpu_flags: tuple[str, ...] = ()
    opt_flags: tuple[str, ...] = ("-O2",)
    section_flags: tuple[str, ...] = ()  # one section per function and object, for --gc-sections
    warn_flags: tuple[str, ...] = WARN_FLAGS
    shared_flags: tuple[str, ...] = ()  # a shared library (the one the runtime loads)
    link_flags: tuple[str, ...] = ()
    libs: tuple[str, ...] = ("m",)
    startup: str | None = None  # a start-up file under templates/c/, linked before the program
    qemu: str | None = None  # the emulator's program and package
    qemu_machine: str | None = None
    qemu_cpu: str | None = None
    qemu_flags: tuple[str, ...] = ()

    @property
    def std_flags(self) -> tuple[str, ...]:
        """``-std=c99``: ISO C without GNU extensions (``-pedantic`` then refuses them)."""
        return (f"-std=c{self.c_standard}",)

    @property
    def cflags(self) -> tuple[str, ...]:
        """The flags of the library, self-test and Makefile build."""
        return (*self.cpu_flags, *self.std_flags, *self.opt_flags, *self.section_flags, *self.warn_flags)

    @property
    def startup_flags(self) -> tuple[str, ...]:
        """The start-up file's flags: the cpu's and the optimisation only. It casts the stack address into
        the vector table, which ISO C (and so ``-pedantic``) forbids; it is tooling, not the library."""
        return (*self.cpu_flags, *self.opt_flags)

    @property
    def lib_flags(self) -> tuple[str, ...]:
        """``-lm`` and the like, last on a link line."""
        return tuple(f"-l{lib}" for lib in self.libs)

    def compile_flags(self, macro: str, precision: str) -> tuple[str, ...]:
        """:attr:`cflags` for a folder whose macro prefix is ``macro``, with ``-DMACRO_REAL_FLOAT`` when
        ``precision`` is ``"float"``."""
        return self.cflags + ((f"-D{macro}_REAL_FLOAT",) if precision == "float" else ())

    def qemu_command(self, elf: str, extra: Sequence[str] = (), program: str | None = None) -> list[str]:
        """The qemu command line that runs ``elf``; ``extra`` goes before ``-kernel`` (such as
        ``-icount shift=0,sleep=off``), ``program`` replaces the emulator's name (a path found on PATH)."""
        if self.qemu is None or self.qemu_machine is None or self.qemu_cpu is None:
            raise ValueError(f"target {self.name} has no emulator")
        machine = ["-M", self.qemu_machine, "-cpu", self.qemu_cpu]
        return [program or self.qemu, *machine, *self.qemu_flags, *extra, "-kernel", elf]


HOST = Target(name="host", cc="cc", package="gcc", cc_env="CC", shared_flags=("-fPIC", "-shared"))

CORTEX_M4 = Target(
    name="cortex-m4",
    cc="arm-none-eabi-gcc",
    package="gcc-arm-none-eabi",
    ar="arm-none-eabi-ar",
    size="arm-none-eabi-size",
    cpu_flags=("-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16"),
    opt_flags=("-Os",),
    section_flags=("-ffunction-sections", "-fdata-sections"),
    # newlib's semihosting (the self-test prints through the debugger, here qemu), unused sections
    # dropped, and the vector table kept and placed where the core reads it at reset
    link_flags=(
        "--specs=rdimon.specs",
        "-Wl,--gc-sections",
        "-Wl,--undefined=geoswarm_vectors",
        "-Wl,--section-start=.vectors=0x0",
    ),
    startup="m4_startup.c",
    qemu="qemu-system-arm",
    qemu_machine="mps2-an386",
    qemu_cpu="cortex-m4",
    qemu_flags=(
        "-nographic",
        "-monitor",
        "none",
        "-serial",
        "none",
        "-semihosting-config",
        "enable=on,target=native",
    ),
)

TARGETS = {t.name: t for t in (HOST, CORTEX_M4)}
