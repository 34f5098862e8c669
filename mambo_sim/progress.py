"""Progress on stderr for long commands (runs, comparisons, checks, sweeps, videos).

On a terminal: one bar redrawn in place (after ``delay_s``).  Anywhere else (CI logs, a
pipe, a file): one plain line every ``interval_s`` seconds with done/total, rate and ETA,
and a last line when something was printed, so a long command is never silent in a log.
"""

from __future__ import annotations

import math
import sys
import time

#: Seconds between the plain progress lines written when stderr is not a terminal.
INTERVAL_S = 5.0


def _eta(elapsed: float, frac: float) -> str:
    if frac <= 0:
        return "?"
    s = elapsed / frac - elapsed
    return f"{s:.0f} s" if s >= 10 else f"{s:.1f} s"


class Progress:
    """Callable ``(done, total)``: a bar on a terminal, a line every few seconds elsewhere.

    ``quiet`` silences it; ``unit`` names what is counted (steps, runs, frames).
    """

    def __init__(self, label: str, *, stream=None, delay_s: float = 1.5,
                 interval_s: float | None = None, unit: str = "steps",
                 quiet: bool = False) -> None:  # fmt: skip
        self.stream = stream or sys.stderr
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty and isatty())
        self.enabled = not quiet
        self.label = label
        self.unit = unit
        self.start = time.perf_counter()
        self.delay_s = delay_s
        self.interval_s = INTERVAL_S if interval_s is None else interval_s
        self.next_line = self.start + self.interval_s
        self.shown = False
        self.last = (0, 0)

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        self.last = (done, total)
        now = time.perf_counter()
        elapsed = now - self.start
        frac = done / total if total else 1.0
        if self.tty:
            if elapsed < self.delay_s and done < total:
                return
            bar = "#" * int(30 * frac)
            self.stream.write(f"\r{self.label} [{bar:<30}] {100 * frac:5.1f}%  "
                              f"eta {_eta(elapsed, frac):>6}")  # fmt: skip
            self.stream.flush()
            self.shown = True
        elif now >= self.next_line:
            self.next_line = now + self.interval_s
            self._line(done, total, elapsed)

    def _line(self, done: int, total: int, elapsed: float) -> None:
        frac = done / total if total else 1.0
        rate = done / elapsed if elapsed > 0 else math.inf
        self.stream.write(f"{self.label}: {done}/{total} {self.unit} ({100 * frac:.1f}%), "
                          f"{rate:.4g} {self.unit}/s, elapsed {elapsed:.1f} s, "
                          f"ETA {_eta(elapsed, frac)}\n")  # fmt: skip
        self.stream.flush()
        self.shown = True

    def close(self) -> None:
        if not (self.enabled and self.shown):
            return
        if self.tty:
            self.stream.write("\r" + " " * 79 + "\r")
        else:  # the log gets the final count
            self._line(*self.last, time.perf_counter() - self.start)
        self.stream.flush()
