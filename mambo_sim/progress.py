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


def _eta(rate: float, left: float) -> str:
    """Seconds left at ``rate`` units per second ("?" until there is a rate)."""
    if not rate > 0 or not math.isfinite(rate):
        return "?" if left > 0 else "0.0 s"
    s = left / rate
    return f"{s:.0f} s" if s >= 10 else f"{s:.1f} s"


class Progress:
    """Callable ``(done, total)``: a bar on a terminal, a line every few seconds elsewhere.

    ``quiet`` silences it; ``unit`` names what is counted (steps, runs, frames).
    """

    def __init__(
        self,
        label: str,
        *,
        stream=None,
        delay_s: float = 1.5,
        interval_s: float | None = None,
        unit: str = "steps",
        quiet: bool = False,
    ) -> None:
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
        self.last: tuple[float, int] = (0, 0)
        # The ETA's rate is measured from the first report on, not from start: whatever
        # came before it (imports, set-up, the fast loop's one-time compile) is no rate of
        # the work counted (a long compile before a short flight read as an ETA of minutes).
        self.first: tuple[float, float] | None = None  # (time, done)

    def __call__(self, done: float, total: int) -> None:
        if not self.enabled:
            return
        self.last = (done, total)
        now = time.perf_counter()
        if self.first is None:
            self.first = (now, done)
        elapsed = now - self.start
        frac = done / total if total else 1.0
        if self.tty:
            if elapsed < self.delay_s and done < total:
                return
            bar = "#" * int(30 * frac)
            self.stream.write(
                f"\r{self.label} [{bar:<30}] {100 * frac:5.1f}%  "
                f"eta {_eta(self._rate(now, done), total - done):>6}"
            )
            self.stream.flush()
            self.shown = True
        elif now >= self.next_line:
            self.next_line = now + self.interval_s
            self._line(done, total, now)

    def _rate(self, now: float, done: float) -> float:
        """Units per second since the first report (NaN before there are two)."""
        if self.first is None or now <= self.first[0] or done <= self.first[1]:
            return math.nan
        return (done - self.first[1]) / (now - self.first[0])

    def _line(self, done: float, total: int, now: float) -> None:
        frac = done / total if total else 1.0
        elapsed = now - self.start
        rate = self._rate(now, done)
        shown = f"{rate:.4g} {self.unit}/s" if math.isfinite(rate) else f"? {self.unit}/s"
        self.stream.write(
            f"{self.label}: {done}/{total} {self.unit} ({100 * frac:.1f}%), "
            f"{shown}, elapsed {elapsed:.1f} s, "
            f"ETA {_eta(rate, total - done)}\n"
        )
        self.stream.flush()
        self.shown = True

    def close(self) -> None:
        if not (self.enabled and self.shown):
            return
        if self.tty:
            self.stream.write("\r" + " " * 79 + "\r")
        else:  # the log gets the final count
            self._line(*self.last, time.perf_counter())
        self.stream.flush()
