"""The compiled step loop's Python side: what it can fly, and its arrays.

Which runs it flies, ``mambo_sim.run.eligibility.compiled_ineligibility`` says.
``CompiledLoop`` holds everything ``kernels.step_chunk`` reads
and writes for one run; ``mambo_sim.run.simulate`` drives it chunk by chunk (progress,
Ctrl-C and SIGTERM act between chunks of ``CHUNK_STEPS``, a fraction of a second) and turns its
statuses into the Python loop's outcomes.

MuJoCo errors: a raw ``mj_step`` cannot raise (an ``mju_error`` inside it would end the
process), so the loop feeds it only what the Python loop would: every input is checked
before it is written (the state screen, a NaN wrench stops the run, disturbance series are
checked finite when they are built), and MuJoCo's own warnings (``d.warning``, a bad qacc
for instance) are watched after every step and end the run as a crash.  What would be an
``mju_error`` in ``mj_step`` for a model that ``mj_forward`` accepted is an arena overflow,
which MuJoCo reports as a warning.

``d.ncon`` has no array view; it is read through its offset in ``mjData``, found from the
``timer`` array that precedes it (mjdata.h) and checked once a process on a model with a
known contact (``ncon_offset``).
"""

from __future__ import annotations

import ctypes
import functools
from typing import Any

import mujoco
import numpy as np

from controllers.base import COMMAND_FIELDS
from controllers.cascade import CascadeUDE
from mambo_sim.errors import ControllerError
from mambo_sim.fast.jit import announce_cold_compile, kernels, mj_step_address, plugin_kernels
from mambo_sim.fast.kernels import (
    N_CMD,
    N_REF,
    N_STATE,
    DisturbanceArrays,
    MixerArrays,
    MjArrays,
    RowArrays,
    SensorArrays,
)
from mambo_sim.plant.aero import N_EFFECTS, EffectsParams
from mambo_sim.signals import SIGNALS

#: Steps per call of the compiled kernel: Ctrl-C and progress wait at most one chunk.
CHUNK_STEPS = 2048


@functools.cache
def ncon_offset() -> int:
    """Byte offset of ``ncon`` in ``mjData``: right after ``timer[mjNTIMER]`` (mjdata.h),
    checked on a sphere resting in a plane (ncon 1) and a free sphere (ncon 0)."""
    xml = """<mujoco><worldbody><geom type="plane" size="1 1 .1"/>
             <body pos="0 0 {z}"><freejoint/><geom size=".1"/></body></worldbody></mujoco>"""
    offsets = set()
    for z, want in ((0.05, 1), (1.0, 0)):
        m = mujoco.MjModel.from_xml_string(xml.format(z=z))
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        timer = d.timer.duration
        off = timer.ctypes.data - d._address + len(d.timer) * timer.strides[0]
        got = ctypes.c_int.from_address(d._address + off).value
        if got != d.ncon or d.ncon != want:
            raise RuntimeError(
                f"mjData.ncon is not after mjData.timer here (read {got}, "
                f"ncon {d.ncon}): unknown MuJoCo layout"
            )
        offsets.add(off)
    if len(offsets) != 1:
        raise RuntimeError("mjData.ncon offset differs between models")
    return offsets.pop()


def ncon_view(d: mujoco.MjData) -> np.ndarray:
    """A (1,) int32 array over ``d.ncon`` (valid while ``d`` lives)."""
    return np.ctypeslib.as_array((ctypes.c_int * 1).from_address(d._address + ncon_offset()))


_EMPTY3 = np.zeros((0, 3))


class CompiledLoop:
    """One run's arrays for ``kernels.step_chunk``; ``run(i0, i1, skip)`` -> (i, status).

    ``effects``: the plant effects' parameters (``aero.effects_params``) or None; their
    wrench goes into ``effect_rows`` ((n, 6), ``RowBuffer.effects``) as the Python loop's.
    ``sensors``: a ``plant.sensors.Sensors`` or None; the measured states go into
    ``measured_rows`` ((n, 15), ``RowBuffer.measured``).
    """

    def __init__(
        self,
        plant,
        ctrl,
        refs: np.ndarray,
        dist,
        wrench: np.ndarray,
        rows: np.ndarray,
        cols: dict[str, slice],
        decim: int,
        dt: float,
        hover_N: float,
        *,
        effects: EffectsParams | None = None,
        effect_rows: np.ndarray | None = None,
        sensors=None,
        measured_rows: np.ndarray | None = None,
    ) -> None:
        m, d = plant.model, plant.data
        n = len(refs)
        self._plant = plant  # keeps the MjModel/MjData (and so the addresses) alive
        self._name = getattr(ctrl, "name", None) or type(ctrl).__name__
        self._plugin = None
        if type(ctrl) is CascadeUDE:
            self._k = kernels()  # the built-in cascade: the kernels compiled once for all
            params, cstate, n_cmd = ctrl.params, ctrl.controller_state, N_CMD
        else:  # a plug-in's compiled stages (controllers.compiled), after its reset
            self._plugin = ctrl.compiled_control()
            params, cstate = self._plugin.params, self._plugin.state
            n_cmd = len(COMMAND_FIELDS) + len(getattr(ctrl, "signals", None) or ())
            self._k = plugin_kernels(self._plugin.step, n_cmd, len(cstate))
        self._n_cmd = n_cmd
        values = tuple(float(v) for v in params)
        # a NamedTuple (CascadeParams, a plug-in's own) stays one: the stages read it by name
        make: Any = getattr(type(params), "_make", None)
        self._P: tuple = make(values) if make is not None else values
        self._C = np.array(cstate, dtype=float)
        self._hold = np.zeros(n_cmd + 5)  # held command, thrusts, saturation mask
        self._hold[n_cmd : n_cmd + 4] = hover_N
        self._refs = np.ascontiguousarray(refs, dtype=float)
        mixer = plant.mixer
        # controllers.mixer.mix_thrusts's matrix rows and limits, as tuples of floats
        self._inv = mixer.rows
        self._lo = tuple(float(v) for v in mixer.thrust_min_N)
        self._hi = tuple(float(v) for v in mixer.thrust_max_N)
        zeros = np.zeros((n, 3))

        def series(a):
            return zeros if a is None else np.ascontiguousarray(a, dtype=float)

        body_terms = (
            dist.force_body is not None
            or dist.torque_body is not None
            or (dist.accel_eta is not None)
        )
        self._dist_mode = 0 if not dist.active else (2 if body_terms else 1)
        # the arrays, then DisturbanceArrays of them (below)
        eta = _EMPTY3 if dist.accel_eta is None else series(dist.accel_eta)
        self._dist: Any = (
            series(dist.force_world),
            series(dist.torque_world),
            series(dist.force_body),
            series(dist.torque_body),
            eta,
        )
        self._inertia = np.array(plant.inertia_kgm2, dtype=float)
        if (effects is None) != (effect_rows is None):
            raise ValueError("effects and effect_rows go together")
        # without effects: a zero E of the same type (one compiled signature) and no rows
        self._E = EffectsParams._make(
            (float(v) for v in effects) if effects is not None else (0.0,) * N_EFFECTS
        )
        self._effect_rows = effect_rows if effect_rows is not None else np.zeros((0, 6))
        if (sensors is None) != (measured_rows is None):
            raise ValueError("sensors and measured_rows go together")
        self._sensors: tuple  # (delay steps, pose_update, pose_count, three noise arrays)
        self._measured: np.ndarray
        if sensors is None:  # empty arrays of the same types: one compiled signature
            self._sensors = (
                0,
                np.zeros(0, dtype=bool),
                np.zeros(0, dtype=np.int64),
                np.zeros((0, 6)),
                np.zeros((0, 3)),
                np.zeros((0, 3)),
            )
            self._measured = np.zeros((0, 15))
        else:
            self._sensors = (
                int(sensors.delay_steps),
                np.ascontiguousarray(sensors.pose_update, dtype=bool),
                np.ascontiguousarray(sensors.pose_count, dtype=np.int64),
                *(
                    np.ascontiguousarray(a, dtype=float)
                    for a in (sensors.pose_noise, sensors.attitude_noise, sensors.rate_noise)
                ),
            )
            assert measured_rows is not None  # the caller's rows for the measured state
            self._measured = measured_rows
        self._pose = np.zeros(6)  # the held pose estimate (sensors.Sensors.measure's)
        self._wrench = wrench
        self._rows = rows
        # the row layout (mambo_sim.run.trace.row_layout): the kernel writes the cascade's
        # command and its signals as one run of N_CMD columns
        if cols["signals"].start != cols["command"].stop or (
            cols["signals"].stop - cols["command"].start != n_cmd
        ):
            raise ValueError(f"row layout {cols}: command and signals are not {n_cmd} columns")
        self._cols = np.array(
            [cols[k].start for k in ("state", "command", "thrust_cmd", "thrust", "qpos", "sat")],
            dtype=np.int64,
        )
        self._decim = int(decim)
        self._dt = float(dt)
        self._fn = mj_step_address()
        self._m_addr = m._address
        self._d_addr = d._address
        self._d = d
        self._ncon = ncon_view(d)
        self._warn = d.warning.number
        self._warn0 = self._warn.copy()
        self._bid = int(plant.body)
        # the kernel's named argument groups (fast.kernels), built once: live views of d
        self._mj = MjArrays(
            self._fn,
            self._m_addr,
            self._d_addr,
            d.qpos,
            d.qvel,
            d.ctrl,
            d.xfrc_applied,
            d.xmat,
            d.actuator_force,
            d.act,
            self._ncon,
            self._warn,
            self._warn0,
            self._bid,
        )
        self._mixer = MixerArrays(self._inv, self._lo, self._hi)
        self._dist = DisturbanceArrays(self._dist_mode, *self._dist, self._inertia)
        self._sensors = SensorArrays(*self._sensors)
        self._out = RowArrays(
            self._rows, self._cols, self._wrench, self._effect_rows, self._measured
        )

    def load(self) -> None:
        """Get the machine code (run no step): loaded from the cache, or compiled once, which
        is announced on stderr.

        A signal waits for it (``SIGNALS.hold``: a fraction of a second from the cache,
        seconds for a cold compile): numba's compiler and cache cannot be interrupted cleanly.  A
        KeyboardInterrupt raised inside them lands in llvmlite's callbacks and finalizers
        ("Exception ignored ..." tracebacks, half-built objects) or in a cache file being
        written.  The signal is raised when the code is loaded, before the first step."""
        with SIGNALS.hold():
            announce_cold_compile([self._k.step_chunk])
            if self._plugin is not None:
                self._check_plugin()
            self.run(0, 0)

    def _check_plugin(self) -> None:
        """A plug-in's step compiles and returns what the loop writes (its state and
        command lengths), tried once on the first reference: else a ControllerError."""
        step = self._k.control_step
        state = (0.0,) * N_STATE
        ref = tuple(float(v) for v in self._refs[0]) if len(self._refs) else (0.0,) * N_REF
        where = f"{self._name}: compiled_control().step"
        try:
            cstate, cmd = step(self._P, tuple(self._C.tolist()), state, ref)
        except Exception as exc:  # numba's TypingError and the like: the plug-in's fault
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise ControllerError(
                f"{where} does not compile or run in numba's nopython mode: {first}",
                controller=self._name,
            ) from exc
        if len(cstate) != len(self._C) or len(cmd) != self._n_cmd:
            raise ControllerError(
                f"{where} returned a state of {len(cstate)} floats (expected "
                f"{len(self._C)}, as CompiledControl.state) and a command of {len(cmd)} "
                f"(expected {self._n_cmd}: F, 3 torques, 3 references and the "
                f"{self._n_cmd - len(COMMAND_FIELDS)} declared signals)",
                controller=self._name,
            )

    def run(self, i0: int, i1: int, skip_screen: int = -1) -> tuple[int, int]:
        """Steps ``i0 .. i1 - 1`` (fewer on a status other than DONE)."""
        i, status = self._k.step_chunk(
            i0,
            i1,
            skip_screen,
            self._decim,
            self._dt,
            self._P,
            self._C,
            self._hold,
            self._pose,
            self._refs,
            self._mj,
            self._mixer,
            self._dist,
            self._E,
            self._sensors,
            self._out,
        )
        return int(i), int(status)

    def new_warnings(self) -> list[int]:
        """Indices of the MuJoCo warnings raised since the loop started."""
        return [k for k in range(len(self._warn)) if self._warn[k] != self._warn0[k]]
