"""A run's outputs on disk while it runs, and agents.npz written from them (docs/swarm.md, "Memory").

A long run's outputs are 128 B per agent-step (10⁷ agent-steps: 1.28 GB). ``simulate`` keeps the estimates
and their error bars in files, one per array, written a block of rows at a time (``os.pwrite``: the page
cache holds them, not the process), reads them back a block of rows at a time for the statistics, and
copies them into agents.npz. The npz is the one ``np.savez`` writes: the same members, headers and bytes.
"""

from __future__ import annotations

import os
import zipfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.lib import format as npy_format

CHUNK_BYTES = 2**24  # bytes copied per read when a file goes into the npz (16 MB)


class RowFile:
    """A float64 array [rows, …] in a file, read and written by row slices (``a[r0:r1]``, ``a[r0:r1] = v``)
    like the NumPy array it stands for; ``close`` removes the file. :func:`set_where` marks points to read
    as a value (the masks: NaN) without rewriting the file, so the npz's copy applies them in passing."""

    def __init__(self, path: Path, shape: tuple[int, ...]) -> None:
        self.path, self.shape, self.dtype = path, shape, np.dtype(np.float64)
        self._row = int(np.prod(shape[1:], dtype=np.int64)) * self.dtype.itemsize
        self._fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o600)
        self._fills: list[tuple[np.ndarray, float]] = []  # (where, value): applied on every read, in order
        os.ftruncate(self._fd, self._row * shape[0])

    def _rows(self, sl: slice) -> tuple[int, int]:
        r0, r1, step = sl.indices(self.shape[0])
        if step != 1:
            raise IndexError("a RowFile is read and written by contiguous rows")
        return r0, max(r0, r1)

    def __getitem__(self, sl: slice) -> np.ndarray:
        r0, r1 = self._rows(sl)
        out = np.empty((r1 - r0, *self.shape[1:]))
        view, done = out.reshape(-1).view(np.uint8).data, 0
        while done < len(view):
            done += os.preadv(self._fd, [view[done:]], r0 * self._row + done)
        for where, value in self._fills:
            out[where[r0:r1]] = value
        return out

    def __setitem__(self, sl: slice, value: Any) -> None:
        r0, r1 = self._rows(sl)
        if self._fills:
            raise ValueError("a RowFile is written before it is masked")
        data = np.ascontiguousarray(np.broadcast_to(np.asarray(value, dtype=np.float64), (r1 - r0, *self.shape[1:])))
        view, done = data.reshape(-1).view(np.uint8).data, 0
        while done < len(view):
            done += os.pwrite(self._fd, view[done:], r0 * self._row + done)

    def __len__(self) -> int:
        return self.shape[0]

    def blocks(self) -> Iterator[tuple[slice, np.ndarray]]:
        """The rows in blocks of about CHUNK_BYTES: (their slice, their values)."""
        per = max(1, CHUNK_BYTES // max(1, self._row))
        for r0 in range(0, self.shape[0], per):
            sl = slice(r0, min(self.shape[0], r0 + per))
            yield sl, self[sl]

    def close(self) -> None:
        """Close and remove the file."""
        os.close(self._fd)
        self.path.unlink(missing_ok=True)


Rows = np.ndarray | RowFile  # an output array, in memory or on disk


def write_npz(path: Path, arrays: Mapping[str, Any], compress: bool = False) -> None:
    """``np.savez`` (``np.savez_compressed`` with ``compress``) of ``arrays``, whose values are NumPy arrays
    or :class:`RowFile`; a RowFile's rows are copied a block at a time, never held whole. The same bytes as
    NumPy's (its zipfile calls, its headers: only the members' timestamps are the time of writing)."""
    compression = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with zipfile.ZipFile(path, mode="w", compression=compression, allowZip64=True) as zipf:
        for key, val in arrays.items():
            with zipf.open(key + ".npy", "w", force_zip64=True) as fid:
                if not isinstance(val, RowFile):
                    npy_format.write_array(fid, np.asanyarray(val), allow_pickle=True, pickle_kwargs=None)
                    continue
                header = {"descr": npy_format.dtype_to_descr(val.dtype), "fortran_order": False, "shape": val.shape}
                npy_format.write_array_header_1_0(fid, header)  # the version write_array picks here
                for _, rows in val.blocks():
                    fid.write(rows.tobytes("C"))


class RowStore:
    """The folder of a run's :class:`RowFile` (inside its temporary RUNDIR), removed by ``close``."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        folder.mkdir(exist_ok=True)
        self.files: list[RowFile] = []

    def array(self, name: str, shape: tuple[int, ...]) -> RowFile:
        """A new RowFile of ``shape`` named ``name`` (its contents undefined until written, as np.empty's)."""
        f = RowFile(self.folder / f"{name}.f8", shape)
        self.files.append(f)
        return f

    def close(self) -> None:
        """Remove every file and the folder."""
        for f in self.files:
            f.close()
        self.files.clear()
        self.folder.rmdir()


def kept(a: Any, keep: np.ndarray, step: int) -> np.ndarray:
    """``a[keep]`` of an array or a RowFile (read ``step`` rows at a time): the same values in the same order."""
    if not isinstance(a, RowFile):
        return np.asarray(a[keep])
    out, at = np.empty(int(np.count_nonzero(keep))), 0  # filled in place: no list of parts beside it
    for r0 in range(0, len(a), step):
        part = a[r0 : r0 + step][keep[r0 : r0 + step]]
        out[at : at + len(part)] = part
        at += len(part)
    return out


def set_where(a: Any, where: np.ndarray, value: float) -> None:
    """``a[where] = value``: on an array in place; a RowFile reads as if it had been written (its file is
    left as it is: the npz's copy applies it, with no pass of its own over the file)."""
    if not isinstance(a, RowFile):
        a[where] = value
        return
    a._fills.append((where, value))
