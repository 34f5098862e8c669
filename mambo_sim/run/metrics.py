"""What a run measured: the summary, and the scenario's expectations checked against it."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from mambo_sim.run.references import to_paper_vec
from mambo_sim.scenario.expectable import EXPECTABLE_METRICS, RELATIONS

if TYPE_CHECKING:  # annotations only
    from mambo_sim.scenario.spec import Scenario

# Declared in scenario/ (which validates expect blocks without importing run/); the names
# are checked against Summary's fields below.

REACH_RADIUS_M = 0.05  # "within 5 cm of each waypoint" (issue 6)

#: Controllers whose references have a bound (controller.bounds); the others (``ude``, any
#: plug-in) are measured against the scenario's bounds too, but have none of their own.
BOUNDED_DESIGNS = frozenset({"bounded_ude", "saturated_ude", "rate_bounded_ude"})


@dataclass(frozen=True)
class ExpectationResult:
    """One condition of an ``expect`` block, evaluated."""

    name: str  # e.g. "max_abs_roll_ref_deg below 12"
    controller: str
    metric: str
    limit: float | bool
    relation: str  # one of RELATIONS
    value: Any  # the measured value (a list for list metrics)
    passed: bool


#: Summary fields that say how and where a run was flown, not what happened in it (no
#: quantiles, no CSV column of outcomes: wall time would also break determinism).
RUN_CONTEXT_FIELDS = frozenset(
    {
        "scenario",
        "controller",
        "wall_time_s",
        "real_time_factor",
        "expectations",
        "interrupted",
        "loop",
        "loop_reason",
    }
)


@dataclass(frozen=True)
class Summary:
    """One run, in numbers.  ``to_json`` gives the documented ``--summary-json`` keys."""

    scenario: str
    controller: str
    steps: int
    sim_time_s: float
    wall_time_s: float
    real_time_factor: float
    roll_bound_deg: float
    pitch_bound_deg: float
    # Reference metrics: None when the controller gives no phi_r / theta_r (``Command``).
    max_abs_roll_ref_deg: float | None
    max_abs_pitch_ref_deg: float | None
    # None: no finite state (every step NaN)
    max_abs_roll_deg: float | None
    max_abs_pitch_deg: float | None
    # The camera's tilt: the angle between body z and vertical, acos(cos phi cos theta)
    max_tilt_deg: float | None
    max_tilt_ref_deg: float | None  # the same of (phi_r, theta_r); None: no references
    # None: not measured (the run ended before the waypoint was given, or was empty)
    final_position_error_m: float | None
    waypoint_times_s: tuple[float, ...]
    waypoint_errors_m: tuple[float | None, ...]
    waypoint_reach_times_s: tuple[float | None, ...]  # s after the waypoint was given
    # s after the waypoint was given until the vehicle stays within 5 cm up to the next one
    # (the end of the run for the last); None if it is not within 5 cm then (or never given)
    waypoint_settle_times_s: tuple[float | None, ...]
    # largest distance past a waypoint along its leg (the unit vector from the previous
    # waypoint, the start for the first, to it), over each waypoint's time until the next
    # is given: the step response's overshoot (0: never past); None when no waypoint was
    # given (or every leg has zero length)
    max_overshoot_m: float | None
    # largest distance from a waypoint after first coming within 5 cm of it (before the
    # next is given), over all waypoints: 0.05 (the entry point) when the vehicle stays in
    # the ball, more when it leaves it again (back, sideways or past); None: none reached
    max_departure_m: float | None
    # worst actual |phi| - phi_max or |theta| - theta_max (negative: the margin inside)
    max_actual_over_bound_deg: float | None  # None: no finite state
    time_outside_bound_s: float  # time with |phi| > phi_max or |theta| > theta_max (actual)
    leg_max_abs_roll_ref_deg: tuple[float | None, ...]  # max |phi_r| from each waypoint on
    leg_max_abs_pitch_ref_deg: tuple[float | None, ...]  # max |theta_r| likewise
    max_position_error_after_s: float | None  # worst error once the last waypoint had 5 s
    rotor_saturation_s: float
    # peak |d phi_r/dt|, |d theta_r/dt| over both axes (deg/s): each change of a recorded
    # reference divided by the control period (references are held between control steps);
    # None when the controller gives neither reference
    max_ref_rate_dps: float | None
    max_body_rate_dps: float  # peak |(p, q, r)|, the body angular rate's norm (deg/s)
    min_k_b: float | None  # smallest k_b1, k_b2 signal (bounded UDE); None: no such signals
    crashed: bool
    crash_reason: str | None
    crash_time_s: float | None
    interrupted: bool
    # Failure beyond crash (docs/scenarios.md, Failure): crashed, diverged, left the
    # textured floor, or missed a waypoint or the final position by > judge.position_tolerance_m
    failed: bool
    failure_reason: str | None
    # Vision (scenario ``vision:``; None without it).  docs/vision.md defines each.
    tracking_frames: int | None = None  # camera frames processed
    tracking_lost_frames: int | None = None  # frames with no accepted model (re-inits not)
    tracking_lost_s: float | None = None  # lost frames times the frame period
    min_tracking_inliers: int | None = None  # fewest inliers of a frame (0 if one was lost)
    median_tracking_inliers: float | None = None
    max_tracking_gap_s: float | None = None  # longest run of lost frames times the period
    wrong_model_frames: int | None = None  # accepted models > wrong_model_px from the truth
    max_vo_error_m: float | None = None  # worst horizontal visual-odometry error
    final_vo_error_m: float | None = None  # at the last frame (the drift)
    left_textured_area_s: float | None = None  # first frame whose view leaves the floor
    # largest image motion a frame saw (px): the longest path an image corner travels over
    # the frame's exposure, from the true poses (vision.odometry.CameraGeometry.motion_px)
    max_image_motion_px: float | None = None
    # The controller failed in flight (a ControllerError's one line: which controller, when,
    # why); the summary is of the flight until then.  None: it did not.
    controller_error: str | None = None
    expectations: tuple[ExpectationResult, ...] = ()
    loop: str = "python"  # the loop that flew it: compiled, python or batch (not an outcome)
    loop_reason: str | None = None  # why the Python loop, when it was

    def to_json(self) -> dict[str, Any]:
        """Plain JSON data; a value that is not a finite number (none is) becomes null."""
        return _json_safe(asdict(self))

    @property
    def passed(self) -> bool:
        """Every expectation held, and the controller did not fail in flight."""
        return self.controller_error is None and all(e.passed for e in self.expectations)


_NOT_IN_SUMMARY = EXPECTABLE_METRICS - {f.name for f in fields(Summary)}
if _NOT_IN_SUMMARY:  # scenario/expectable.py names a metric the summary does not have
    raise ImportError(f"EXPECTABLE_METRICS not in Summary: {sorted(_NOT_IN_SUMMARY)}")


def _json_safe(v: Any) -> Any:
    """``v`` with tuples as lists and every NaN or infinity, however nested, as None."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, (list, tuple)):
        return [_json_safe(x) for x in v]
    if isinstance(v, dict):
        return {k: _json_safe(x) for k, x in v.items()}
    return v


def _max_abs_deg(a: np.ndarray | None, bound_deg: float) -> float | None:
    """max |a| in degrees, scaled through the bound the controller was given in radians.

    The controller holds |phi_r| <= radians(bound_deg) exactly; np.degrees(radians(12)) is
    12.000000000000002, so a reference exactly on its bound would read as over it.
    Scaling by bound_deg / radians(bound_deg) maps radians(bound_deg) to bound_deg exactly
    and differs from np.degrees elsewhere by rounding only.  None: a reference the
    controller did not give (``a`` None); steps where it gave none (NaN) are left out.
    """
    if a is None:
        return None
    if not len(a):
        return 0.0
    if np.isnan(a).all():
        return None
    return float(np.nanmax(np.abs(a)) * (bound_deg / math.radians(bound_deg)))


def summarize(
    *,
    scenario: Scenario,
    controller: str,
    trace,
    wall_time_s: float,
    crash_reason: str | None,
    crash_time_s: float | None,
    interrupted: bool,
    vision=None,
    controller_error: str | None = None,
) -> Summary:
    """The summary of a finished (or stopped) run, with its expectations evaluated.

    ``vision``: the run's ``mambo_sim.vision.session.VisionFrames`` (None: no vision)."""
    t = trace.t
    n = len(t)
    dt = scenario.physics.timestep_s
    s, c = trace.state, trace.command
    pos = np.column_stack([s.x, s.y, s.z]) if n else np.zeros((0, 3))
    wp_times = [w.t_s for w in scenario.reference.waypoints]
    wp_pos = [
        np.array(to_paper_vec(scenario.frame, w.position_m)) for w in scenario.reference.waypoints
    ]
    start = np.array(to_paper_vec(scenario.frame, scenario.initial.position_m))
    errors: list[float | None] = []
    reach: list[float | None] = []
    settle: list[float | None] = []
    leg_roll: list[float | None] = []
    leg_pitch: list[float | None] = []
    overshoot: list[float] = []
    departure: list[float] = []
    for i, (tw, pw) in enumerate(zip(wp_times, wp_pos, strict=True)):
        t_next = wp_times[i + 1] if i + 1 < len(wp_times) else math.inf
        # last row strictly before the next waypoint is given (or the last row of the run)
        k = min(math.ceil(t_next / dt - 1e-9) - 1, n - 1) if math.isfinite(t_next) else n - 1
        k0 = math.ceil(tw / dt - 1e-9)
        if n == 0 or k < k0:  # never given in this run: not measured
            errors.append(None)
            reach.append(None)
            settle.append(None)
            leg_roll.append(None)
            leg_pitch.append(None)
            continue
        leg_roll.append(
            _max_abs_deg(_rows(c.phi_r, k0, k + 1), scenario.controller.bounds.roll_deg)
        )
        leg_pitch.append(
            _max_abs_deg(_rows(c.theta_r, k0, k + 1), scenario.controller.bounds.pitch_deg)
        )
        dist = np.linalg.norm(pos[k0 : k + 1] - pw, axis=1)
        errors.append(float(dist[-1]))
        inside = np.flatnonzero(dist <= REACH_RADIUS_M)
        reach.append(float(inside[0] * dt) if len(inside) else None)
        outside = np.flatnonzero(dist > REACH_RADIUS_M)
        if len(outside) and outside[-1] == len(dist) - 1:
            settle.append(None)  # not within the tolerance when the leg ends
        else:
            settle.append(float((outside[-1] + 1) * dt) if len(outside) else 0.0)
        if len(inside):
            departure.append(float(np.max(dist[inside[0] :])))
        # Overshoot along the leg: the signed distance past the waypoint, (p - p_i) . u.
        # Not the distance from it after arrival: on a step that enters the 5 cm ball and
        # stays, that is the entry point's 0.05 m for every design.
        leg = pw - (wp_pos[i - 1] if i else start)
        length = float(np.linalg.norm(leg))
        if length > 0.0:
            past = (pos[k0 : k + 1] - pw) @ (leg / length)
            overshoot.append(max(0.0, float(np.max(past))))
    if n:
        goal = wp_pos[-1] if wp_pos else start
        final_err = float(np.linalg.norm(pos[-1] - goal))
        settle_from = (wp_times[-1] if wp_times else 0.0) + 5.0
        late = t >= settle_from
        after = float(np.max(np.linalg.norm(pos[late] - goal, axis=1))) if late.any() else None
    else:
        final_err = None
        after = None
    sig = c.signals
    if "k_b1" in sig and "k_b2" in sig:
        min_k_b = float(np.min(np.concatenate([sig["k_b1"], sig["k_b2"]]))) if n else 1.0
    else:
        min_k_b = None
    roll_bound = scenario.controller.bounds.roll_deg
    pitch_bound = scenario.controller.bounds.pitch_deg
    max_roll = _max_abs_deg(s.phi, roll_bound)
    max_pitch = _max_abs_deg(s.theta, pitch_bound)
    # The same comparison in radians as the controller's bound: the actual angle is outside
    # when it is strictly beyond radians(bound + tolerance); an angle riding on the bound
    # within rounding of the step is not "outside" (judge.bound_tolerance_deg).
    judge = scenario.judge
    tol_deg = judge.bound_tolerance_deg if judge is not None else 0.0
    out_of_bound = (np.abs(s.phi) > math.radians(roll_bound + tol_deg)) | (
        np.abs(s.theta) > math.radians(pitch_bound + tol_deg)
    )
    vision_fields = tracking_metrics(vision)
    no_ref = c.phi_r is None or c.theta_r is None
    max_tilt_ref = None if no_ref else _max_tilt_deg(c.phi_r, c.theta_r)
    failure = failure_reason(
        crash_reason=crash_reason,
        crash_time_s=crash_time_s,
        diverged=divergence(scenario, trace),
        errors=errors,
        final_error=final_err,
        left_floor_s=vision_fields.get("left_textured_area_s"),
        tolerance_m=judge.position_tolerance_m if judge is not None else REACH_RADIUS_M,
    )
    if controller_error is not None:  # the flight stopped there: nothing else is its cause
        failure = f"controller failed: {controller_error}"
    summary = Summary(
        scenario=scenario.name,
        controller=controller,
        steps=n,
        sim_time_s=n * dt,
        wall_time_s=wall_time_s,
        real_time_factor=(n * dt / wall_time_s) if wall_time_s > 0 else math.inf,
        roll_bound_deg=scenario.controller.bounds.roll_deg,
        pitch_bound_deg=scenario.controller.bounds.pitch_deg,
        max_abs_roll_ref_deg=_max_abs_deg(c.phi_r, roll_bound),
        max_abs_pitch_ref_deg=_max_abs_deg(c.theta_r, pitch_bound),
        max_abs_roll_deg=max_roll,
        max_abs_pitch_deg=max_pitch,
        max_tilt_deg=_max_tilt_deg(s.phi, s.theta),
        max_tilt_ref_deg=max_tilt_ref,
        final_position_error_m=final_err,
        waypoint_times_s=tuple(wp_times),
        waypoint_errors_m=tuple(errors),
        waypoint_reach_times_s=tuple(reach),
        waypoint_settle_times_s=tuple(settle),
        max_overshoot_m=max(overshoot) if overshoot else None,
        max_departure_m=max(departure) if departure else None,
        max_actual_over_bound_deg=(
            None
            if max_roll is None or max_pitch is None
            else max(max_roll - roll_bound, max_pitch - pitch_bound)
        ),
        time_outside_bound_s=float(np.count_nonzero(out_of_bound) * dt),
        leg_max_abs_roll_ref_deg=tuple(leg_roll),
        leg_max_abs_pitch_ref_deg=tuple(leg_pitch),
        max_position_error_after_s=after,
        rotor_saturation_s=float(np.count_nonzero(trace.saturated.any(axis=1)) * dt) if n else 0.0,
        max_ref_rate_dps=max_reference_rate_dps(
            c.phi_r, c.theta_r, dt * scenario.control_decimation
        ),
        max_body_rate_dps=float(np.degrees(np.max(np.sqrt(s.p**2 + s.q**2 + s.r**2))))
        if n
        else 0.0,
        min_k_b=min_k_b,
        crashed=crash_reason is not None,
        crash_reason=crash_reason,
        crash_time_s=crash_time_s,
        interrupted=interrupted,
        failed=failure is not None,
        failure_reason=failure,
        **vision_fields,
        controller_error=controller_error,
    )
    checks = evaluate(summary, scenario.expect.get(controller, {}), controller)
    return Summary(**{**summary.__dict__, "expectations": checks})


def tilt_deg(phi: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """The angle between body z and vertical, acos(cos phi cos theta), in degrees (ZYX
    Euler angles: R_zz = cos phi cos theta; yaw does not tilt)."""
    c = np.clip(np.cos(phi) * np.cos(theta), -1.0, 1.0)
    return np.degrees(np.arccos(c))


def _max_tilt_deg(phi: np.ndarray, theta: np.ndarray) -> float | None:
    """max tilt over a run, steps with no reference (NaN) left out; 0 for an empty run,
    None when no step has one."""
    if not len(phi):
        return 0.0
    t = tilt_deg(phi, theta)
    if np.isnan(t).all():
        return None
    return float(np.nanmax(t))


def first_divergent_row(divergence_m: float, pos: np.ndarray, ref: np.ndarray) -> int | None:
    """The divergence rule on (k, 3) positions and their (k, 3) references (one frame):
    the first row farther than ``divergence_m`` from its reference, or None."""
    d2 = np.sum((np.asarray(pos) - np.asarray(ref)) ** 2, axis=1)
    over = np.flatnonzero(d2 > divergence_m**2)  # NaN compares False: a crash's business
    return int(over[0]) if len(over) else None


def divergence(scenario: Scenario, trace, k0: int = 0) -> tuple[float, float] | None:
    """The divergence rule: the first step (from row ``k0``) whose position is farther than
    ``judge.divergence_m`` from the position reference of that step, as (t in s, distance
    in m); None if there is none.  The same rule stops a flight early
    (``judge.stop_at_divergence``; mambo_sim.run.simulate)."""
    judge = scenario.judge
    n = len(trace.t)
    r = getattr(trace, "reference", None)  # a constructed trace may have none: not judged
    if judge is None or r is None or n <= k0:
        return None
    s = trace.state
    pos = np.column_stack([s.x[k0:], s.y[k0:], s.z[k0:]])
    ref = np.column_stack([r.x[k0:], r.y[k0:], r.z[k0:]])
    k = first_divergent_row(judge.divergence_m, pos, ref)
    if k is None:
        return None
    return float(trace.t[k0 + k]), float(np.linalg.norm(pos[k] - ref[k]))


def failure_reason(
    *,
    crash_reason: str | None,
    crash_time_s: float | None,
    diverged: tuple[float, float] | None,
    errors,
    final_error: float | None,
    left_floor_s: float | None,
    tolerance_m: float,
) -> str | None:
    """Why a flight failed, the first that applies of: a crash; divergence; leaving the
    textured floor; a waypoint missed (its error at the end of its leg above the
    tolerance); the final position missed.  None: it did not fail."""
    if crash_reason is not None:
        return f"crash at t = {crash_time_s:.3f} s: {crash_reason}"
    if diverged is not None:
        return f"diverged at t = {diverged[0]:.3f} s ({diverged[1]:.2f} m from the reference)"
    if left_floor_s is not None:
        return f"left the textured floor at t = {left_floor_s:.3f} s"
    for i, e in enumerate(errors[:-1]):
        if e is not None and e > tolerance_m:
            return f"missed waypoint {i + 1} by {e:.3f} m (tolerance {tolerance_m:g} m)"
    if final_error is not None and final_error > tolerance_m:
        return f"missed the final position by {final_error:.3f} m (tolerance {tolerance_m:g} m)"
    return None


def unchecked_expectations(scenario: Scenario, controller: str) -> str | None:
    """The warning when ``scenario``'s expect block names controllers but not ``controller``
    (None: it names it, or names none): its expectations are never silently skipped."""
    if not scenario.expect or controller in scenario.expect:
        return None
    return (
        f"scenario {scenario.name!r}: its expect block names {', '.join(scenario.expect)}, "
        f"not {controller}: no expectation is checked for {controller} (expectations are "
        f"keyed by controller; add expect: {{{controller!r}: ...}})"
    )


def tracking_metrics(frames) -> dict[str, Any]:
    """The vision fields of a Summary from a run's frames (empty without vision)."""
    if frames is None:
        return {}
    k = len(frames.t)
    # Lost: the front end had a keyframe (or still looked for one) and accepted no model.
    # The re-initialisation frame after a loss (the new keyframe, ``reinit``) has nothing
    # to match yet: it is neither lost nor tracked, and is not counted (docs/vision.md).
    reinit = np.asarray(frames.reinit, dtype=bool)
    lost = np.asarray(frames.lost, dtype=bool) & ~reinit
    period = float(frames.frame_period_s)
    longest = run = 0
    for v in lost.tolist():
        run = run + 1 if v else 0
        longest = max(longest, run)
    outside = np.flatnonzero(frames.outside)
    # a keyframe taken (the first, or after a loss) has nothing to match: not a result
    judged = frames.inliers[~reinit]
    err = frames.vo_error_m
    return {
        "tracking_frames": k,
        "tracking_lost_frames": int(np.count_nonzero(lost)),
        "tracking_lost_s": float(np.count_nonzero(lost) * period),
        "min_tracking_inliers": int(np.min(judged)) if len(judged) else None,
        "median_tracking_inliers": float(np.median(judged)) if len(judged) else None,
        "max_tracking_gap_s": float(longest * period),
        "wrong_model_frames": int(np.count_nonzero(frames.wrong)),
        "max_vo_error_m": float(np.max(err)) if k else None,
        "final_vo_error_m": float(err[-1]) if k else None,
        "left_textured_area_s": float(frames.t[outside[0]]) if len(outside) else None,
        "max_image_motion_px": float(np.max(frames.motion_px)) if k else None,
    }


def max_reference_rate_dps(
    phi_r: np.ndarray | None, theta_r: np.ndarray | None, control_period_s: float
) -> float | None:
    """Peak |d phi_r/dt|, |d theta_r/dt| (deg/s) from the recorded references.

    A reference changes only at a control step and is held in between (one row a physics
    step), so every change between consecutive rows is one control step's change: divided
    by the control period it is that step's backward-difference rate; held rows add 0.
    Rows where the controller gave no reference (NaN) are left out."""
    given = [a for a in (phi_r, theta_r) if a is not None and not np.isnan(a).all()]
    if not given:
        return None
    peak = 0.0
    for a in given:
        d = np.abs(np.diff(a))
        d = d[~np.isnan(d)]
        if len(d):
            peak = max(peak, float(np.max(d)))
    return float(np.degrees(peak / control_period_s))


def _rows(a: np.ndarray | None, start: int, stop: int) -> np.ndarray | None:
    return None if a is None else a[start:stop]


def evaluate(summary: Summary, conditions: dict, controller: str) -> tuple[ExpectationResult, ...]:
    """Each condition of one controller's ``expect`` block against a summary."""
    out = []
    for metric, cond in conditions.items():
        value = getattr(summary, metric)
        values = list(value) if isinstance(value, tuple) else [value]
        for relation in RELATIONS:
            limit = getattr(cond, relation)
            if limit is None:
                continue
            ok = bool(values) and all(holds(v, relation, limit) for v in values)
            out.append(
                ExpectationResult(
                    name=f"{metric} {relation} {limit}",
                    controller=controller,
                    metric=metric,
                    limit=limit,
                    relation=relation,
                    value=list(value) if isinstance(value, tuple) else value,
                    passed=ok,
                )
            )
    return tuple(out)


def format_measured(value: Any, limit: Any = None, *, digits: int = 10) -> str:
    """A measured value for a PASS/FAIL line, with enough digits to show why it failed.

    10 significant digits (7 in lists), except where that would print the limit itself:
    then the shortest round-trip repr, and "= the limit" when the value *is* the limit (a
    latched reference: tanh rounds to 1, so u_b = u_max and theta_r = theta_max exactly,
    which ``below: BOUND`` rejects).
    """
    if isinstance(value, list | tuple):
        return (
            "["
            + ", ".join("none" if x is None else format_measured(x, limit, digits=7) for x in value)
            + "]"
        )
    if value is None:
        return "none (never reached / not measured)"
    if isinstance(value, float):
        if not math.isfinite(value):
            return "none" if math.isnan(value) else str(value)
        text = f"{value:.{digits}g}"
        if isinstance(limit, int | float) and not isinstance(limit, bool):
            if value == limit:
                return f"{value!r} = the limit"
            if float(text) == limit:
                return repr(value)
        return text
    return str(value)


def holds(v: Any, relation: str, limit: Any) -> bool:
    if relation == "equals":
        return v == limit
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return False  # never reached / not measured: no limit is met
    return {"below": v < limit, "at_most": v <= limit, "above": v > limit, "at_least": v >= limit}[
        relation
    ]
