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
import re
import stat
import tempfile
import uuid
from pathlib import Path

from mambo_sim.errors import RecordingError


def special_file(path: Path) -> str | None:
    """What ``path`` is if it exists and is not a regular file (or a link to one), else None:
    opening a FIFO blocks until a writer comes, a device like /dev/zero never ends."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return None
    if stat.S_ISREG(mode) or stat.S_ISDIR(mode):
        return None
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


#: The largest text file (scenario, sweep specification) read: far above any real one.
MAX_TEXT_BYTES = 8 << 20


def read_text_bounded(path: Path, *, what: str, limit: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of a regular file of at most ``limit`` bytes.  ``ValueError`` (with
    the reason) for a FIFO, a device (/dev/zero) or a larger file; ``OSError`` and
    ``UnicodeDecodeError`` as ``read_text`` raises them."""
    kind = special_file(path)
    if kind is not None:
        raise ValueError(f"is {kind}, expected a {what} file")
    with open(path, "rb") as fh:
        data = fh.read(limit + 1)
    if len(data) > limit:
        raise ValueError(f"larger than {limit >> 20} MiB: not a {what} file")
    return data.decode("utf-8")


def check_new_file(path: Path, *, overwrite: bool) -> None:
    """Raise ``RecordingError`` unless a file can be written to ``path`` (creating folders)."""
    path = Path(path)
    if path.is_dir():
        raise RecordingError(f"{path}: is a directory")
    kind = special_file(path)
    if kind is not None:  # never replaced, never opened (a FIFO would block the write)
        raise RecordingError(f"{path}: is {kind}, not a regular file; refusing to write to it")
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
    """A fresh hidden name in ``path``'s folder (the folder is created); the temporaries
    that killed runs left in that folder are removed first (``remove_stale_temporaries``)."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RecordingError(f"{path}: cannot create its folder ({exc.strerror})") from None
    remove_stale_temporaries(path.parent)
    return path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")


#: ``temporary_beside``'s names (and video.py's ``....tmp.mp4``): the writer's pid is in it.
_TEMPORARY = re.compile(r"^\..+\.(\d+)\.[0-9a-f]{8}\.tmp(\.[a-z0-9]+)?$")


def pid_alive(pid: int) -> bool:
    """A process ``pid`` exists (on this machine); a pid reused since counts as alive, so a
    file is kept rather than taken from a live writer."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # EPERM: it exists, someone else's
        return True
    return True


def remove_stale_temporaries(folder: Path) -> list[Path]:
    """Remove the hidden temporary files in ``folder`` whose writing process is gone (a run
    killed by SIGKILL, or a machine that lost power, left them); return what was removed."""
    removed: list[Path] = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for e in entries:
        m = _TEMPORARY.match(e.name)
        if m is None or pid_alive(int(m.group(1))):
            continue
        with contextlib.suppress(OSError):
            if e.is_file(follow_symlinks=False):
                os.unlink(e.path)
                removed.append(Path(e.path))
    return removed


def commit_unique(tmp: Path, path: Path) -> Path:
    """Move the finished temporary file to ``path``, or, if another process took that name
    meanwhile, to ``<stem>-2<suffix>``, ``-3``, ...; return the name it got.  ``os.link``
    is an exclusive create: of several processes racing for one name, one gets it."""
    stem, k, target = path.stem, 2, path
    while True:
        try:
            os.link(tmp, target)
        except FileExistsError:
            target = path.with_name(f"{stem}-{k}{path.suffix}")
            k += 1
            continue
        except OSError:  # no hard links here: a create-exclusive of the name, then a replace
            try:
                fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                target = path.with_name(f"{stem}-{k}{path.suffix}")
                k += 1
                continue
            except OSError as exc:
                raise RecordingError(f"{target}: cannot write ({exc.strerror})") from None
            os.close(fd)
            os.replace(tmp, target)
            return target
        with contextlib.suppress(OSError):
            tmp.unlink()
        return target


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
