"""A finished recording read back into a run of named arrays: ``read_recording``.

A ``RecordedRun`` is ``Trace``-like: one value per physics step (the stored rows restored
exactly, ``recording.tables``), grouped as the Trace groups them, in the Trace's units
(angles in rad again, though the file stores degrees) and the paper's frame.  What a
recording does not hold (velocities, Euler rates, body rates, the reference's
derivatives) is not in it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mambo_sim.errors import RecordingError
from mambo_sim.recording.entities import SIGNALS_ROOT
from mambo_sim.run.trace import NamedArrays

_RAD = math.pi / 180.0

# Trace group -> (field, recorded column, unit in the Trace, factor from the file's unit)
_GROUPS = {
    "state": (
        ("x", "position/x/x", "m", 1.0),
        ("y", "position/y/y", "m", 1.0),
        ("z", "position/z/z", "m", 1.0),
        ("phi", "attitude/roll/phi", "rad", _RAD),
        ("theta", "attitude/pitch/theta", "rad", _RAD),
        ("psi", "attitude/yaw/psi", "rad", _RAD),
    ),
    "reference": (
        ("x", "position/x_ref/x_r", "m", 1.0),
        ("y", "position/y_ref/y_r", "m", 1.0),
        ("z", "position/z_ref/z_r", "m", 1.0),
    ),
    "command": (
        ("F", "wrench/thrust/F", "N", 1.0),
        ("tau_phi", "wrench/torque/tau_phi", "N m", 1.0),
        ("tau_theta", "wrench/torque/tau_theta", "N m", 1.0),
        ("tau_psi", "wrench/torque/tau_psi", "N m", 1.0),
        ("phi_r", "attitude/roll/phi_r", "rad", _RAD),
        ("theta_r", "attitude/pitch/theta_r", "rad", _RAD),
        ("psi_r", "attitude/yaw_ref/psi_r", "rad", _RAD),
    ),
}


@dataclass(frozen=True)
class RecordedRun:
    """One run of a recording, one row per physics step; paper frame, SI units.

    ``state``: x, y, z (m, NED), phi, theta, psi (rad); ``reference``: x, y, z (m);
    ``command``: F (N), tau_phi, tau_theta, tau_psi (N m, FRD), and phi_r, theta_r, psi_r
    (rad) when the controller gave them; ``signals``: the controller's declared signals
    with their units; ``rotor_speed_radps``: (n, 4); ``columns``: every recorded series as
    the table ``mambo-sim export`` writes (``<entity>/<series>`` -> values, file units).
    """

    controller: str
    scenario: str
    summary: dict[str, Any]
    t: np.ndarray  # (n,) s
    state: NamedArrays
    reference: NamedArrays
    command: NamedArrays
    signals: NamedArrays
    rotor_speed_radps: np.ndarray
    columns: NamedArrays


def read_recording(path: Path | str, *, controller: str | None = None) -> RecordedRun:
    """The run of a recording (of a comparison: the one of ``controller``); ``RecordingError``
    for a file that is not a mambo-sim recording, or a controller it does not hold."""
    from mambo_sim.recording.tables import recording_tables, units

    path = Path(path)
    tables = recording_tables(path)
    if controller is None:
        if len(tables) > 1:
            raise RecordingError(
                f"{path}: holds {len(tables)} runs ({', '.join(tables)}); "
                "expected controller=<one of them>"
            )
        controller = next(iter(tables))
    if controller not in tables:
        raise RecordingError(
            f"{path}: no run of controller {controller!r} (it holds {', '.join(tables)})"
        )
    table = tables[controller]
    unit = units(table)
    cols = {name: table.column(name).to_numpy() for name in table.column_names}
    from mambo_sim.recording.reader import inspect_recording

    runs = inspect_recording(path).runs
    run = next((r for r in runs if r.get("controller") == controller), runs[0])
    groups = {}
    for group, fields in _GROUPS.items():
        arrays, gunits = {}, {}
        for field, col, u, factor in fields:
            if col in cols:
                arrays[field] = cols[col] * factor if factor != 1.0 else cols[col]
                gunits[field] = u
        groups[group] = NamedArrays(arrays, gunits)
    root = SIGNALS_ROOT.strip("/") + "/"
    sig = {k[len(root) :].split("/", 1)[0]: v for k, v in cols.items() if k.startswith(root)}
    sig_units = {k[len(root) :].split("/", 1)[0]: unit[k] for k in cols if k.startswith(root)}
    n = len(cols["sim_time"])
    speeds = [cols[f"rotors/speed/w{k}"] for k in range(1, 5) if f"rotors/speed/w{k}" in cols]
    rotor = np.column_stack(speeds) if len(speeds) == 4 else np.zeros((n, 0))
    return RecordedRun(
        controller=controller,
        scenario=str(run.get("scenario", "")),
        summary=run.get("summary", {}),
        t=cols["sim_time"],
        state=groups["state"],
        reference=groups["reference"],
        command=groups["command"],
        signals=NamedArrays(sig, sig_units),
        rotor_speed_radps=rotor,
        columns=NamedArrays(cols, unit),
    )
