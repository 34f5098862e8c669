"""rerun's file sink writes into a pipe; a small child process copies the pipe to the file.

Why: when a write of rerun's file sink fails (a full disk), its writer thread ends, and a
later flush, ``save`` or ``disconnect`` of the stream can wait for it for ever (rerun-sdk
0.41; the wait is in Rust, where SIGINT is not seen).  Through the pipe, rerun never sees a
failed write: the child notes the first error, goes on reading (and dropping) what rerun
sends until rerun closes the pipe, and says what failed in its exit status.  Linux only
(the pipe is opened by rerun as ``/proc/self/fd/N``); elsewhere rerun writes the file.
"""

from __future__ import annotations

import errno
import os
import subprocess
import sys
from pathlib import Path

# The child: stdin (the pipe) to argv[1] (created exclusively); exit 0, or 100 + errno of
# the first failed write after reading to the end.
_CHILD = """\
import os, sys
err = 0
try:
    fd = os.open(sys.argv[1], os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
except OSError as e:
    fd, err = -1, e.errno or 5
while True:
    b = os.read(0, 1 << 20)
    if not b:
        break
    view = memoryview(b)
    while view and not err:
        try:
            view = view[os.write(fd, view):]
        except OSError as e:
            err = e.errno or 5
if fd >= 0:
    os.close(fd)
sys.exit(100 + err if err else 0)
"""


def available() -> bool:
    return sys.platform.startswith("linux") and os.path.isdir("/proc/self/fd")


class Drain:
    """The child copying into ``target``; ``sink_path`` is what rerun opens."""

    def __init__(self, target: Path) -> None:
        r, w = os.pipe()
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-I", "-S", "-c", _CHILD, str(target)],
                stdin=r,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                start_new_session=True,  # a Ctrl-C on the terminal is the parent's to handle
            )
        except BaseException:
            os.close(w)
            raise
        finally:
            os.close(r)
        self._w: int | None = w
        self.sink_path = f"/proc/self/fd/{w}"

    def finish(self, timeout: float = 60.0) -> str | None:
        """After rerun closed its end: wait for the copy; None, or why it failed."""
        self.close()
        try:
            code = self._proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
            return "the copy to the file did not finish"
        if code == 0:
            return None
        if code >= 100:
            e = code - 100
            if e == errno.ENOSPC:
                return "no space left on the device"
            return os.strerror(e).lower()
        return f"the copy to the file ended with status {code}"

    def close(self) -> None:
        if self._w is not None:
            os.close(self._w)
            self._w = None

    def kill(self) -> None:
        self.close()
        if self._proc.poll() is None:
            self._proc.kill()
        self._proc.wait()
