"""Where a run's per-step arrays live: in memory, or in files on disk (the trace on disk).

A run keeps every physics step (docs/performance.md, "Memory").  When its in-memory estimate
does not fit the memory available, or when asked (``simulate(trace_on_disk=True)``,
``mambo-sim run --trace-on-disk``), the loop's row buffers and the Trace's arrays are memory
maps of files in a directory (``MAMBO_SIM_TRACE_DIR``, default the system's temporary
directory): the same writable C-contiguous float64 arrays the loops (and the compiled loop)
write, whose pages the kernel writes back to the file and drops under memory pressure.  The
Trace is built from the rows block by block (``BLOCK_ROWS``), never as one whole transposed
copy in memory; every value is the same as in memory (copies and element-wise operations).

Each file gets a fresh name (``tempfile.mkstemp``: nothing in the directory is ever
overwritten), is reserved in full before it is used (``posix_fallocate``: a full disk is a
``ResourceError`` before the run, not a SIGBUS inside it) and is unlinked at once: its space
is held by the arrays that map it and returns to the filesystem when the last of them (the
Result) is gone, or when the process ends, however it ends.  Nothing is left behind.
"""

from __future__ import annotations

import errno
import mmap
import os
import tempfile
import weakref
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np

from mambo_sim.errors import ResourceError

#: Rows of a block when a Trace is built on disk: 64k rows of the ~450-byte packed row are
#: ~30 MB of memory at a time, large enough that the per-block overhead is lost in the copy.
BLOCK_ROWS = 1 << 16

#: Rows transposed at a time (``transposed``): 512 rows of ~56 columns fit in the L2 cache.
TRANSPOSE_ROWS = 512

#: Prefix of the (already unlinked) files: what /proc/<pid>/maps shows for them.
FILE_PREFIX = "mambo-sim-trace-"


def trace_dir(directory: str | os.PathLike | None = None) -> Path:
    """The directory a trace on disk goes to: ``directory``, else ``MAMBO_SIM_TRACE_DIR``,
    else the system's temporary directory."""
    if directory is not None:
        return Path(directory)
    env = os.environ.get("MAMBO_SIM_TRACE_DIR")
    return Path(env) if env else Path(tempfile.gettempdir())


class TraceStore:
    """Allocates a run's per-step arrays: in memory (``directory`` None) or mapped files.

    ``on_disk`` says which; ``disk_bytes`` counts what the files of this store reserved.
    """

    def __init__(self, directory: str | os.PathLike | None = None) -> None:
        self.directory = None if directory is None else Path(directory)
        self.disk_bytes = 0

    @property
    def on_disk(self) -> bool:
        return self.directory is not None

    def zeros(self, shape: int | tuple[int, ...], dtype=np.float64) -> np.ndarray:
        """A zeroed C-contiguous array (in memory, or over a new file)."""
        if self.directory is None:
            return np.zeros(shape, dtype)
        return self._mapped(shape, np.dtype(dtype))

    def empty(self, shape: int | tuple[int, ...], dtype=np.float64) -> np.ndarray:
        """An uninitialised C-contiguous array in memory (zeroed over a new file on disk), for
        what is written whole before it is read."""
        if self.directory is None:
            return np.empty(shape, dtype)
        return self._mapped(shape, np.dtype(dtype))

    def blocks(self, k: int) -> Iterator[slice]:
        """Row slices covering ``0 .. k``: one in memory, ``BLOCK_ROWS`` each on disk."""
        step = BLOCK_ROWS if self.on_disk else max(k, 1)
        for a in range(0, k, step):
            yield slice(a, min(a + step, k))

    def transposed(self, rows: np.ndarray, k: int) -> np.ndarray:
        """``rows[:k].T`` as a C-contiguous (width, k) array: each column of the rows becomes
        one contiguous row, so that every per-field array of the Trace is contiguous."""
        out = self.empty((rows.shape[1], k), rows.dtype)
        # In blocks of TRANSPOSE_ROWS: a whole-array transposed copy walks the output with a
        # stride of k elements and misses the cache on every element (about three times
        # slower than in blocks).
        for s in self.blocks(k):
            for a in range(s.start, s.stop, TRANSPOSE_ROWS):
                b = min(a + TRANSPOSE_ROWS, s.stop)
                out[:, a:b] = rows[a:b].T
        return out

    def computed(self, k: int, make: Callable[[slice], Sequence[np.ndarray]]) -> list[np.ndarray]:
        """The arrays ``make(slice)`` computes from the rows of a slice, for rows ``0 .. k``.

        In memory: one call on every row.  On disk: one call a block, each block copied into
        files, so that the temporaries of ``make`` never hold more than a block.  ``make``
        must return new arrays (not views of buffers that live on) whose rows depend only on
        the same rows of its inputs (copies, element-wise arithmetic).
        """
        if not self.on_disk or k == 0:
            return [np.ascontiguousarray(a) for a in make(slice(0, k))]
        out: list[np.ndarray] = []
        for s in self.blocks(k):
            part = make(s)
            if not out:
                out = [self.zeros((k, *p.shape[1:]), p.dtype) for p in part]
            for o, p in zip(out, part, strict=True):
                o[s] = p
        return out

    def _mapped(self, shape, dtype: np.dtype) -> np.ndarray:
        shape = (shape,) if isinstance(shape, int) else tuple(shape)
        nbytes = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
        if nbytes == 0:
            return np.zeros(shape, dtype)
        directory = self.directory
        assert directory is not None  # the callers took the in-memory branch otherwise
        try:
            fd, name = tempfile.mkstemp(prefix=FILE_PREFIX, suffix=".bin", dir=directory)
        except OSError as exc:
            raise ResourceError(
                f"{self.directory}: cannot create the trace's files there "
                f"({exc.strerror}); MAMBO_SIM_TRACE_DIR names another "
                f"directory"
            ) from None
        try:
            _reserve(fd, nbytes, directory)
            mm = mmap.mmap(fd, nbytes)  # MAP_SHARED: written pages go to the file
        finally:
            os.close(fd)  # the map keeps the file open
            removed = _remove(name)
        if not removed:  # cannot be unlinked while open (not POSIX): when the map goes
            weakref.finalize(mm, _remove, name)
        self.disk_bytes += nbytes
        return np.frombuffer(mm, dtype=dtype).reshape(shape)


def _reserve(fd: int, nbytes: int, directory: Path) -> None:
    """The file's blocks, allocated now: a disk that fills up during the run would otherwise
    kill the process with SIGBUS at the first row that finds no block."""
    try:
        os.posix_fallocate(fd, 0, nbytes)
        return
    except AttributeError:  # no posix_fallocate on this system
        pass
    except OSError as exc:
        if exc.errno in (errno.ENOSPC, errno.EDQUOT):
            raise ResourceError(
                f"{directory}: no room on disk for the trace ({_mb(nbytes)} "
                f"more needed, {_mb(_free(directory))} free)"
            ) from None
        if exc.errno not in (errno.EOPNOTSUPP, errno.EINVAL, errno.ENOSYS):
            raise ResourceError(
                f"{directory}: cannot reserve the trace's file ({exc.strerror})"
            ) from None
    os.ftruncate(fd, nbytes)  # a filesystem that cannot reserve: a sparse file


def _mb(n: int) -> str:
    return f"{n / 2**20:.1f} MB"


def _free(directory: Path) -> int:
    import shutil

    try:
        return shutil.disk_usage(directory).free
    except OSError:
        return 0


def _remove(name: str) -> bool:
    try:
        os.unlink(name)
    except OSError:
        return False
    return True
