"""Output files: refused before a run if they cannot be written, never half-written, never
replaced without being asked (``--overwrite``).

Every file a command writes (recordings, ``--summary-json``, ``--junit``, a sweep's
results) goes through ``check_new_file`` before anything runs and through ``write_atomic``
(or ``commit``, for a file another library wrote to a temporary path) at the end: the data
goes to a temporary file beside the target, which is then moved onto it in one step.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import uuid
from pathlib import Path

from mambo_sim.errors import RecordingError


def check_new_file(path: Path, *, overwrite: bool) -> None:
    """Raise ``RecordingError`` unless a file can be written to ``path`` (creating folders)."""
    path = Path(path)
    if path.is_dir():
        raise RecordingError(f"{path}: is a directory")
    if (path.exists() or path.is_symlink()) and not overwrite:
        raise RecordingError(f"{path} exists; pass --overwrite to replace it")
    parent = path.parent
    while not parent.exists() and parent != parent.parent:  # nearest existing ancestor
        parent = parent.parent
    if not parent.is_dir():
        raise RecordingError(f"{path}: cannot create its folder ({parent} is not a folder)")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise RecordingError(f"{path}: cannot write into {parent} (permission denied)")
    # os.access says yes to root everywhere; only creating a file proves it (before a run,
    # not after it).
    try:
        fd, probe = tempfile.mkstemp(prefix=".mambo-sim-probe-", dir=parent)
    except OSError as exc:
        raise RecordingError(f"{path}: cannot write into {parent} ({exc.strerror})") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(probe)


def temporary_beside(path: Path) -> Path:
    """A fresh hidden name in ``path``'s folder (the folder is created)."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RecordingError(f"{path}: cannot create its folder ({exc.strerror})") from None
    return path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")


def commit(tmp: Path, path: Path, *, overwrite: bool) -> None:
    """Move the finished temporary file onto ``path`` in one step."""
    try:
        if overwrite:
            os.replace(tmp, path)
            return
        try:
            os.link(tmp, path)  # fails if path exists: no clobbering a file made meanwhile
        except FileExistsError:
            raise RecordingError(f"{path} exists; pass --overwrite to replace it") from None
        except OSError:  # no hard links here (some file systems)
            if path.exists():
                raise RecordingError(f"{path} exists; pass --overwrite to replace it") from None
            os.replace(tmp, path)
            return
        tmp.unlink()
    except RecordingError:
        raise
    except OSError as exc:
        raise RecordingError(f"{path}: cannot write ({exc.strerror})") from None


def write_atomic(path: Path, data: bytes | str, *, overwrite: bool) -> Path:
    """Write ``data`` to ``path`` through a temporary file; ``RecordingError`` if it cannot."""
    path = Path(path)
    tmp = temporary_beside(path)
    raw = data.encode("utf-8") if isinstance(data, str) else data
    try:
        try:
            tmp.write_bytes(raw)
        except OSError as exc:
            raise RecordingError(f"{path}: cannot write ({exc.strerror})") from None
        commit(tmp, path, overwrite=overwrite)
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()
    return path
