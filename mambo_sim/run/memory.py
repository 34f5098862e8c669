"""How much memory a run (or a campaign) will take, checked before it starts.

A run keeps every physics step (the Trace, and the buffers it is built from), so its
memory grows with its steps; the figures below are measured peaks of ``simulate()`` and
``write_recording`` (docs/performance.md, "Memory"), rounded up.  What fits in the memory
available now (Linux ``MemAvailable``; the environment variable ``MAMBO_SIM_MEMORY_LIMIT``,
e.g. ``4G``, sets another limit) runs in memory; what does not, but fits with its trace on
disk (mambo_sim.run.storage: files in ``MAMBO_SIM_TRACE_DIR``, default the temporary
directory, with room checked by ``shutil.disk_usage``), runs with its trace on disk; what
fits neither is refused (``ResourceError``) with both estimates and both limits.
"""

from __future__ import annotations

import os
import re
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from mambo_sim.errors import ResourceError
from mambo_sim.run.storage import trace_dir

if TYPE_CHECKING:  # annotations only
    from mambo_sim.scenario.spec import Scenario

#: Peak bytes a physics step of ``simulate()`` holds with its trace in memory: buffers,
#: Trace, summary (measured 1.36-1.44 kB a step on the three-waypoint flight, slopes of
#: 60-360 s flights; benchmarks/memory.py, docs/performance.md "Memory").
RUN_BYTES_PER_STEP = 1600
#: The sensor model's pre-drawn noise and pose updates (plant/sensors.py), in memory however
#: the trace is kept, and the Python loop's per-step lists of them (realistic_three_waypoint:
#: 1.83 kB a step in memory and 0.30 on disk compiled; 2.13 and 0.60 with those lists).
SENSORS_BYTES_PER_STEP = 500
#: What ``write_recording`` adds above the run's peak: series are sent a slice at a time
#: (``recording.writer.SEND_ROWS``); what is left is the whole-run 3D path and phase loops.
RECORD_BYTES_PER_STEP = 200
#: A run's fixed cost besides its steps: compiled model, controller, imports' arenas.
RUN_BASE_BYTES = 64 * 2**20
#: What a sweep keeps per variant in the parent (its Variant, outcome and row: 8-11 kB).
SWEEP_BYTES_PER_RUN = 12_000
#: A Batch variant's rows (campaigns/batch.py: ~440 bytes a step).
BATCH_BYTES_PER_STEP = 500


#: With the trace on disk, what a step still holds in memory at the peak: the time and
#: reference steps, the disturbance series, the summary's temporaries (measured 83 B a step).
DISK_RUN_BYTES_PER_STEP = 200
#: A reference of a ``min_jerk`` profile is a tuple of its own every step (a ``step``
#: profile shares one between waypoints): 12 floats and the tuple (measured 369 B).
MIN_JERK_BYTES_PER_STEP = 460
#: Bytes a step of the files of a trace on disk (mambo_sim.run.storage): the packed rows
#: and their transposed copy (2 x 56 columns with the cascade's 18 signals), the wrench and
#: the references twice, time, thrusts, rotor speeds, saturation, qpos, the disturbance.
DISK_BYTES_PER_STEP = 1400
#: What the compiled loop does not write: it writes the rows by column, so that the Trace's
#: per-field arrays are the rows themselves, not a transposed copy (56 columns of 8 bytes;
#: measured 364 B a step less, 1.34 -> 0.98 kB, benchmarks/memory.py 120 / 360 s).
COMPILED_SAVES_BYTES_PER_STEP = 360
#: Sensors add the measured state twice (15 columns), plant effects their wrench twice.
DISK_SENSORS_BYTES_PER_STEP = 240
DISK_EFFECTS_BYTES_PER_STEP = 96


@dataclass(frozen=True)
class Footprint:
    """A run's estimated peak: memory with its trace in memory (``memory_bytes``); memory
    and disk with its trace on disk (``disk_memory_bytes``, ``disk_bytes``)."""

    memory_bytes: int
    disk_memory_bytes: int
    disk_bytes: int


def footprint(scenario: Scenario, *, record: bool = False, compiled: bool = False) -> Footprint:
    """The estimated peak of one ``simulate()`` of ``scenario`` (and its recording).

    ``compiled``: the compiled loop flies it (one copy of the rows fewer); False, the
    default, is the larger figure of the Python loop, for callers that cannot know which
    loop a run will take.  Only the disk figure uses it: the in-memory one stays the Python
    loop's measured peak (an upper bound for both)."""
    n = scenario.n_steps
    sensors = scenario.sensors is not None
    effects = _has_effects(scenario)
    # in memory, the measured state's and the effects' arrays (on disk: files) take RAM too
    per = (
        RUN_BYTES_PER_STEP
        + (SENSORS_BYTES_PER_STEP + DISK_SENSORS_BYTES_PER_STEP if sensors else 0)
        + (DISK_EFFECTS_BYTES_PER_STEP if effects else 0)
    )
    disk_per = DISK_RUN_BYTES_PER_STEP + (SENSORS_BYTES_PER_STEP if sensors else 0)
    if scenario.reference.profile != "step":
        per += MIN_JERK_BYTES_PER_STEP
        disk_per += MIN_JERK_BYTES_PER_STEP
    if record:
        per += RECORD_BYTES_PER_STEP
        disk_per += RECORD_BYTES_PER_STEP
    fixed = RUN_BASE_BYTES
    for cam in (scenario.camera, scenario.vision):
        if cam is not None and hasattr(cam, "rate_hz"):
            frames = int(scenario.duration_s * cam.rate_hz) + 1
            fixed += frames * cam.width_px * cam.height_px * 3 * (2 if record else 1)
    disk = DISK_BYTES_PER_STEP + (DISK_SENSORS_BYTES_PER_STEP if sensors else 0)
    if compiled:
        disk -= COMPILED_SAVES_BYTES_PER_STEP
    if effects:
        disk += DISK_EFFECTS_BYTES_PER_STEP
    return Footprint(fixed + n * per, fixed + n * disk_per, n * disk)


def _has_effects(scenario: Scenario) -> bool:
    p = scenario.plant
    if p is None:
        return False
    return bool(
        getattr(p, "gyroscopic", False)
        or getattr(p, "ground_effect", False)
        or any(getattr(p, "body_drag_Ns_per_m", ()) or ())
        or any(getattr(p, "rotor_drag_kg_per_rad", ()) or ())
    )


def run_bytes(scenario: Scenario, *, record: bool = False) -> int:
    """Estimated peak memory of one ``simulate()`` of ``scenario`` (and its recording), with
    its trace in memory."""
    return footprint(scenario, record=record).memory_bytes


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
        raise ResourceError(
            f"MAMBO_SIM_MEMORY_LIMIT: expected a size like 4G or 512M, got {text!r}"
        )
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
        raise ResourceError(
            f"{what} needs about {fmt_bytes(needed)} of memory, more than the "
            f"{fmt_bytes(limit)} of {source}" + (f"; {hint}" if hint else "")
        )


@dataclass(frozen=True)
class Placement:
    """Where runs keep their traces: in memory (``directory`` None) or in files there."""

    directory: Path | None = None
    disk_bytes: int = 0  # the estimate of the files, all runs kept at once
    reason: str = ""  # why on disk: "asked", or the memory estimate and limit

    @property
    def on_disk(self) -> bool:
        return self.directory is not None

    def describe(self) -> str:
        """One line for the user: where the trace goes, how much, why."""
        size = fmt_bytes(self.disk_bytes)
        return f"trace on disk: {self.directory}, about {size} ({self.reason})"


def check_runs(
    scenarios,
    *,
    source: str,
    record: bool = False,
    together: bool = False,
    on_disk: bool | None = None,
    directory: str | os.PathLike | None = None,
    compiled: bool = False,
) -> Placement:
    """Where the runs' traces go, or a ``ResourceError`` for runs that fit nowhere.

    Each run alone, or (``together``) all kept at once.  ``on_disk``: None puts the traces
    in memory when the in-memory estimate fits the memory available, else on disk when that
    fits (memory and the directory's free space); True always on disk (checked); False
    always in memory (checked).  ``directory``: where a trace on disk goes
    (``storage.trace_dir``).  ``compiled``: the runs fly the compiled loop (``footprint``).
    """
    prints = [footprint(sc, record=record, compiled=compiled) for sc in scenarios]
    if not prints:
        return Placement()

    def total(values):
        return sum(values) if together else max(values)

    memory = total(p.memory_bytes for p in prints)
    steps = max(sc.n_steps for sc in scenarios)
    runs = f"{len(prints)} runs of {steps} steps" if together else f"a run of {steps} steps"
    what = f"{source}: duration_s: {runs}" + (" with its recording" if record else "")
    limit, limit_source = available_bytes()
    hint = "shorten duration_s or raise physics.timestep_s"
    if on_disk is False or (on_disk is None and memory <= limit):
        check(memory, what, hint=hint)
        return Placement()
    where = trace_dir(directory)
    if not where.is_dir() or not os.access(where, os.W_OK | os.X_OK):
        raise ResourceError(
            f"{where}: the trace directory (MAMBO_SIM_TRACE_DIR) is not a writable directory"
        )
    disk_memory = total(p.disk_memory_bytes for p in prints)
    disk = total(p.disk_bytes for p in prints)
    free = shutil.disk_usage(where).free
    if disk_memory <= limit and disk <= free:
        reason = (
            "asked"
            if on_disk
            else f"{fmt_bytes(memory)} in memory would exceed the "
            f"{fmt_bytes(limit)} of {limit_source}"
        )
        return Placement(where, disk, reason)
    other = "" if on_disk else f" (or {fmt_bytes(memory)} of memory with it in memory)"
    raise ResourceError(
        f"{what} needs about {fmt_bytes(disk_memory)} of memory and "
        f"{fmt_bytes(disk)} of disk with its trace on disk{other}: there are "
        f"{fmt_bytes(limit)} of {limit_source} and {fmt_bytes(free)} free in "
        f"{where}; {hint}"
    )
