"""SIGINT and SIGTERM for a command: an exit code that always says which, and output files
that a signal never cuts in half (``Signals.hold``).

The CLI installs ``SIGNALS`` for the whole command (``SIGNALS.installed()``); library code
that writes results (recordings, a sweep's folder) wraps the write in ``SIGNALS.hold()``,
which is harmless when nothing is installed.
"""

from __future__ import annotations

import contextlib
import signal

from mambo_sim.errors import Terminated


class Signals:
    """SIGINT and SIGTERM for a whole command.

    The first signal decides the exit code (130 SIGINT, 143 SIGTERM) whatever happens
    after it.  A signal raises ``KeyboardInterrupt`` / ``Terminated`` where the program is,
    except inside ``hold()`` (writing an output file): there it is remembered, the write
    finishes, and it is raised when the block ends.
    """

    def __init__(self) -> None:
        self.first: int | None = None
        self._held = 0
        self._pending = False

    def handle(self, signum: int, frame) -> None:
        if self.first is None:
            self.first = signum
        if self._held:
            self._pending = True
            return
        self._raise()

    def _raise(self) -> None:
        if self.first == signal.SIGTERM:
            raise Terminated
        raise KeyboardInterrupt

    @property
    def code(self) -> int:
        """130 (SIGINT, or a KeyboardInterrupt without a signal) or 143 (SIGTERM)."""
        return 143 if self.first == signal.SIGTERM else 130

    @contextlib.contextmanager
    def hold(self):
        self._held += 1
        try:
            yield
        finally:
            self._held -= 1
        if not self._held and self._pending:
            self._pending = False
            self._raise()

    @contextlib.contextmanager
    def installed(self):
        self.first, self._held, self._pending = None, 0, False
        old = {s: signal.signal(s, self.handle) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield self
        finally:
            for s, h in old.items():
                signal.signal(s, h)


SIGNALS = Signals()

