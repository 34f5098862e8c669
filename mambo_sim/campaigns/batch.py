"""Many variants with one ``mujoco.batch.Batch``: ``simulate()`` for a whole campaign at once.

``simulate_batch(scenarios)`` gives every scenario the ``Result`` that ``simulate()`` gives
it: the same initial state, hover controls, controller reset, control decimation, mixer,
crash rule and Trace, with the physics of all variants stepped by one ``Batch`` (C++, per
simulation models through ``Batch.set_models``, so each variant flies its own compiled
plant) and, between the Batch's steps, the stages every loop runs, for every variant in a
loop over variants (``mambo_sim.fast.kernels.sense_variants``: the state conversion and the
crash screen; ``control_variants``: ``controllers.cascade.cascade_step`` and the mixer
``controllers.mixer.mix_thrusts``; compiled with numba when it is there, plain Python
otherwise).  A Batch step is bit for bit an ``mj_step`` and the stages are the same
functions, so a variant's numbers are those of ``simulate()`` exactly (with numpy's SIMD
functions on or off, checked on two shipped flights: the state conversion is the scalar
one now; the workers still run with ``exact_numpy_env``, as before).

What batches: no plant effects (``mambo_sim.plant.aero``), no sensors, no camera, disturbances in
the world frame only (force, torque, accel_xi: a wrench series known before the run, written
into a bound ``xfrc_applied``), one of the paper's cascades; variants are grouped
by time step, integrator, steps, control decimation, controller and model sizes.  Every
other scenario, and any group ``Batch`` refuses, runs through ``simulate()`` itself.
``run.eligibility.batch_ineligibility`` says why a scenario does not batch.

Memory: a chunk of ``batch_size`` variants keeps its steps in (steps, fields, nsim) arrays,
about 440 bytes a step a variant (11 MB for 25 000 steps), plus each variant's compiled
model while it flies (without textures, since nothing renders: ``plant.build_plant``), and
is summarised before the next chunk starts: 1.5 GB for the largest worker of the 1000-variant
campaign at the default 128 a chunk (measured; 4.3 GB a worker at 256 with textured models).

``campaigns.batch_executor`` runs it in worker processes: ``BatchExecutor`` is the sweep's
``Executor`` on top of it (``mambo-sim sweep --executor batch``), ``run_batch_jobs`` a worker's
chunk of jobs; their names are importable from here too (``__getattr__``, without an import
circle: that module imports this one).
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from controllers.base import COMMAND_FIELDS, Reference, State
from controllers.cascade import UDE_SIGNALS
from mambo_sim.errors import ControllerError, SweepError
from mambo_sim.plant.aero import plant_effects
from mambo_sim.plant.build import Plant, build_plant
from mambo_sim.plant.disturbances import disturbance_series
from mambo_sim.plant.frames import mujoco_from_state
from mambo_sim.plant.mjlib import timers_off
from mambo_sim.run.controllers import build_controller, controller_context, scenario_params
from mambo_sim.run.eligibility import batch_ineligibility
from mambo_sim.run.metrics import Summary, summarize
from mambo_sim.run.references import reference_steps

# One definition each of the initial state and the crash rules (simulate.py), the Trace and
# the true disturbance (trace.py).
from mambo_sim.run.simulate import (
    NAN_WRENCH_MESSAGE,
    Terminated,
    caught_mujoco_warnings,
    crash_reason,
    initial_state,
    simulate,
    warning_crash,
)
from mambo_sim.run.trace import Channels, Result, Trace, command_arrays, true_disturbance

#: Variants per Batch (and per chunk of a worker).  Larger spreads numpy's per-call cost
#: over more variants; each holds ~440 bytes a step until its chunk is summarised.  Past a
#: few hundred, memory grows faster than the time shrinks, and larger batches miss the
#: caches (docs/performance.md, "Figures behind the code").  128 keeps a 2-worker campaign
#: within a laptop's memory.
DEFAULT_BATCH_SIZE = 128

_NHEAD = len(COMMAND_FIELDS)  # the command rows: COMMAND_FIELDS, then the cascade's signals
_NS, _NC, _NR = len(State._fields), _NHEAD + len(UDE_SIGNALS), len(Reference._fields)


# --- eligibility: run.eligibility answers for every loop (these names stay importable) ----


def _group_key(scenario, name: str) -> tuple:
    """Variants with equal keys step in lock step: same steps, step size, control rate."""
    return (
        scenario.physics.timestep_s,
        scenario.physics.integrator,
        scenario.n_steps,
        scenario.control_decimation,
        name,
        scenario.controller.reference_rate,
        scenario.controller.yaw_map,
    )


def _layout(model: mujoco.MjModel) -> tuple[int, ...]:
    """Sizes that decide MjData's layout (Batch.set_models needs them equal)."""
    return (
        model.nq,
        model.nv,
        model.na,
        model.nu,
        model.nbody,
        model.njnt,
        model.ngeom,
        model.nsite,
        model.nsensordata,
        model.nmocap,
        model.nuserdata,
    )


# --- running ---------------------------------------------------------------------------------


def simulate_batch(
    scenarios: Sequence,
    *,
    controller: str | None = None,
    batch_size: int = DEFAULT_BATCH_SIZE,
    nthread: int = 1,
) -> Iterator[tuple[int, Result | BaseException]]:
    """Fly every scenario; yield ``(index, Result)``, or ``(index, exception)`` for one that
    raised, chunk by chunk (not in index order).

    Each Result is what ``simulate(scenarios[index], controller=controller)`` returns, with
    ``summary.wall_time_s`` the chunk's loop time shared equally by its variants.  Ctrl-C
    (or ``Terminated``) ends the chunk that is running as ``interrupted`` and stops.
    """
    yield from _batches(scenarios, controller, batch_size, nthread, copy=True, pool=RowBuffers())


def summarize_batch(
    scenarios: Sequence,
    *,
    controller: str | None = None,
    batch_size: int = DEFAULT_BATCH_SIZE,
    nthread: int = 1,
    pool: RowBuffers | None = None,
) -> Iterator[tuple[int, Summary | BaseException]]:
    """``simulate_batch`` for the summaries alone: what a sweep keeps.

    The traces are summarised from views into the chunk's rows, never copied (a copy of
    every column costs as much as thousands of physics steps).
    ``pool`` keeps the rows for the next call (a worker's next chunk).
    """
    for i, res in _batches(
        scenarios,
        controller,
        batch_size,
        nthread,
        copy=False,
        pool=pool if pool is not None else RowBuffers(),
    ):
        yield i, res if isinstance(res, BaseException) else res.summary


def _batches(
    scenarios: Sequence,
    controller: str | None,
    batch_size: int,
    nthread: int,
    *,
    copy: bool,
    pool: RowBuffers,
) -> Iterator[tuple[int, Any]]:
    if batch_size < 1:
        raise SweepError(f"--batch-size: expected at least 1, got {batch_size}")
    groups: dict[tuple, list[int]] = {}
    alone: list[int] = []
    for i, sc in enumerate(scenarios):
        name = controller or sc.controller.type
        if batch_ineligibility(sc, name) is None:
            groups.setdefault(_group_key(sc, name), []).append(i)
        else:
            alone.append(i)
    for key, idxs in groups.items():
        # equal chunks, none above batch_size
        nchunk = math.ceil(len(idxs) / batch_size)
        size = math.ceil(len(idxs) / nchunk)
        for c in range(0, len(idxs), size):
            chunk = idxs[c : c + size]
            for item in _run_group(
                [scenarios[i] for i in chunk], chunk, key[4], nthread, controller, copy, pool
            ):
                if item is _STOP:  # interrupted: what was flown is out, the rest is not run
                    return
                yield item
    for i in alone:
        yield i, _simulate_one(scenarios[i], controller)


class RowBuffers:
    """The per-step rows of one chunk, (steps, fields, nsim), kept for the next chunk of the
    same size: first writes into fresh memory cost ~5x more (page faults) than rewrites.

    ``np.empty``, not ``np.zeros``: numpy gives large empty arrays transparent huge pages;
    calloc'ed zeros fault in 4 KB at a time, an order of magnitude slower a step.
    """

    def __init__(self) -> None:
        self._shape: tuple[int, int] | None = None
        self._rows: tuple[np.ndarray, ...] = ()

    def get(self, n: int, nsim: int) -> tuple[np.ndarray, ...]:
        """(state, command, thrust_cmd, thrust, saturation mask, qpos) rows."""
        if self._shape != (n, nsim):
            self._rows = ()  # free the old ones first
            self._rows = (
                np.empty((n, _NS, nsim)),
                np.empty((n, _NC, nsim)),
                np.empty((n, 4, nsim)),
                np.empty((n, 4, nsim)),
                np.empty((n, nsim), dtype=np.int8),
                np.empty((n, 7, nsim)),
            )
            self._shape = (n, nsim)
        return self._rows


_STOP = object()  # _run_group's marker: the chunk was interrupted, stop the campaign

#: Called by _fly every REPORTS_PER_RUN-th of its steps with the runs' worth flown since
#: (nsim x steps / n): a batch worker sends it to the campaign's progress (BatchExecutor).
_STEP_REPORT: Callable[[float], None] | None = None
REPORTS_PER_RUN = 50


def _simulate_one(scenario, controller: str | None) -> Result | BaseException:
    try:
        return simulate(scenario, controller=controller)
    except Exception as exc:
        return exc


@dataclass
class _Prep:
    index: int
    scenario: Any
    plant: Plant
    state0: State
    ref: np.ndarray  # (n, 12) shared by the variants with the same reference
    wrench: np.ndarray | None = None  # (n, 6) world-frame disturbance (z-up), None: none


@dataclass(frozen=True)
class _Active:
    """What trace.true_disturbance reads of a DisturbanceSeries: that one is applied."""

    active: bool = True


def _run_group(
    scenarios: list,
    indices: list[int],
    name: str,
    nthread: int,
    controller: str | None,
    copy: bool,
    pool: RowBuffers,
) -> Iterator:
    """Build the plants of one chunk, fly the ones that batch, simulate() the rest."""
    n = scenarios[0].n_steps
    dt = scenarios[0].physics.timestep_s
    t = np.arange(n) * dt
    ref_cache: dict[tuple, np.ndarray] = {}
    plant_cache: dict[tuple, Plant] = {}  # a grid over gains flies one plant many times
    by_layout: dict[tuple, list[_Prep]] = {}
    alone: list[int] = []
    for sc, i in zip(scenarios, indices, strict=True):
        pkey = (sc.physics, sc.plant)  # all that build_plant reads
        plant = plant_cache.get(pkey)
        if plant is None:
            try:
                plant = build_plant(sc)
            except Exception as exc:
                yield i, exc
                continue
            # The loop needs the model, the mixer, h_F and the hover thrust: not the plant's
            # own MjData, which would otherwise stay alive with every variant of the chunk.
            plant.data = None
            plant_cache[pkey] = plant
        if plant_effects(plant, sc.plant) is not None:
            alone.append(i)
            continue
        key = (sc.frame, sc.reference, sc.initial.position_m)  # what reference_steps reads
        ref = ref_cache.get(key)
        if ref is None:
            refs = reference_steps(sc, t)
            # as sim._Buffers.trace builds the reference array
            ref = np.fromiter(itertools.chain.from_iterable(refs), float, n * _NR).reshape(n, _NR)
            ref_cache[key] = ref
        wrench = None
        if sc.disturbances:
            dist = disturbance_series(sc, t, plant_mass_kg=plant.mass_kg)
            if dist.force_body or dist.torque_body or dist.accel_eta:
                alone.append(i)  # (batch_ineligibility keeps these out already)
                continue
            if dist.active:  # as sim._disturbance_applier's rows: world force, torque
                wrench = np.zeros((n, 6))
                if dist.force_world is not None:
                    wrench[:, :3] = dist.force_world
                if dist.torque_world is not None:
                    wrench[:, 3:] = dist.torque_world
        by_layout.setdefault(_layout(plant.model), []).append(
            _Prep(i, sc, plant, initial_state(sc), ref, wrench)
        )
    for preps in by_layout.values():
        try:
            yield from _fly(preps, t, name, nthread, copy, pool)
        except _LayoutError:
            alone.extend(p.index for p in preps)
    by_index = dict(zip(indices, scenarios, strict=True))
    for i in alone:
        yield i, _simulate_one(by_index[i], controller)


class _LayoutError(Exception):
    """Batch refused the models (their MjData layouts differ)."""


@dataclass
class _NCon:
    ncon: int  # what simulate.crash_reason reads of MjData (the warnings: after each step)
    warning: None = None  # none here: the batch reads Batch.warning itself


def _fly(
    preps: list[_Prep], t: np.ndarray, name: str, nthread: int, copy: bool, pool: RowBuffers
) -> Iterator:
    """One Batch of variants, step for step as sim._loop; yields (index, Result) pairs (and
    _STOP after them if interrupted).  Raises _LayoutError before flying if Batch refuses."""
    from mujoco.batch import Batch, SimulationError

    nsim = len(preps)
    sc0 = preps[0].scenario
    n = len(t)
    decim = sc0.control_decimation
    # as simulate() builds it, per variant: each variant's cascade constants and state
    ctrls = [
        build_controller(
            name,
            controller_context(p.scenario),
            scenario_params(p.scenario, name),
            where="controller.type",
        )
        for p in preps
    ]
    P = np.array([c.params for c in ctrls], dtype=float)  # (nsim, len(PARAM_FIELDS))
    models = [p.plant.model for p in preps]
    b = Batch(models[0], nsim, nthread=nthread)
    try:
        b.set_models(models)
    except (ValueError, RuntimeError) as exc:
        raise _LayoutError(str(exc)) from None
    qpos_b, qvel_b, ctrl_b = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
    ncon_b, force_b = b.bind("ncon"), b.bind("actuator_force")
    act_b = b.bind("act") if models[0].na else None
    # World-frame disturbances: (n, 6, nsim), zero for the variants without any.
    wrench = None
    disturbed = [p.wrench is not None for p in preps]  # sim's dist.active, per variant
    if any(disturbed):
        bid = preps[0].plant.body
        xfrc_b = b.bind("xfrc_applied")
        wrench = np.zeros((n, 6, nsim))
        for j, p in enumerate(preps):
            if p.wrench is not None:
                wrench[:, :, j] = p.wrench
                p.wrench = None  # one copy is enough
    for j, p in enumerate(preps):
        qpos0, qvel0 = mujoco_from_state(p.state0)
        qpos_b[j] = qpos0
        qvel_b[j] = qvel0
        ctrl_b[j] = p.plant.hover_ctrl_N
        if act_b is not None:
            act_b[j] = p.plant.hover_ctrl_N  # rotors already spinning at hover

    # References: one (n, 12) array per distinct reference; (n, 12, nref) stacked.
    ref_ids: dict[int, int] = {}
    ref_of = [ref_ids.setdefault(id(p.ref), len(ref_ids)) for p in preps]
    uniq = {v: p.ref for p, v in zip(preps, ref_of, strict=True)}
    refs = np.stack([uniq[k] for k in range(len(uniq))], axis=-1)  # (n, 12, nref)
    ref_col = None if len(uniq) == 1 else np.array(ref_of)

    def ref_at(i: int) -> np.ndarray:
        return refs[i] if ref_col is None else refs[i][:, ref_col]

    R0 = np.broadcast_to(ref_at(0), (_NR, nsim))
    for j, (c, p) in enumerate(zip(ctrls, preps, strict=True)):
        c.reset(0.0, p.state0, Reference(*R0[:, j].tolist()))
    C = np.array([c.controller_state for c in ctrls], dtype=float)  # (nsim, len(STATE_FIELDS))
    sense, control = _stages()

    # The mixer's data per variant (controllers.mixer.mix_thrusts, as Mixer.mix)
    inv = np.ascontiguousarray([p.plant.mixer.inverse_matrix for p in preps], dtype=float)
    lo = np.array([p.plant.mixer.thrust_min_N for p in preps], dtype=float)  # (nsim, 4)
    hi = np.array([p.plant.mixer.thrust_max_N for p in preps], dtype=float)

    # Per-step rows, (steps, fields, nsim): one contiguous write per field group a step.
    b_state, b_cmd, b_tc, b_th, b_sat, b_qpos = pool.get(n, nsim)

    # Per-variant MuJoCo warning counters, (nsim, mjNWARNING, 2) [lastinfo, number], live.
    warn_n = b.warning[:, :, 1]
    rows = np.full(nsim, -1)  # rows of a finished variant; -1 while it flies
    reasons: list[str | None] = [None] * nsim
    errors: list[BaseException | None] = [None] * nsim
    active = np.ones(nsim, dtype=bool)
    step_ids: np.ndarray | None = None  # None: step every simulation
    S = np.empty((_NS, nsim))
    cmd = np.zeros((_NC, nsim))
    thr = np.zeros((4, nsim))
    mask = np.zeros(nsim, dtype=np.int8)
    screen = np.zeros(nsim, dtype=bool)
    bad = np.zeros(nsim, dtype=bool)
    interrupted = False
    done = 0

    def finish(j: int, k: int) -> None:
        nonlocal step_ids
        rows[j] = k
        active[j] = False
        step_ids = np.flatnonzero(active).astype(np.int32)

    def warned(k: int) -> None:
        """simulate.warning_crash for the active variants MuJoCo warned about: crash, k rows."""
        for j in np.flatnonzero(warn_n.any(axis=1) & active):
            reasons[j] = warning_crash(b.warning[j])
            finish(int(j), k)

    # MuJoCo's messages would go to stdout and MUJOCO_LOG.TXT: the counters say it all.
    quiet = contextlib.ExitStack()
    quiet.enter_context(caught_mujoco_warnings())
    quiet.enter_context(timers_off())  # MuJoCo's profiling clock: a third of a step
    b.forward()
    report = _STEP_REPORT
    report_every = max(n // REPORTS_PER_RUN, 1)
    start = time.perf_counter()
    if warn_n.any():  # in b.forward(), at the initial state: as sim.simulate, no rows
        warned(0)
    try:
        with np.errstate(all="ignore"):  # a diverging variant is a crash, not a warning
            for i in range(n):
                if not active.any():
                    break
                # sense and screen (the loops' stages), then simulate.crash_reason names
                # what the screen caught (or clears it)
                sense(qpos_b, qvel_b, ncon_b, active, S, screen)
                if screen.any():
                    for j in np.flatnonzero(screen).tolist():
                        reason = crash_reason(State(*S[:, j].tolist()), _NCon(int(ncon_b[j])))
                        if reason is not None:
                            reasons[j] = reason
                            finish(j, i)
                    if not active.any():
                        break
                if i % decim == 0:
                    # control and mix: each active variant's cascade_step and mix_thrusts
                    control(
                        P,
                        C,
                        S,
                        np.ascontiguousarray(np.broadcast_to(ref_at(i), (_NR, nsim))),
                        cmd,
                        active,
                        inv,
                        lo,
                        hi,
                        thr,
                        mask,
                        bad,
                    )
                    if bad.any():  # mixer.mix raises on a NaN wrench: the run raises
                        for j in np.flatnonzero(bad).tolist():
                            errors[j] = ControllerError(
                                NAN_WRENCH_MESSAGE, controller=name, t_s=float(t[i])
                            )  # as simulate()
                            finish(j, i)
                        if not active.any():
                            break
                    ctrl_b[:] = thr.T
                if wrench is not None:
                    xfrc_b[:, bid, :] = wrench[i].T
                b_qpos[i] = qpos_b.T
                try:
                    b.step(step_ids)
                except SimulationError as exc:  # mj_step raised in some: as simulate() would
                    for j in exc.ids:
                        errors[j] = mujoco.FatalError(b.error(int(j)))
                        finish(int(j), i)
                if warn_n.any():  # cheap against a Batch step: checked every step
                    warned(i + 1)  # as sim._loop: this row is kept, the crash is at t[i]
                b_state[i] = S
                b_cmd[i] = cmd
                b_tc[i] = thr
                b_th[i] = force_b.T
                b_sat[i] = mask
                done = i + 1
                if report is not None and done % report_every == 0:
                    report(nsim * report_every / n)
    except (KeyboardInterrupt, Terminated):
        interrupted = True
    finally:
        quiet.close()
    wall = time.perf_counter() - start
    stopped = active.copy() if interrupted else np.zeros(nsim, dtype=bool)  # cut short
    rows[active] = done

    per_wall = wall / nsim
    zeros = None if copy else (np.zeros(n), np.zeros((n, 6)))  # shared by the views' traces
    for j, p in enumerate(preps):
        if errors[j] is not None:
            yield p.index, errors[j]
            continue
        k = int(rows[j])
        reason = reasons[j]
        cut = _cut_at_divergence(p.scenario, b_state[:k, :3, j], refs[:k, :3, ref_of[j]])
        if cut is not None and cut < k:  # as simulate(): the trace ends where it diverged
            k, reason = cut, None
        trace = _trace(
            k,
            t,
            p,
            ref_of[j],
            refs,
            j,
            zeros,
            b_state,
            b_cmd,
            b_tc,
            b_th,
            b_sat,
            b_qpos,
            wrench if disturbed[j] else None,
        )
        summary = summarize(
            scenario=p.scenario,
            controller=name,
            trace=trace,
            wall_time_s=per_wall,
            crash_reason=reason,
            crash_time_s=(float(t[k - 1]) if k else 0.0) if reason is not None else None,
            interrupted=bool(stopped[j]),
        )
        summary = dataclasses.replace(summary, loop="batch")
        yield p.index, Result(scenario=p.scenario, controller=name, trace=trace, summary=summary)
    if interrupted:
        yield _STOP


def _cut_at_divergence(scenario, pos: np.ndarray, ref: np.ndarray) -> int | None:
    """simulate's early stop at divergence (judge.stop_at_divergence): the rows to keep."""
    from mambo_sim.run.metrics import first_divergent_row

    judge = getattr(scenario, "judge", None)
    if judge is None or not judge.stop_at_divergence or not len(pos):
        return None
    k = first_divergent_row(judge.divergence_m, pos, ref)
    return None if k is None else k + 1


def _trace(
    k: int,
    t: np.ndarray,
    prep: _Prep,
    ref_id: int,
    refs: np.ndarray,
    j: int,
    zeros: tuple | None,
    b_state,
    b_cmd,
    b_tc,
    b_th,
    b_sat,
    b_qpos,
    wrench: np.ndarray | None,
) -> Trace:
    """Variant j's first k rows as the Trace sim._Buffers.trace builds.  With ``zeros``
    (shared (n,) and (n, 6) zero arrays) its arrays are views into the rows, valid until the
    rows are reused: summarise at once."""
    own = np.array if zeros is None else np.asarray  # np.array copies into C order

    st = b_state[:k, :, j]
    cm = b_cmd[:k, :, j]
    ref = refs[:k, :, ref_id]
    thrust = own(b_th[:k, :, j])
    h_F = prep.plant.constants.h_F
    z = np.zeros(k) if zeros is None else zeros[0][:k]
    zc = z.copy if zeros is None else (lambda: z)
    state = State._make(own(st[:, f]) for f in range(_NS))
    if wrench is None:  # no disturbance: every channel is zero (trace.true_disturbance)
        wrench_k = np.zeros((k, 6)) if zeros is None else zeros[1][:k]
        channels = Channels(z, zc(), zc(), zc(), zc(), zc())
    else:
        wrench_k = own(wrench[:k, :, j])
        channels = true_disturbance(state, wrench_k, prep.plant, _Active(), k)
    return Trace(
        t=own(t[:k]),
        state=state,
        reference=Reference._make(own(ref[:, f]) for f in range(_NR)),
        command=command_arrays(
            [own(cm[:, f]) for f in range(_NHEAD)],
            [own(cm[:, f]) for f in range(_NHEAD, _NC)],
            UDE_SIGNALS,
        ),
        thrust_cmd_N=own(b_tc[:k, :, j]),
        thrust_N=thrust,
        rotor_speed_radps=np.sqrt(np.maximum(thrust, 0.0) / h_F),
        saturated=((b_sat[:k, j, None] >> np.arange(4)) & 1).astype(bool),
        disturbance=channels,
        qpos=own(b_qpos[:k, :, j]),
        wrench_world=wrench_k,
    )


def _stages():
    """``kernels.sense_variants`` and ``control_variants``, compiled when numba can (plain
    Python otherwise: the same functions, slower)."""
    from mambo_sim.fast import jit, kernels

    k = jit.kernels() if jit.jit_unavailable() is None else kernels
    return k.sense_variants, k.control_variants


#: The executor plumbing's public names, importable from here as before the split.
_EXECUTOR_NAMES = ("BatchExecutor", "exact_numpy_env", "run_batch_jobs", "split_jobs")


def __getattr__(name: str) -> Any:
    if name in _EXECUTOR_NAMES:
        from mambo_sim.campaigns import batch_executor

        return getattr(batch_executor, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
