"""The project's exception hierarchy (the CLI maps each to a message and an exit code) and
the 'did you mean' hint their messages share."""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from typing import Any


def did_you_mean(name: str, choices: Iterable[str]) -> str:
    """' (did you mean 'x'?)' for the closest choice, or '': the hint of an error message."""
    close = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def one_line(text: str) -> str:
    """``text`` on one printable line: a line break reads ``\\n`` (a key with a newline
    stays recognisable), other control characters and lone surrogates as escapes."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))


class MamboSimError(Exception):
    """Base of every error mambo-sim raises on purpose."""


class ModelError(MamboSimError):
    """The MJCF model is missing, does not compile, or lacks what the simulator needs."""


class ScenarioError(MamboSimError):
    """A scenario file or override is invalid.

    ``str(err)`` is one line naming the file, the line (when known), the field path and
    what was expected.
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        line: int | None = None,
        path: str | None = None,
    ) -> None:
        self.file = file
        self.line = line
        self.path = path
        self.message = message
        where = one_line(file or "<scenario>")
        if line is not None:
            where += f":{line}"
        field = f" {one_line(path)}:" if path else ""
        super().__init__(f"{where}:{field} {one_line(message)}")


class RecordingError(MamboSimError):
    """A recording cannot be written or read (exists already, unreadable, not a run)."""


class SweepError(MamboSimError):
    """A sweep specification is invalid."""


class ResourceError(MamboSimError):
    """A run or a campaign would need more memory than there is (checked before it starts)."""


class ControllerError(MamboSimError):
    """The controller is at fault, not the testbed: it cannot be imported or built with its
    params (before anything flies), or it failed during a flight.

    Set-up (``t_s`` None): named like a ``ScenarioError`` after where the controller was
    chosen: ``file`` is the scenario field (``controller.type`` / ``controller.params`` /
    ``expect``) or the CLI option; the CLI exits 2 (bad input, nothing ran).

    In flight (``t_s`` the sim time, s): ``update`` (or ``reset``) raised (``SystemExit``
    too), or returned something that is not a ``Command`` of finite floats (NaN or +-inf
    in a field: ``field`` names it).  ``controller`` is its name, ``cause`` the exception it
    raised (None when it returned a bad value), ``result`` the flight until then (a
    ``Result`` whose ``summary.controller_error`` is this message; None when nothing could
    be kept).  The CLI prints the summary and writes the recording, then this one line,
    and exits 4 (``EXIT_CONTROLLER``).  Not a ``ScenarioError``: the scenario is valid.
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        line: int | None = None,
        path: str | None = None,
        controller: str | None = None,
        t_s: float | None = None,
        field: str | None = None,
        cause: BaseException | None = None,
    ) -> None:
        self.file, self.line, self.path, self.message = file, line, path, message
        self.controller, self.t_s, self.field, self.cause = controller, t_s, field, cause
        self.result: Any = None  # the flight so far, a run.trace.Result (simulate sets it)
        if t_s is not None:
            text = f"controller {controller!r} failed at t = {t_s:.3f} s: {message}"
        else:
            where = one_line(file or "<controller>")
            if line is not None:
                where += f":{line}"
            text = f"{where}:{f' {one_line(path)}:' if path else ''} {message}"
        super().__init__(one_line(text))


class MamboSimWarning(UserWarning):
    """Base of mambo-sim's warnings (Python ``warnings``; the CLI prints them as one line)."""


class ExpectationWarning(MamboSimWarning):
    """A scenario's ``expect`` block names other controllers, none the one flown: nothing
    of it is checked for that one (expectations are keyed by controller name, a plug-in's
    by its type string)."""


class YawMapWarning(MamboSimWarning):
    """A scenario flies at a yaw the paper's yaw map (eqs 36-37) was measured not to tolerate."""


class Interrupted(KeyboardInterrupt):
    """SIGINT arrived (the CLI's handler raises it): a ``KeyboardInterrupt``, caught as one.

    A subclass, not ``KeyboardInterrupt`` itself: CPython marks an exact ``KeyboardInterrupt``
    that leaves code run through ``PyRun_String`` (mujoco's import runs some) and, under
    ``python -m``, then ends the process by SIGINT whatever exit code the CLI chose; a
    subclass is not marked, so the CLI's 130 stands.
    """


class Terminated(BaseException):
    """SIGTERM arrived (the CLI's handler raises it); a run stops like on Ctrl-C.

    A ``BaseException``, like ``KeyboardInterrupt``: no ``except Exception`` may swallow it.
    """
