"""The step loop: measure -> controller.update -> mixer -> ctrl -> mj_step, and its Trace.

Nothing flows backwards: the loop writes one row of preallocated arrays per physics step;
metrics and recordings read the finished (or interrupted) Trace.  The loop touches plain
floats and preallocated arrays only; what is switched off costs nothing, because the loop
is chosen before it starts: the compiled loop (mambo_sim.fast) for the paper's cascades
without vision, the same bits as the Python loop; else the Python loop ``_loop``, one
composition of the stages whose optional ones (disturbance, plant effects
mambo_sim.plant.aero, sensors mambo_sim.plant.sensors, vision) are chosen before the loop
(an absent one costs a test of None a step).  The camera (mambo_sim.plant.camera) renders
after the loop from the Trace; vision (mambo_sim.vision), which can change the flight,
renders inside ``_loop``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import inspect
import itertools
import math
import os
import struct
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from typing import cast

import mujoco
import numpy as np

from controllers.base import Reference, State
from controllers.mixer import mix_thrusts
from mambo_sim.errors import ControllerError, ExpectationWarning, Terminated, YawMapWarning
from mambo_sim.fast import kernels as fast_kernels
from mambo_sim.fast import loop as fast_loop
from mambo_sim.pipeline.stages import crash_screen, disturbance_wrench
from mambo_sim.plant.aero import effects_params, plant_effects
from mambo_sim.plant.build import Plant, build_plant
from mambo_sim.plant.disturbances import DisturbanceSeries, disturbance_series
from mambo_sim.plant.frames import (
    mujoco_from_state,
    state_from_mujoco,
)
from mambo_sim.plant.mjlib import timers_off
from mambo_sim.plant.sensors import Sensors, build_sensors
from mambo_sim.run.controllers import (
    build_controller,
    build_from,
    check_controller,
    controller_context,
    scenario_params,
)
from mambo_sim.run.eligibility import compiled_ineligibility
from mambo_sim.run.metrics import first_divergent_row, summarize, unchecked_expectations
from mambo_sim.run.references import (
    HeldReferences,
    reference_steps,
    to_paper_vec,
    to_paper_yaw,
)
from mambo_sim.run.storage import TraceStore
from mambo_sim.run.trace import (
    Channels,
    Result,
    Trace,
    command_arrays,
    row_layout,
    true_disturbance,
)
from mambo_sim.run.yaw import yaw_warnings
from mambo_sim.signals import SIGNALS

__all__ = [
    "Channels",
    "Result",
    "RowBuffer",
    "Terminated",
    "Trace",
    "crash_reason",
    "disturbance_applier",
    "initial_state",
    "place_at_start",
    "simulate",
]


_NAN = math.nan


ProgressFn = Callable[[int, int], None]


def simulate(
    scenario,
    *,
    controller=None,
    params: dict | None = None,
    progress: ProgressFn | None = None,
    live=None,
    compiled: bool | None = None,
    trace_on_disk: bool | None = None,
    trace_dir: str | os.PathLike | None = None,
) -> Result:
    """Fly one scenario with one controller and return the ``Result``.

    ``controller``: None (the scenario's ``controller.type`` with its ``controller.params``),
    a built-in name (``bounded_ude``, ``ude``, ``saturated_ude``, ``pid``), a plug-in type
    ``"package.module:ClassName"``, a controller class, or a controller object flown as it
    is (after its ``reset``).  Names and classes are built as ``factory(context=
    controller_context(scenario), **params)``; ``params`` default to the scenario's
    ``controller.params`` when the type is the scenario's own, else none.  A controller
    that cannot be loaded or built raises ``ControllerError``.

    Ctrl-C (KeyboardInterrupt) or ``Terminated`` (raised by a SIGTERM handler, as the CLI
    installs) stops the loop; the result then holds everything simulated until then and
    ``summary.interrupted`` is set.  A yaw the paper's yaw map was measured not to
    tolerate gives a ``YawMapWarning`` (``mambo_sim.run.yaw.yaw_warnings``).
    ``live`` (a ``mambo_sim.recording.live.LiveStream``) streams the rows to a viewer while
    the loop runs, through the progress hook.

    ``compiled``: None (default) flies the compiled loop (``mambo_sim.fast``) whenever it can
    (the paper's cascades, with any disturbances, plant effects and sensors, without
    vision) and the Python loop
    otherwise; False always the Python loop; True the compiled loop or a ValueError saying
    why not.  ``summary.loop`` says which flew it, ``summary.loop_reason`` why the Python
    loop did.  Both give the same bits.
    """
    ctrl, name = _controller_of(scenario, controller, params)

    # A controller object brings its own map: only the yaw-step warning applies to it.
    built_here = controller is None or isinstance(controller, str)
    for message in yaw_warnings(scenario, name if built_here else ""):
        warnings.warn(message, YawMapWarning, stacklevel=2)
    unchecked = unchecked_expectations(scenario, name)
    if unchecked is not None:
        warnings.warn(unchecked, ExpectationWarning, stacklevel=2)
    plant = build_plant(scenario)
    m, d = plant.model, plant.data
    dt = scenario.physics.timestep_s
    n = scenario.n_steps
    decim = scenario.control_decimation
    t = np.arange(n) * dt
    refs = reference_steps(scenario, t)
    dist = disturbance_series(scenario, t, plant_mass_kg=plant.mass_kg)
    effects = plant_effects(plant, scenario.plant)
    sensors = build_sensors(scenario, n, dt)
    vision = None
    if getattr(scenario, "vision", None) is not None:
        from mambo_sim.vision.session import build_vision  # OpenGL and OpenCV only when asked

        vision = build_vision(plant, scenario, n, dt)
    units = dict(getattr(ctrl, "signals", None) or {})
    loop_reason = (
        "compiled=False"
        if compiled is False
        else compiled_ineligibility(ctrl, vision=vision is not None)
    )
    if compiled is True and loop_reason is not None:
        raise ValueError(f"compiled=True: the compiled loop cannot fly this run ({loop_reason})")
    fast = None
    state0 = place_at_start(plant, scenario)
    # MuJoCo's profiling clock off while the run flies: a third of mj_step (plant/mjlib.py)
    with caught_mujoco_warnings() as warned, timers_off():
        mujoco.mj_forward(m, d)
        buf = RowBuffer(
            n,
            units,
            measured=sensors is not None,
            effects=effects is not None,
            store=_trace_store(scenario, trace_on_disk, trace_dir, compiled=loop_reason is None),
            by_column=loop_reason is None,
        )
        if live is not None:  # sends the rows written so far, in chunks, from the progress hook
            progress = live.attach(buf, refs, plant, dt, progress)
        progress = _divergence_guard(scenario, buf, refs, n, progress)
        start = time.perf_counter()
        interrupted = False
        fault = None  # a ControllerError: the controller failed in flight
        done = 0
        ref_array = None
        try:
            SIGNALS.unsettle()  # a signal since the last run ended: raised here, before flying
            reset = getattr(ctrl, "reset", None)
            if reset is not None:
                try:
                    reset(0.0, state0, refs[0] if n else Reference(state0.x, state0.y, state0.z))
                except (KeyboardInterrupt, Terminated):
                    raise
                except BaseException as exc:
                    raise _InFlight(0.0, _NOTHING, exc, call="reset") from None
            reason = warning_crash(warning_stats(d))  # the set-up's mj_forward
            if reason is None and loop_reason is None:
                ref_array = buf.reference_array(refs, n)  # the compiled loop's, then the Trace's
                fast = fast_loop.CompiledLoop(
                    plant,
                    ctrl,
                    ref_array,
                    dist,
                    buf.wrench,
                    buf.packed,
                    buf.COLUMNS,
                    decim,
                    dt,
                    plant.hover_ctrl_N,
                    effect_rows=buf.effects,
                    effects=effects_params(plant, scenario.plant),
                    sensors=sensors,
                    measured_rows=buf.measured,
                )
                fast.load()  # the machine code: from the cache, or compiled (announced) once
                start = time.perf_counter()
                done, reason = _loop_compiled(fast, plant, buf, n, progress)
            elif reason is None:
                done, reason = _loop(
                    plant,
                    ctrl,
                    refs,
                    dist,
                    buf,
                    n,
                    decim,
                    dt,
                    progress,
                    warned,
                    effects=effects,
                    sensors=sensors,
                    vision=vision,
                )
        except (KeyboardInterrupt, Terminated):
            interrupted = True
            done = buf.rows
            reason = warning_crash(warning_stats(d))  # a step that failed, then Ctrl-C
        except _InFlight as exc:
            fault = exc.error(name, units)
            done, reason = buf.rows, None
        except _Diverged:  # judge.stop_at_divergence: the summary says diverged
            done = buf.rows
            reason = warning_crash(warning_stats(d))
        except (TypeError, ValueError, struct.error) as exc:
            if not _raised_in_loop(exc):
                raise
            # packing the command's row: signals that are not the declared floats
            fault = _InFlight(buf.rows * dt, True, exc).error(name, units)
            done, reason = buf.rows, None
        finally:
            if vision is not None:
                vision.close()
    # The loop is over: a signal from here waits until the caller has printed and written
    # this run's outputs (its next SIGNALS.hold ends) or the next run starts.
    SIGNALS.settle()
    with SIGNALS.hold(defer=True):
        wall = time.perf_counter() - start
        cut = _cut_at_divergence(scenario, buf, refs, done)
        if cut is not None and cut < done:  # diverged first: what came after is not flown
            done, reason = cut, None
            buf.rows = done
        if live is not None:
            live.finish(done)
        crash_time = None
        if reason is not None:
            crash_time = float(t[done - 1]) if done else 0.0
        trace = buf.trace(done, t, plant, dist, refs, sensors, ref_array=ref_array)
        # the loop's rows (also held by the compiled loop) go before the summary's temporaries
        loop = "python" if fast is None else "compiled"
        del buf, fast, ref_array, refs
        frames = vision.frames() if vision is not None else None
        summary = summarize(
            scenario=scenario,
            controller=name,
            trace=trace,
            wall_time_s=wall,
            crash_reason=reason,
            crash_time_s=crash_time,
            interrupted=interrupted,
            vision=frames,
            controller_error=None if fault is None else str(fault),
        )
        summary = dataclasses.replace(summary, loop=loop, loop_reason=loop_reason)
    camera = None
    if getattr(scenario, "camera", None) is not None:
        from mambo_sim.plant.camera import record_camera  # OpenGL only when a camera is asked for

        s = trace.state
        rates_flu = np.column_stack([s.p, -s.q, -s.r]) if done else np.zeros((0, 3))
        camera = record_camera(plant, scenario.camera, trace.t, trace.qpos, rates_flu, dt)
    result = Result(
        scenario=scenario,
        controller=name,
        trace=trace,
        summary=summary,
        camera=camera,
        vision=frames,
    )
    if fault is not None:
        fault.result = result  # the flight so far, for the caller to summarise and record
        raise fault
    return result


#: What the compiled loop's NAN_WRENCH status means (the Batch executor says the same).
NAN_WRENCH_MESSAGE = (
    "its wrench (F, tau_phi, tau_theta, tau_psi) was not finite (NaN), "
    "so the mixer cannot turn it into rotor thrusts"
)
_NOTHING = object()  # what a controller's call returned before it returned
_COMMAND_FIELDS = ("F", "tau_phi", "tau_theta", "tau_psi", "phi_r", "theta_r", "psi_r")


class _InFlight(Exception):  # noqa: N818 - the loops' marker; simulate raises ControllerError
    """A loop's note that the controller failed at ``t_s``: ``cause`` is what its call
    raised (or what unpacking / packing its return value raised: ``returned`` set), None
    when it returned a non-finite value."""

    def __init__(
        self,
        t_s: float,
        returned,
        cause: BaseException | None,
        *,
        call: str = "update",
        message: str | None = None,
    ) -> None:
        super().__init__(t_s)
        self.t_s, self.returned, self.cause, self.call = t_s, returned, cause, call
        self.message = message

    def error(self, name: str, units: dict) -> ControllerError:
        """The ``ControllerError`` of controller ``name`` (declared ``signals``: ``units``)."""
        field = None
        if self.message is not None:
            message = self.message
        elif self.returned is _NOTHING:  # its call raised
            message = f"{self.call}() raised {type(self.cause).__name__}: {self.cause}"
        elif self.cause is None:  # a Command with a NaN or an infinity
            fields = zip(_COMMAND_FIELDS, self.returned[: len(_COMMAND_FIELDS)], strict=True)
            field, value = next((f, v) for f, v in fields if v is not None and v - v != 0.0)
            message = (
                f"update() returned {field} = {value!r}; expected finite floats (NaN "
                "and +-inf are refused, never clipped)"
            )
        else:
            got = "" if self.returned is True else f"got a {type(self.returned).__name__}: "
            message = (
                f"update() must return a Command(F, tau_phi, tau_theta, tau_psi, phi_r, "
                f"theta_r, psi_r, signals) of floats with {len(units)} signals "
                f"({', '.join(units) or 'none declared'}); {got}{self.cause}"
            )
        # the cause is the controller's own exception, not the loop's check of its value
        return ControllerError(
            message,
            controller=name,
            t_s=self.t_s,
            field=field,
            cause=self.cause if self.returned is _NOTHING else None,
        )


def _trace_store(
    scenario, on_disk: bool | None, directory, *, compiled: bool = False
) -> TraceStore:
    """Where this run's rows and Trace go (``simulate``'s ``trace_on_disk``, ``trace_dir``;
    ``compiled``: the compiled loop flies it)."""
    if on_disk is False:
        return TraceStore()
    from mambo_sim.errors import ResourceError
    from mambo_sim.run.memory import check_runs

    source = f"scenario {scenario.name!r}"
    try:
        placement = check_runs(
            [scenario], source=source, on_disk=on_disk, directory=directory, compiled=compiled
        )
    except ResourceError:
        if on_disk:
            raise
        return TraceStore()  # fits nowhere: in memory, as every run was before (the CLI refuses)
    return TraceStore(placement.directory)


def controller_name(ctrl) -> str:
    """A controller object's name: its ``name`` attribute, else ``module:Class``."""
    name = getattr(ctrl, "name", None)
    if isinstance(name, str) and name:
        return name
    cls = ctrl if inspect.isclass(ctrl) else type(ctrl)
    return f"{cls.__module__}:{cls.__qualname__}"


def _controller_of(scenario, controller, params) -> tuple[object, str]:
    """The controller object to fly and its name (``simulate``'s ``controller`` argument)."""
    if controller is None or isinstance(controller, str):
        type_ = controller or scenario.controller.type
        where = "controller.type" if type_ == scenario.controller.type else "controller"
        kw = scenario_params(scenario, type_) if params is None else dict(params)
        return build_controller(type_, controller_context(scenario), kw, where=where), type_
    if inspect.isclass(controller):
        name = controller_name(controller)
        kw = {} if params is None else dict(params)
        return build_from(
            controller, name, controller_context(scenario), kw, where="controller"
        ), name
    if params:
        raise ControllerError(
            "params go to a controller the testbed builds (a name, a type or "
            "a class); this one is built already",
            file="params",
        )
    check_controller(controller, controller_name(controller), where="controller")
    return controller, controller_name(controller)


def _raised_in_loop(exc: BaseException) -> bool:
    """The exception's innermost frame is one of the loops themselves (not a call from them)."""
    tb = exc.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    return tb is not None and tb.tb_frame.f_code is _loop.__code__


def place_at_start(plant: Plant, scenario) -> State:
    """Put the plant in the scenario's initial state, the rotors at hover thrust (the caller
    then runs ``mj_forward``); returns that state."""
    m, d = plant.model, plant.data
    state0 = initial_state(scenario)
    qpos0, qvel0 = mujoco_from_state(state0)
    d.qpos[:] = qpos0
    d.qvel[:] = qvel0
    d.ctrl[:] = plant.hover_ctrl_N
    if m.na:
        d.act[:] = plant.hover_ctrl_N  # rotors already spinning at hover
    return state0


def initial_state(scenario) -> State:
    """The state a run starts in: the scenario's initial position, velocity and yaw, level."""
    x, y, z = to_paper_vec(scenario.frame, scenario.initial.position_m)
    vx, vy, vz = to_paper_vec(scenario.frame, scenario.initial.velocity_mps)
    psi = to_paper_yaw(scenario.frame, scenario.initial.yaw_deg)
    return State(x, y, z, vx, vy, vz, 0.0, 0.0, psi, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


class RowBuffer:
    """Preallocated per-step rows; ``rows`` counts the rows written.

    The loops write one packed row a step, laid out as ``trace.row_layout`` says (``ROW``),
    with one ``struct.pack_into``: several times cheaper a step than six numpy row
    assignments from Python floats.  ``units`` are the controller's declared signals.
    ``store`` (``mambo_sim.run.storage.TraceStore``) allocates the rows and the Trace built
    from them: in memory (default), or in files when the trace goes to disk.
    """

    def __init__(
        self,
        n: int,
        units: dict[str, str],
        *,
        measured: bool = False,
        effects: bool = False,
        store: TraceStore | None = None,
        by_column: bool = False,
    ) -> None:
        self.units = units
        self.store = store if store is not None else TraceStore()
        self.COLUMNS = row_layout(len(units))
        self.WIDTH = max(c.stop for c in self.COLUMNS.values())
        self.ROW = struct.Struct(f"<{self.WIDTH}d")
        # by_column (the compiled loop): the rows are a transposed view of a (width, n)
        # array, so that the Trace's per-field arrays are its rows, no copy of the run.  Not
        # zeroed (a cost that grows with the run): every row is written before anything
        # reads it (the Trace, the live view and a sensor delay read only rows below
        # ``rows``).
        self._by_column = self.store.empty((self.WIDTH, n)) if by_column else None
        self.packed = (
            self._by_column.T if self._by_column is not None else self.store.zeros((n, self.WIDTH))
        )
        # what pack_into writes (the Python loops'; a by-column buffer has no row bytes)
        self.view = None if by_column else self.packed.data.cast("B")
        self.wrench = self.store.zeros((n, 6))
        self.measured = self.store.zeros((n, len(State._fields))) if measured else None
        self.effects = self.store.zeros((n, 6)) if effects else None
        self.rows = 0

    def reference_array(self, refs: list, k: int) -> np.ndarray:
        """The first k references as a (k, 12) array in this buffer's store."""
        if not self.store.on_disk:
            return _reference_rows(refs, slice(0, k))
        out = self.store.zeros((k, len(Reference._fields)))
        for s in self.store.blocks(k):
            out[s] = _reference_rows(refs, s)
        return out

    def trace(
        self,
        k: int,
        t: np.ndarray,
        plant: Plant,
        dist: DisturbanceSeries,
        refs: list,
        sensors: Sensors | None = None,
        *,
        ref_array: np.ndarray | None = None,
    ) -> Trace:
        """The Trace of the first ``k`` rows; ``ref_array`` the references as a (>= k, 12)
        array when the loop made one already (``reference_array``)."""
        store = self.store
        # One transposed copy: every per-field array is then a contiguous row of it.
        if self._by_column is not None and k == len(self.packed):
            cols = self._by_column
        else:
            cols = store.transposed(self.packed, k)
        part = {name: cols[c] for name, c in self.COLUMNS.items()}
        state = State(*part["state"])
        command = command_arrays(part["command"], part["signals"], self.units)
        h_F = plant.constants.h_F
        bits = np.arange(4)

        def rows_of(s: slice) -> list[np.ndarray]:
            thrust = np.ascontiguousarray(part["thrust"][:, s].T)  # (k, 4) arrays stay row-major
            sat = part["sat"][0, s].astype(np.int8)
            return [
                np.ascontiguousarray(part["thrust_cmd"][:, s].T),
                thrust,
                np.sqrt(np.maximum(thrust, 0.0) / h_F),
                ((sat[:, None] >> bits) & 1).astype(bool),
                np.ascontiguousarray(part["qpos"][:, s].T),
                self.wrench[s].copy(),
            ]

        thrust_cmd, thrust, speed, saturated, qpos, wrench = store.computed(k, rows_of)
        effects = self.effects
        if ref_array is None:
            ref_array = self.reference_array(refs, k)
        reference = Reference(*store.transposed(ref_array, k))

        def disturbance_of(s: slice) -> list[np.ndarray]:
            sub = State._make(np.asarray(a)[s] for a in state)  # a Trace State of arrays
            return list(
                vars(true_disturbance(sub, wrench[s], plant, dist, s.stop - s.start)).values()
            )

        if k and dist.active:
            disturbance = Channels(*store.computed(k, disturbance_of))
        else:
            disturbance = Channels(*(store.zeros(k) for _ in range(6)))
        measured = None
        if self.measured is not None:
            measured = State(*store.transposed(self.measured, k))
        return Trace(
            t=store.computed(k, lambda s: [t[s].copy()])[0],
            state=state,
            reference=reference,
            command=command,
            thrust_cmd_N=thrust_cmd,
            thrust_N=thrust,
            rotor_speed_radps=speed,
            saturated=saturated,
            disturbance=disturbance,
            qpos=qpos,
            wrench_world=wrench,
            measured=measured,
            pose_updated=None if sensors is None else sensors.pose_update[:k].copy(),
            plant_wrench_world=None
            if effects is None
            else store.computed(k, lambda s: [effects[s].copy()])[0],
        )


def _reference_rows(refs: list, s: slice) -> np.ndarray:
    """References ``s`` as a (rows, 12) array.

    A step profile's (``HeldReferences``) from the few objects it repeats, instead of
    converting a tuple of 12 floats a step; a ``min_jerk`` profile's, a tuple of its own a
    step, element by element.
    """
    if isinstance(refs, HeldReferences):
        return refs.table(s)
    nf = len(Reference._fields)
    k = s.stop - s.start
    return np.fromiter(itertools.chain.from_iterable(refs[s]), float, k * nf).reshape(k, nf)


def checked_command(update, t: float, state: State, reference: Reference) -> tuple:
    """The Python loops' control stage: ``update(t, state, reference)`` and what it returned,
    checked, as ``(F, tau_phi, tau_theta, tau_psi, phi_r, theta_r, psi_r, signals)`` with the
    references not given as NaN (None in the Trace).  A fault of the controller's own (it
    raised, returned no Command, or a non-finite value: ``x - x == 0`` is false for NaN and
    +-inf) is an ``_InFlight`` at ``t``, which ``simulate`` turns into a ControllerError."""
    cmd = _NOTHING
    try:
        cmd = update(t, state, reference)
        F, tp, tt, ts, phi_r, theta_r, psi_r, sig = cmd
        ok = (
            F - F == 0.0
            and tp - tp == 0.0
            and tt - tt == 0.0
            and ts - ts == 0.0
            and (phi_r is None or phi_r - phi_r == 0.0)
            and (theta_r is None or theta_r - theta_r == 0.0)
            and (psi_r is None or psi_r - psi_r == 0.0)
        )
    except (KeyboardInterrupt, Terminated):
        raise
    except BaseException as exc:
        raise _InFlight(t, cmd, exc) from None
    if not ok:
        raise _InFlight(t, cmd, None)
    return (
        F,
        tp,
        tt,
        ts,
        _NAN if phi_r is None else phi_r,
        _NAN if theta_r is None else theta_r,
        _NAN if psi_r is None else psi_r,
        sig,
    )


def _loop(
    plant: Plant,
    ctrl,
    refs,
    dist: DisturbanceSeries,
    buf: RowBuffer,
    n: int,
    decim: int,
    dt: float,
    progress: ProgressFn | None,
    warned: list | tuple = (),
    *,
    effects=None,
    sensors: Sensors | None = None,
    vision=None,
) -> tuple[int, str | None]:
    """The Python loop: the stages composed once, each optional one (disturbance, plant
    effects, sensors, vision) chosen before the loop.  The controller gets the measured state
    (sensors, then vision's estimate), the crash check and the Trace the true one; the
    effects' wrench adds to the disturbance's; vision (mambo_sim.vision.session) renders and
    tracks at its frame steps and may replace the measured position with its estimate."""
    m, d = plant.model, plant.data
    mix, control, screen = mix_thrusts, checked_command, crash_screen  # the stages
    inv, lo, hi = plant.mixer.rows, plant.mixer.thrust_min_N, plant.mixer.thrust_max_N
    bid = plant.body
    step = mujoco.mj_step
    thrusts = (plant.hover_ctrl_N,) * 4
    pack, width = buf.ROW.pack_into, buf.ROW.size
    view = cast(memoryview, buf.view)  # a row buffer's (None only by column)
    # None exactly when there are no sensors (b_meas) or effects (b_eff: effects is None)
    b_meas, b_eff = buf.measured, cast(np.ndarray, buf.effects)
    apply = disturbance_applier(plant, dist, buf.wrench) if dist.active else None
    measure = sensors.measure if sensors is not None else None
    see = vision.step if vision is not None else None
    update = ctrl.update
    qpos_arr, qvel_arr = d.qpos, d.qvel  # live views of d: fetched once
    ctrl_arr = d.ctrl
    xfrc = d.xfrc_applied
    act_force = d.actuator_force
    report_every = max(n // 200, 1)
    mask = 0
    done = 0
    try:
        for i in range(n):
            qpos = qpos_arr.tolist()
            qvel = qvel_arr.tolist()
            state = state_from_mujoco(qpos, qvel)
            # The cheap screen, or a MuJoCo warning in the last step (``warned``: filled by
            # caught_mujoco_warnings); crash_reason then names it (or clears it).
            if screen(state, qpos, d.ncon) or warned:
                reason = crash_reason(state, d)
                if reason is not None:
                    return i, reason
            seen = state if measure is None else measure(i, state)
            if see is not None:
                seen = see(i, qpos, state, seen)
            if i % decim == 0:
                F, tp, tt, ts, phi_r, theta_r, psi_r, sig = control(update, i * dt, seen, refs[i])
                f0, f1, f2, f3, mask = mix(inv, lo, hi, F, tp, tt, ts)  # finite: checked
                thrusts = ctrl_arr[0], ctrl_arr[1], ctrl_arr[2], ctrl_arr[3] = f0, f1, f2, f3
            row = apply(i, d, state, xfrc, bid) if apply is not None else None
            if effects is not None:
                e = effects(qpos, qvel, thrusts, d)
                b_eff[i] = e
                if row is None:
                    xfrc[bid] = e
                else:
                    xfrc[bid] = (
                        row[0] + e[0],
                        row[1] + e[1],
                        row[2] + e[2],
                        row[3] + e[3],
                        row[4] + e[4],
                        row[5] + e[5],
                    )
            step(m, d)
            pack(
                view,
                i * width,
                *state,
                F,
                tp,
                tt,
                ts,
                phi_r,
                theta_r,
                psi_r,
                *sig,
                *thrusts,
                *act_force.tolist(),
                *qpos,
                mask,
            )
            if b_meas is not None:
                b_meas[i] = seen
            done = i + 1
            if i % report_every == 0:
                SIGNALS.check()  # a signal a C callback swallowed: raised here
                if progress is not None:
                    progress(i, n)
    finally:
        buf.rows = done
    if progress is not None:
        progress(n, n)
    return n, warning_crash(warning_stats(d))  # the last step's


def _loop_compiled(
    fast: fast_loop.CompiledLoop, plant: Plant, buf: RowBuffer, n: int, progress: ProgressFn | None
) -> tuple[int, str | None]:
    """``_loop`` in compiled chunks: the same rows, the same outcomes (a MuJoCo warning in a
    step ends the run after that step's row, as the Python loop's next screen does)."""
    d = plant.data
    # At most CHUNK_STEPS a call (~20 ms: progress and Ctrl-C wait that long at most), and
    # 16 calls for a short run (its progress still moves).  Each return to Python costs
    # ~15 us and takes the GIL back, which the live viewer's sender thread may hold for a
    # few ms: 200 returns a run (the Python loop's progress rate) cost 1 % of a run alone
    # and 10-15 % beside a live stream, 16 next to nothing.
    chunk = min(fast_loop.CHUNK_STEPS, max(n // 16, 1))
    i = 0
    skip = -1
    try:
        while i < n:
            SIGNALS.check()  # a signal a C callback swallowed (numba's cache): raised here
            i, status = fast.run(i, min(i + chunk, n), skip)
            skip = -1
            buf.rows = i
            if status == fast_kernels.SCREEN:
                reason = crash_reason(state_from_mujoco(d.qpos.tolist(), d.qvel.tolist()), d)
                if reason is not None:
                    return i, reason
                skip = i  # a false alarm of the cheap screen: go on from this very step
            elif status == fast_kernels.NAN_WRENCH:  # the cascade's own output: its fault
                raise _InFlight(
                    i * plant.model.opt.timestep, _NOTHING, None, message=NAN_WRENCH_MESSAGE
                )
            elif status == fast_kernels.WARNING:
                return i, warning_crash(warning_stats(d))
            if progress is not None:
                progress(i, n)
    finally:
        buf.rows = i
    return n, None


class _Diverged(Exception):  # noqa: N818 - an event, not an error
    """Raised from the progress hook to end a flight that diverged (caught in simulate)."""


def _divergence_guard(
    scenario, buf: RowBuffer, refs, n: int, progress: ProgressFn | None
) -> ProgressFn | None:
    """The progress hook, plus the early stop at divergence (``judge.stop_at_divergence``).

    Every loop calls the hook about 200 times a run (the compiled loop after each chunk);
    the guard tests the last row written against its reference with the divergence rule
    (``metrics.first_divergent_row``), so a flight stops within n/200 steps (or one chunk)
    of the first divergent row.  ``_cut_at_divergence`` then ends the trace at that row,
    whichever loop flew it (the batch too): the same rows, the same summary."""
    judge = getattr(scenario, "judge", None)
    if judge is None or not judge.stop_at_divergence or n == 0:
        return progress
    limit2 = judge.divergence_m**2
    col = buf.COLUMNS["state"].start  # x, y, z are the state's first three fields
    packed = buf.packed

    def guard(i: int, total: int) -> None:
        # the last row written: the compiled loop has set buf.rows (= i); the Python loops
        # call the hook after writing row i (_loop sets buf.rows only when it ends)
        row = buf.rows - 1 if buf.rows else i
        if 0 <= row < n:
            x, y, z = packed[row, col : col + 3].tolist()
            r = refs[row]
            if (x - r.x) ** 2 + (y - r.y) ** 2 + (z - r.z) ** 2 > limit2:
                raise _Diverged
        if progress is not None:
            progress(i, total)

    return guard


def _cut_at_divergence(scenario, buf: RowBuffer, refs, done: int) -> int | None:
    """The row count that ends the trace at its first divergent row (None: keep all)."""
    judge = getattr(scenario, "judge", None)
    if judge is None or not judge.stop_at_divergence or done == 0:
        return None
    col = buf.COLUMNS["state"].start
    for s in buf.store.blocks(done):
        k = first_divergent_row(
            judge.divergence_m, buf.packed[s, col : col + 3], _reference_rows(refs, s)[:, :3]
        )
        if k is not None:
            return s.start + k + 1
    return None


def crash_reason(state: State, d) -> str | None:
    """A MuJoCo warning, divergence, flip or floor impact, or None.

    ``d`` is the MjData (or anything with its ``ncon`` and ``warning``).  A warning comes
    first: it is the cause of whatever else the state shows.
    """
    reason = warning_crash(warning_stats(d))
    if reason is not None:
        return reason
    if not (
        math.isfinite(state.x)
        and math.isfinite(state.z)
        and math.isfinite(state.vz)
        and math.isfinite(state.phi)
        and math.isfinite(state.p)
    ):
        return "diverged (non-finite state)"
    # The body z axis pointing below the horizon: |phi| or |theta| past 90 deg.
    if math.cos(state.phi) * math.cos(state.theta) < 0.0:
        return (
            f"flipped (phi = {math.degrees(state.phi):.0f} deg, theta = "
            f"{math.degrees(state.theta):.0f} deg)"
        )
    if d.ncon:
        return f"hit the floor (altitude {-state.z:.3f} m)"
    return None


# --- MuJoCo's warnings: the crash rule every loop shares ----------------------------------------


def warning_crash(stats: Sequence[Sequence[int]]) -> str | None:
    """The crash rule for MuJoCo's own warnings: any warning counted is a crash; its reason.

    ``stats`` holds one ``(lastinfo, number)`` pair per ``mjtWarning``, in the order and
    layout of ``mjData.warning`` (``mjWarningStat`` is ``{int lastinfo; int number;}``):
    ``warning_stats(d)`` for an MjData, a ``(7, 2)`` row of ``mujoco.batch.Batch.warning``,
    or the struct read from raw memory by a compiled loop.  When MuJoCo meets a NaN, an
    infinity or a value above 1e10 in qpos, qvel or qacc it warns, *resets the state* and
    carries on; every step after that is not the scenario's flight, so a run must stop at
    the first warning (docs/architecture.md, "MuJoCo warnings").
    """
    for kind, (info, number) in enumerate(stats):
        if number:
            return "MuJoCo warning: " + mujoco.mju_warningText(kind, int(info)).rstrip(". ")
    return None


def warning_stats(d) -> list[tuple[int, int]]:
    """``d.warning`` of an MjData as ``(lastinfo, number)`` pairs.

    Through the list's ``lastinfo``/``number`` arrays; iterating ``d.warning`` itself
    costs hundreds of times more.  A stand-in without warnings (``warning = None`` or ``()``) has
    none.
    """
    w = d.warning
    if w is None:
        return []
    if hasattr(w, "number"):
        return list(zip(w.lastinfo.tolist(), w.number.tolist(), strict=True))
    return [tuple(x) for x in w]  # already (lastinfo, number) pairs, or none: ()


@contextlib.contextmanager
def caught_mujoco_warnings() -> Iterator[list[str]]:
    """MuJoCo's warning messages go into the yielded list instead of stdout and MUJOCO_LOG.TXT.

    The list is what the step loops screen every step (an empty list is false: ~10 ns).
    MuJoCo calls its handler the first time each kind of warning is counted in an MjData,
    during the step that met it.  The previous handler is restored afterwards.
    """
    caught: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(caught.append)
    try:
        yield caught
    finally:
        mujoco.set_mju_user_warning(previous)


def disturbance_applier(plant: Plant, dist: DisturbanceSeries, wrench: np.ndarray):
    """The per-step function that writes this run's disturbance into xfrc_applied."""
    fw, tw, fb, tb, eta = (
        dist.force_world,
        dist.torque_world,
        dist.force_body,
        dist.torque_body,
        dist.accel_eta,
    )
    Ix, Iy, Iz = plant.inertia_kgm2
    zero = (0.0, 0.0, 0.0)

    body = fb is not None or tb is not None or eta is not None
    with_eta = eta is not None

    def apply(i: int, d, state: State, xfrc, bid: int) -> tuple:
        # the one disturbance stage (pipeline.stages), as the compiled loop runs it
        row = disturbance_wrench(
            fw[i] if fw is not None else zero,
            tw[i] if tw is not None else zero,
            fb[i] if fb is not None else zero,
            tb[i] if tb is not None else zero,
            eta[i] if eta is not None else zero,
            d.xmat[bid].tolist() if body else zero,
            state.phi,
            state.theta,
            Ix,
            Iy,
            Iz,
            body,
            with_eta,
        )
        xfrc[bid] = row
        wrench[i] = row
        return row

    return apply
