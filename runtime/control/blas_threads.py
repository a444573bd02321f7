"""One BLAS thread around a small BLAS-2 call: the thread count of the OpenBLAS that ``scipy.linalg.blas``
runs on, lowered and restored through OpenBLAS's own ``get_num_threads``/``set_num_threads``.

OpenBLAS spreads a BLAS-2 call over all its threads once the matrix passes a
few thousand elements (``dger`` from m·n > 8192, ``dgemv`` from 9216). For
the O(n²) online-DMD update the second thread's wake-up costs far more than it
saves: with the default 2 threads on a busy 2-core machine the update took
1.5-5 ms from n = 91 on, against 30-60 µs on one (docs/online_dmd.md). A
switch (down and back) through ctypes costs 4-12 µs there; threadpoolctl's
scoped limit costs about 25 µs plus the same switch, and would be a new
dependency.

The library is found once, in ``/proc/self/maps``: scipy's own copy in a wheel
install (``scipy.libs``), else every OpenBLAS the process has loaded (a
system or conda build shares one with NumPy). Elsewhere (no ``/proc``, MKL,
Accelerate) :func:`blas_switch` is None and the update runs as before.
OpenBLAS's count is global to the process, so another thread's BLAS call
during an update may run on one thread too: slower, never wrong.
"""

from __future__ import annotations

import ctypes
import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

# symbol names of a pip wheel's renamed copy (scipy_openblas_..., 64_ for 64-bit ints) and of a plain build
_PREFIXES = ("scipy_openblas", "openblas")
_SUFFIXES = ("", "64_")


@dataclass(frozen=True)
class BlasSwitch:
    """The get and set functions of the OpenBLAS libraries to drive, one pair per library."""

    pairs: tuple[tuple[Any, Any], ...]

    def single(self) -> tuple[int, ...]:
        """Set every library to one thread; returns the counts to give back to :meth:`restore`."""
        before = tuple(int(get()) for get, _ in self.pairs)
        for (_, set_), n in zip(self.pairs, before, strict=True):
            if n != 1:
                set_(1)
        return before

    def restore(self, before: tuple[int, ...]) -> None:
        """Give every library back the count :meth:`single` found."""
        for (_, set_), n in zip(self.pairs, before, strict=True):
            if n != 1:
                set_(n)


def _pair(path: str) -> tuple[Any, Any] | None:
    try:
        lib = ctypes.CDLL(path)  # already loaded: dlopen hands back the same instance
    except OSError:
        return None
    for prefix in _PREFIXES:
        for suffix in _SUFFIXES:
            get = getattr(lib, f"{prefix}_get_num_threads{suffix}", None)
            set_ = getattr(lib, f"{prefix}_set_num_threads{suffix}", None)
            if get is not None and set_ is not None:
                get.restype, get.argtypes = ctypes.c_int, []
                set_.restype, set_.argtypes = None, [ctypes.c_int]
                return get, set_
    return None


@functools.cache
def blas_switch() -> BlasSwitch | None:
    """The switch of the OpenBLAS under ``scipy.linalg.blas`` (found once), None when there is none."""
    import scipy.linalg.blas  # noqa: F401  (loads the library, if nothing has yet)

    try:
        lines = Path("/proc/self/maps").read_text().splitlines()
    except OSError:
        return None
    paths = sorted({ln.split()[-1] for ln in lines if "openblas" in ln.rsplit("/", 1)[-1].lower()})
    scipy_own = [p for p in paths if "/scipy.libs/" in p]
    pairs = [pair for p in (scipy_own or paths) if (pair := _pair(p)) is not None]
    return BlasSwitch(tuple(pairs)) if pairs else None
