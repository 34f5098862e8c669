"""What several test modules share: small scenarios, the CLI in a subprocess, signals to it,
and summary comparisons.  Test modules import from here (or take a fixture of
tests/conftest.py), never from each other; tests/paper_model.py is the independent
reference model of eqs (5)-(10)."""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np

from mambo_sim.scenario.spec import Scenario, parse_scenario

ROOT = Path(__file__).resolve().parent.parent

# --- scenarios ----------------------------------------------------------------------------------


def small_scenario(
    extra: str = "", *, duration: float = 1.0, t_waypoint: float = 0.2, integrator: str = "RK4"
) -> Scenario:
    """Hover at 0.8 m (paper frame), step 0.14 m sideways at ``t_waypoint``, control at 200 Hz."""
    return parse_scenario(
        small_scenario_text(extra, duration=duration, t_waypoint=t_waypoint, integrator=integrator)
    )


def small_scenario_text(
    extra: str = "", *, duration: float = 1.0, t_waypoint: float = 0.2, integrator: str = "RK4"
) -> str:
    """The YAML text of ``small_scenario`` (for files and ``--set`` style overrides)."""
    text = textwrap.dedent(
        f"""\
        name: t
        duration_s: {duration}
        frame: paper
        physics: {{timestep_s: 0.001, integrator: {integrator}}}
        control_rate_hz: 200
        initial: {{position_m: [0, 0, -0.8]}}
        reference:
          waypoints:
            - {{t_s: {t_waypoint}, position_m: [-0.1, 0.1, -0.8]}}
        controller: {{type: bounded_ude, gains: {{preset: calibrated}}}}
        """
    )
    return text + textwrap.dedent(extra)


def variant(overrides) -> Scenario:
    """``small_scenario`` (1 s, control at 200 Hz) with ``--set`` style overrides."""
    return parse_scenario(small_scenario_text(), overrides=overrides)


#: 3 s of the paper's frame with a gust, and two expectations (the CLI's end-to-end tests).
SHORT = textwrap.dedent(
    """\
    name: short
    duration_s: 3
    frame: paper
    initial: {position_m: [0, 0, -0.8]}
    reference:
      waypoints:
        - {t_s: 0.5, position_m: [-0.1, -0.1, -0.8]}
    disturbances:
      - {kind: force, vector: [0.02, 0, 0], shape: gust, start_s: 1.5, duration_s: 1}
    expect:
      bounded_ude:
        max_abs_roll_ref_deg: {below: 12}
        crashed: {equals: false}
    """
)

#: 600 s of hover: a run that is still flying when a test signals it.
LONG = """\
name: long
duration_s: 600
frame: paper
initial: {position_m: [0, 0, -0.8]}
expect:
  bounded_ude:
    crashed: {equals: false}
"""


def fill(disk: Path, leave: int = 0) -> None:
    """Fill ``disk`` up to ``leave`` bytes free (tmpfs: in whole 4 KiB pages); the
    ``tiny_disk`` fixture of tests/conftest.py is such a disk."""
    st = os.statvfs(disk)
    with open(disk / "fill", "wb") as f:
        free = st.f_bavail * st.f_frsize - leave
        with contextlib.suppress(OSError):  # tmpfs rounds to pages: the last one may not fit
            f.write(b"\0" * max(free, 0))


# --- the CLI in a subprocess --------------------------------------------------------------------


# The real CLI's main with a plain progress line every 0.05 s (instead of every 5 s), so that a
# test sees the moment a loop is flying: ``[sys.executable, "-c", CLI_WITH_FAST_PROGRESS,
# *args]``; nothing else differs from ``mambo-sim ARGS``.
CLI_WITH_FAST_PROGRESS = (
    "import sys, mambo_sim.progress as p; p.INTERVAL_S = 0.05; "
    "from mambo_sim.cli import main; sys.exit(main(sys.argv[1:]))"
)


def mambo(*args: str, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    """``mambo-sim ARGS`` in ``cwd`` (this interpreter, this environment)."""
    return subprocess.run(
        [sys.executable, "-m", "mambo_sim.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def env() -> dict[str, str]:
    """This environment with the checkout first on PYTHONPATH (for a subprocess run elsewhere)."""
    path = os.environ.get("PYTHONPATH", "")
    return dict(os.environ, PYTHONPATH=f"{path}{os.pathsep}{ROOT}" if path else str(ROOT))


def popen_with_default_sigint(args, **kwargs) -> subprocess.Popen:
    """Popen whose child gets the default SIGINT action.

    A process started in the background (``&``) by a non-interactive shell ignores SIGINT,
    and an ignored signal stays ignored across exec: then Python installs no Ctrl-C handler
    in the child.  A Python-level handler in the parent is reset to the default by exec, so
    one is installed just for the spawn (no ``preexec_fn``: it is unsafe with threads).
    """
    previous = signal.getsignal(signal.SIGINT)
    if previous is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return subprocess.Popen(args, start_new_session=True, **kwargs)
    finally:
        if previous is signal.SIG_IGN:
            signal.signal(signal.SIGINT, previous)


def _proc_status(pid: int) -> dict[str, str]:
    with open(f"/proc/{pid}/status", encoding="ascii") as f:
        return dict(line.rstrip("\n").split(":\t", 1) for line in f if ":\t" in line)


def wait_for_signal_handlers(proc: subprocess.Popen, timeout_s: float = 120.0) -> None:
    """Return once ``proc`` catches SIGTERM, as mambo-sim's ``main`` does from its first line
    (``SIGNALS.installed()``): the moment from which its exit codes are its own.  Before it
    the interpreter is still starting, a moment whose length depends only on the machine's
    load.  Read from the kernel (``/proc/PID/status``, SigCgt); AssertionError if ``proc``
    exits or ``timeout_s`` passes first."""
    bit = 1 << (signal.SIGTERM - 1)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            if int(_proc_status(proc.pid)["SigCgt"], 16) & bit:
                return
        except (FileNotFoundError, ProcessLookupError, KeyError):
            pass
        time.sleep(0.01)
    raise AssertionError(f"no SIGTERM handler in {proc.args} (exit {proc.poll()})")


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid`` so far, all its threads (``/proc/PID/stat``;
    readable until the process is reaped, so also of an exited, unwaited child)."""
    with open(f"/proc/{pid}/stat", encoding="ascii") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime, stime


def is_zombie(pid: int) -> bool:
    """``pid`` has exited and waits for its parent to reap it."""
    with open(f"/proc/{pid}/stat", encoding="ascii") as f:
        return f.read().rsplit(")", 1)[1].split()[0] == "Z"


def wait_until_flying(
    proc: subprocess.Popen, timeout_s: float
) -> tuple[list[str], threading.Thread]:
    """stderr's lines up to the first progress line with steps done (the loop is flying),
    read on a thread so that the wait has a deadline; the thread keeps reading to the end
    (join it after the exit: then the list holds the whole of stderr).  The CLI writes a
    progress line every 5 s to a pipe; ``CLI_WITH_FAST_PROGRESS`` every 0.05 s."""
    lines: list[str] = []
    flying = threading.Event()

    def read() -> None:
        for line in proc.stderr:
            lines.append(line)
            m = re.search(r"(\d+)/\d+ steps", line)
            if m and int(m.group(1)) > 0:
                flying.set()
        flying.set()  # EOF: the run ended before it was seen flying

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    flying.wait(timeout_s)
    return lines, reader


# --- results ------------------------------------------------------------------------------------


def close(a, b, rel: float = 1e-12) -> bool:
    """|a - b| <= rel * max(1, |a|) elementwise (NaN equal to NaN)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    same = (a == b) | (np.isnan(a) & np.isnan(b))
    return bool(np.all(same | (np.abs(a - b) <= rel * np.maximum(1.0, np.abs(a)))))


def summary_metrics(summary) -> dict:
    """A run's summary as JSON without what depends on the machine or the loop chosen."""
    out = summary.to_json()
    for k in ("wall_time_s", "real_time_factor", "loop", "loop_reason"):
        out.pop(k)
    return out


def assert_same_summary(a: dict, b: dict, rel: float = 1e-7) -> None:
    """Two ``summary_metrics``: the same keys, floats within ``rel`` (``close``), the rest
    equal, and the same expectations passed."""
    assert a.keys() == b.keys()
    for k in a:
        x, y = a[k], b[k]
        if k == "expectations":
            assert [e["passed"] for e in x] == [e["passed"] for e in y]
        elif isinstance(x, float) or (isinstance(x, list) and x and isinstance(x[0], float)):
            assert close(x, y, rel), (k, x, y)
        else:
            assert x == y, (k, x, y)
