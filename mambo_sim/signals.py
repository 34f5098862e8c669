"""SIGINT and SIGTERM for a command: an exit code that always says which, and output files
that a signal never cuts in half (``Signals.hold``).

The CLI installs ``SIGNALS`` for the whole command (``SIGNALS.installed()``); library code
that writes results (recordings, a sweep's folder) wraps the write in ``SIGNALS.hold()``,
and the step loops call ``SIGNALS.check()`` between chunks; both are harmless when nothing
is installed.

A signal that lands while C code is calling back into Python (numba's compiler and its
cache do, through ctypes: llvmlite's ``_raw_object_cache_notify``) raises inside that
callback, where Python cannot pass the exception on: it prints "Exception ignored on calling
ctypes callback function" with a traceback and goes on as if nothing happened, so the signal
would be lost for the rest of the run.  While ``SIGNALS`` is installed, such an exception of
its own is kept quiet (``sys.unraisablehook``) and remembered, and the next ``check()``
raises it where it can propagate.
"""

from __future__ import annotations

import contextlib
import signal
import sys

from mambo_sim.errors import Interrupted, Terminated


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
        self._lost = False  # raised inside a C callback, swallowed there: check() re-raises
        self._settled = False  # a run's loop is over: its outputs first (settle())

    def handle(self, signum: int, frame) -> None:
        if self.first is None:
            self.first = signum
        if self._held or self._settled:
            self._pending = True
            return
        self._raise()

    def _raise(self) -> None:
        if self.first == signal.SIGTERM:
            raise Terminated
        raise Interrupted

    def check(self) -> None:
        """Raise the signal whose exception a C callback swallowed (module docstring), or one
        a ``hold(defer=True)`` kept, if any; nothing otherwise (nor when not installed)."""
        if (self._lost or self._pending) and not self._held:
            self._lost = self._pending = False
            self._raise()

    def _unraisable(self, previous):
        def hook(unraisable) -> None:
            if self.first is not None and isinstance(
                unraisable.exc_value, (KeyboardInterrupt, Terminated)
            ):
                self._lost = True  # ours: quiet, and raised again at the next check()
                return
            previous(unraisable)

        return hook

    @property
    def code(self) -> int:
        """130 (SIGINT, or a KeyboardInterrupt without a signal) or 143 (SIGTERM)."""
        return 143 if self.first == signal.SIGTERM else 130

    def settle(self) -> None:
        """A run's loop is over: from here a signal waits until the next ``hold`` ends (the
        caller's writing of that run's outputs) or the next run starts (``unsettle``), so
        the run's summary and files are never lost to it."""
        self._settled = True

    def unsettle(self) -> None:
        """A run starts: a signal kept since the last one ended is raised now."""
        self._settled = False
        self.check()

    @contextlib.contextmanager
    def hold(self, *, defer: bool = False):
        """A block no signal cuts: one that lands meanwhile is raised when it ends, or, with
        ``defer``, kept for the next ``hold`` to end or the next ``check`` (a run whose loop
        is over: its result goes back to the caller, who writes it out first)."""
        self._held += 1
        try:
            yield
        finally:
            self._held -= 1
        if not self._held and not defer:
            self._settled = False
            if self._pending:
                self._pending = False
                self._raise()

    @contextlib.contextmanager
    def installed(self):
        self.first, self._held, self._pending, self._lost = None, 0, False, False
        self._settled = False
        old = {s: signal.signal(s, self.handle) for s in (signal.SIGINT, signal.SIGTERM)}
        old_hook = sys.unraisablehook
        sys.unraisablehook = self._unraisable(old_hook)
        try:
            yield self
        finally:
            sys.unraisablehook = old_hook
            for s, h in old.items():
                signal.signal(s, h)


SIGNALS = Signals()
