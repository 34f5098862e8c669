"""The project's exception hierarchy (the CLI maps each to a message and an exit code) and
the 'did you mean' hint their messages share."""

from __future__ import annotations

import difflib
from collections.abc import Iterable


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


class ControllerError(ScenarioError):
    """A controller cannot be imported or built, or its ``update`` returned no ``Command``.

    Named like a ``ScenarioError`` after where the controller was chosen: the scenario
    file's ``controller.type`` / ``controller.params`` / ``expect`` field, or a CLI option.
    """


class MamboSimWarning(UserWarning):
    """Base of mambo-sim's warnings (Python ``warnings``; the CLI prints them as one line)."""


class YawMapWarning(MamboSimWarning):
    """A scenario flies at a yaw the paper's yaw map (eqs 36-37) was measured not to tolerate."""


class Terminated(BaseException):
    """SIGTERM arrived (the CLI's handler raises it); a run stops like on Ctrl-C.

    A ``BaseException``, like ``KeyboardInterrupt``: no ``except Exception`` may swallow it.
    """
