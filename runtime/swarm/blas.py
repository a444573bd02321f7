"""One BLAS thread for NumPy while a swarm run is on: the run spreads its own blocks over the cores.

The lattice jet's filters are matrix products (sensing/lattice_filters.py). Left to its default, NumPy's
OpenBLAS splits each of them over every core while the run's threads do the same with their blocks, and
its spinning threads cost more CPU than the products (measured: 4.1 s of CPU against 1.5 s on one thread
at N = 2000, T = 20). The count is OpenBLAS's own (``*_set_num_threads``, found in ``/proc/self/maps``);
elsewhere (no ``/proc``, another BLAS) nothing is changed. The results do not depend on it.
"""

from __future__ import annotations

import ctypes
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

_NAMES = [
    (f"{p}_get_num_threads{s}", f"{p}_set_num_threads{s}") for p in ("scipy_openblas", "openblas") for s in ("64_", "")
]


def _pair(path: str) -> tuple[Any, Any] | None:
    try:
        lib = ctypes.CDLL(path)  # already loaded: dlopen hands back the same instance
    except OSError:
        return None
    for get_name, set_name in _NAMES:
        get, set_ = getattr(lib, get_name, None), getattr(lib, set_name, None)
        if get is not None and set_ is not None:
            get.restype, get.argtypes = ctypes.c_int, []
            set_.restype, set_.argtypes = None, [ctypes.c_int]
            return get, set_
    return None


def _numpy_blas() -> tuple[tuple[Any, Any], ...]:
    """The (get, set) thread-count functions of every OpenBLAS this process has loaded now (NumPy's, and
    SciPy's once it is loaded)."""
    import numpy  # noqa: F401  (loads its OpenBLAS, if nothing has yet)

    try:
        lines = Path("/proc/self/maps").read_text().splitlines()
    except OSError:
        return ()
    paths = sorted({ln.split()[-1] for ln in lines if "openblas" in ln.rsplit("/", 1)[-1].lower()})
    return tuple(pair for p in paths if (pair := _pair(p)) is not None)


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """NumPy's OpenBLAS on one thread inside the block, its count given back after."""
    pairs = _numpy_blas()
    before = [int(get()) for get, _ in pairs]
    for (_, set_), n in zip(pairs, before, strict=True):
        if n != 1:
            set_(1)
    try:
        yield
    finally:
        for (_, set_), n in zip(pairs, before, strict=True):
            if n != 1:
                set_(n)


def set_one_thread() -> None:
    """Every loaded OpenBLAS on one thread for the rest of the process (a pool worker's start)."""
    for _, set_ in _numpy_blas():
        set_(1)
