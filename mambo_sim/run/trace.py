"""What a run keeps: the ``Trace`` of every physics step, the ``Result``, and their named arrays.

Both loops (``mambo_sim.run.simulate`` and the batch executor) write one row a step laid out
as ``row_layout`` says and turn the finished rows into a ``Trace`` with ``command_arrays``:
one definition of where each number sits.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

import numpy as np

from controllers.base import COMMAND_FIELDS, Command, Reference, State

if TYPE_CHECKING:  # annotations only: these modules import this one
    from mambo_sim.plant.camera import CameraFrames
    from mambo_sim.run.metrics import Summary
    from mambo_sim.scenario.spec import Scenario
    from mambo_sim.vision.session import VisionFrames


class NamedArrays(Mapping):
    """Named (n,) arrays with units, in order: a controller's declared signals over a run
    (``Trace.command.signals``), or a group of a read-back recording (``RecordedRun``).

    Read by name (``signals["k_b1"]``) or as an attribute (``signals.k_b1``); ``units`` maps
    each name to its unit.
    """

    __slots__ = ("_arrays", "units")

    def __init__(self, arrays: Mapping[str, np.ndarray], units: Mapping[str, str]) -> None:
        self._arrays = dict(arrays)
        self.units = dict(units)

    def __getitem__(self, name: str) -> np.ndarray:
        return self._arrays[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._arrays)

    def __len__(self) -> int:
        return len(self._arrays)

    def __getattr__(self, name: str) -> np.ndarray:
        if name.startswith("_"):  # unpickling looks up _arrays before it is set
            raise AttributeError(name)
        try:
            return self._arrays[name]
        except KeyError:
            known = ", ".join(self._arrays) or "none"
            raise AttributeError(f"no signal {name!r} (declared: {known})") from None

    def __getstate__(self):
        return self._arrays, self.units

    def __setstate__(self, state) -> None:
        self._arrays, self.units = state

    def __repr__(self) -> str:
        return f"NamedArrays({', '.join(f'{k} [{u}]' for k, u in self.units.items())})"


@dataclass(frozen=True)
class Channels:
    """One (n,) array per UDE channel: attitude in rad/s^2, position in m/s^2 (paper frame)."""

    phi: np.ndarray
    theta: np.ndarray
    psi: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray


@dataclass(frozen=True)
class Trace:
    """Every physics step of a run; row i is time t[i] = i * dt.

    ``state`` and ``reference`` are the controller's records with one (n,) array per field
    (paper frame, same units as the records).  ``command`` is a ``Command`` of (n,) arrays:
    ``F`` (N) and the torques (N m, FRD body) always; ``phi_r``, ``theta_r``, ``psi_r``
    (rad) None when the controller never gave them (NaN on the steps it did not);
    ``command.signals`` the controller's declared signals (``NamedArrays``).  Row i's
    command is the one applied over [t[i], t[i+1]) (held between control steps).
    """

    t: np.ndarray  # (n,) s
    state: State  # true plant state, paper frame
    reference: Reference
    command: Command
    thrust_cmd_N: np.ndarray  # (n, 4) rotor thrusts sent to the actuators (after clipping)
    thrust_N: np.ndarray  # (n, 4) rotor thrusts MuJoCo applied (differs with motor lag)
    rotor_speed_radps: np.ndarray  # (n, 4) sqrt(thrust / h_F)
    saturated: np.ndarray  # (n, 4) bool, rotor clipped by the mixer
    disturbance: Channels  # true injected disturbance of each channel (d_eta, d_xi)
    qpos: np.ndarray  # (n, 7) MuJoCo world z-up, quaternion wxyz: for drawing
    wrench_world: np.ndarray  # (n, 6) applied disturbance force (N) and torque (N m), z-up
    # Set only when the scenario switches them on (None otherwise):
    measured: State | None = None  # what the controller was given (sensors:), paper frame
    pose_updated: np.ndarray | None = None  # (n,) bool, the held pose estimate was refreshed
    plant_wrench_world: np.ndarray | None = None  # (n, 6) gyroscopic + drag + ground effect

    @property
    def signals(self) -> NamedArrays:
        """The controller's declared signals (``command.signals``)."""
        return cast(NamedArrays, self.command.signals)  # a Command of (n,) arrays

    def to_arrow(self):
        """Every series as a pyarrow Table, the columns ``mambo-sim export`` writes
        (mambo_sim.recording.tables: ``sim_time`` in s, then ``<entity>/<series>``, each
        field's unit in its metadata)."""
        from mambo_sim.recording.tables import trace_table

        return trace_table(self)

    def to_pandas(self):
        """``to_arrow()`` as a pandas DataFrame (needs pandas installed)."""
        from mambo_sim.recording.tables import to_pandas

        return to_pandas(self.to_arrow())


@dataclass(frozen=True)
class Result:
    """A run: what was flown, by which controller, its trace and its summary."""

    scenario: Scenario
    controller: str  # the controller's name: a built-in name or a ``module:Class`` type
    trace: Trace
    summary: Summary
    camera: CameraFrames | None = None  # when the scenario has camera:
    vision: VisionFrames | None = None  # when it has vision:


def row_layout(nsignals: int) -> dict[str, slice]:
    """Column slice of each part of a recorded step: ``[state | command | signals | thrust_cmd
    | thrust | qpos | saturation mask]``; command is ``COMMAND_FIELDS`` (NaN for a reference
    the controller did not give)."""
    widths = {
        "state": len(State._fields),
        "command": len(COMMAND_FIELDS),
        "signals": nsignals,
        "thrust_cmd": 4,
        "thrust": 4,
        "qpos": 7,
        "sat": 1,
    }
    stops = itertools.accumulate(widths.values())
    return {k: slice(stop - w, stop) for (k, w), stop in zip(widths.items(), stops, strict=True)}


def command_arrays(
    command: Sequence[np.ndarray] | np.ndarray,
    signals: Sequence[np.ndarray] | np.ndarray,
    units: Mapping[str, str],
) -> Command:
    """The trace's ``Command`` from the (n,) columns of ``COMMAND_FIELDS`` and of the signals
    (in the order of ``units``): a reference column that is NaN throughout becomes None."""
    F, tp, tt, ts, *refs = command
    kept = [None if (len(a) and np.isnan(a).all()) else a for a in refs]
    # Command's fields hold (n,) arrays here, not the floats its annotations name.
    return Command._make(
        (F, tp, tt, ts, *kept, NamedArrays(dict(zip(units, signals, strict=True)), units))
    )


def true_disturbance(state: State, wrench: np.ndarray, plant, dist, k: int) -> Channels:
    """The injected disturbance as the paper's d terms: d_xi = F/m (NED), d_eta = W I^-1 tau."""
    if k == 0 or not dist.active:
        z = np.zeros(k)
        return Channels(z, z.copy(), z.copy(), z.copy(), z.copy(), z.copy())
    m = plant.mass_kg
    phi, theta, psi = state.phi, state.theta, state.psi
    cphi, sphi = np.cos(phi), np.sin(phi)
    cth, sth = np.cos(theta), np.sin(theta)
    cps, sps = np.cos(psi), np.sin(psi)
    # R = R_z(psi) R_y(theta) R_x(phi): FRD body in NED, stacked (k, 3, 3).
    R = np.stack(
        [
            np.stack([cps * cth, cps * sth * sphi - sps * cphi, cps * sth * cphi + sps * sphi], -1),
            np.stack([sps * cth, sps * sth * sphi + cps * cphi, sps * sth * cphi - cps * sphi], -1),
            np.stack([-sth, cth * sphi, cth * cphi], -1),
        ],
        axis=1,
    )
    flip = np.array([1.0, -1.0, -1.0])  # z-up world -> NED
    tau_body = np.einsum("kji,kj->ki", R, wrench[:, 3:] * flip)  # R^T tau_ned
    Ix, Iy, Iz = plant.inertia_kgm2
    wp, wq, wr = tau_body[:, 0] / Ix, tau_body[:, 1] / Iy, tau_body[:, 2] / Iz
    tth = sth / cth
    # eta_ddot gets W(phi, theta) I^-1 tau (frames.euler_rates_from_body_rates, vectorised)
    d_phi = wp + (sphi * wq + cphi * wr) * tth
    d_theta = cphi * wq - sphi * wr
    d_psi = (sphi * wq + cphi * wr) / cth
    force_ned = wrench[:, :3] * flip
    return Channels(
        d_phi, d_theta, d_psi, force_ned[:, 0] / m, force_ned[:, 1] / m, force_ned[:, 2] / m
    )
