"""Progress on stderr for long commands (runs, comparisons, sweeps)."""

from __future__ import annotations

import math
import sys
import time


class Progress:
    """A one-line progress bar on stderr, shown only on a terminal and after ~1.5 s."""

    def __init__(self, label: str, *, stream=None, delay_s: float = 1.5) -> None:
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty()
        self.label = label
        self.start = time.perf_counter()
        self.delay_s = delay_s
        self.shown = False

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.start
        if elapsed < self.delay_s and done < total:
            return
        frac = done / total if total else 1.0
        bar = "#" * int(30 * frac)
        eta = elapsed / frac - elapsed if frac > 0 else math.inf
        self.stream.write(f"\r{self.label} [{bar:<30}] {100 * frac:5.1f}%  eta {eta:4.1f} s")
        self.stream.flush()
        self.shown = True

    def close(self) -> None:
        if self.shown:
            self.stream.write("\r" + " " * 79 + "\r")
            self.stream.flush()
