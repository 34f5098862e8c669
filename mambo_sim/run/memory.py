"""How much memory a run (or a campaign) will take, checked before it starts.

A run keeps every physics step in memory (the Trace, and the buffers it is built from), so
its memory grows with its steps; the figures below are measured peaks of ``simulate()``
and ``write_recording`` (docs/performance.md, "Memory"), rounded up.  ``check`` refuses
what would not fit in the memory available now (Linux ``MemAvailable``; the environment
variable ``MAMBO_SIM_MEMORY_LIMIT``, e.g. ``4G``, sets another limit), with the estimate
and the limit in the message.
"""

from __future__ import annotations

import os
import re

from mambo_sim.errors import ResourceError

#: Peak bytes a physics step of ``simulate()`` holds: buffers, Trace, summary (measured
#: 1.36-1.48 kB on the 60 s and 180 s flights; sensors add their measured state).
RUN_BYTES_PER_STEP = 1600
SENSORS_BYTES_PER_STEP = 300
#: What ``write_recording`` adds at its peak (measured slope 0.56 kB a step).
RECORD_BYTES_PER_STEP = 700
#: A run's fixed cost besides its steps: compiled model, controller, imports' arenas.
RUN_BASE_BYTES = 64 * 2**20
#: What a sweep keeps per variant in the parent (its Variant, outcome and row: 8-11 kB).
SWEEP_BYTES_PER_RUN = 12_000
#: A Batch variant's rows (campaigns/batch.py: ~440 bytes a step).
BATCH_BYTES_PER_STEP = 500


def run_bytes(scenario, *, record: bool = False) -> int:
    """Estimated peak memory of one ``simulate()`` of ``scenario`` (and its recording)."""
    n = scenario.n_steps
    per = RUN_BYTES_PER_STEP + (SENSORS_BYTES_PER_STEP if scenario.sensors is not None else 0)
    if record:
        per += RECORD_BYTES_PER_STEP
    total = RUN_BASE_BYTES + n * per
    for cam in (getattr(scenario, "camera", None), getattr(scenario, "vision", None)):
        if cam is not None and hasattr(cam, "rate_hz"):
            frames = int(scenario.duration_s * cam.rate_hz) + 1
            total += frames * cam.width_px * cam.height_px * 3 * (2 if record else 1)
    return total


def available_bytes() -> tuple[int, str]:
    """The memory a command may use, and where the figure comes from."""
    env = os.environ.get("MAMBO_SIM_MEMORY_LIMIT")
    if env:
        return parse_size(env), "MAMBO_SIM_MEMORY_LIMIT"
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024, "available memory"
    except OSError:
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"), "physical memory"
    except (ValueError, OSError, AttributeError):
        return 2**62, "no limit known"


def parse_size(text: str) -> int:
    """``4G``, ``512M``, ``2.5GB`` or a number of bytes."""
    m = re.fullmatch(r"\s*([0-9]+(?:\.[0-9]*)?)\s*([kKmMgGtT]?)[bB]?\s*", text)
    if m is None:
        raise ResourceError(f"MAMBO_SIM_MEMORY_LIMIT: expected a size like 4G or 512M, "
                            f"got {text!r}")  # fmt: skip
    scale = {"": 1, "k": 2**10, "m": 2**20, "g": 2**30, "t": 2**40}[m.group(2).lower()]
    return int(float(m.group(1)) * scale)


def fmt_bytes(n: float) -> str:
    for unit, size in (("TB", 2**40), ("GB", 2**30), ("MB", 2**20)):
        if n >= size:
            return f"{n / size:.1f} {unit}"
    return f"{n / 2**10:.0f} kB"


def check(needed: int, what: str, *, hint: str = "") -> None:
    """``ResourceError`` if ``needed`` bytes do not fit in what is available."""
    limit, source = available_bytes()
    if needed > limit:
        raise ResourceError(f"{what} needs about {fmt_bytes(needed)} of memory, more than the "
                            f"{fmt_bytes(limit)} of {source}" + (f"; {hint}" if hint else ""))


def check_runs(scenarios, *, source: str, record: bool = False, together: bool = False) -> None:
    """Refuse runs that would not fit: each alone, or (``together``) all kept at once."""
    sizes = [run_bytes(sc, record=record) for sc in scenarios]
    if not sizes:
        return
    needed = sum(sizes) if together else max(sizes)
    steps = max(sc.n_steps for sc in scenarios)
    runs = f"{len(sizes)} runs of {steps} steps" if together else f"a run of {steps} steps"
    check(needed, f"{source}: duration_s: {runs}" + (" with its recording" if record else ""),
          hint="shorten duration_s or raise physics.timestep_s")
