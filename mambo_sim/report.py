"""What the ``mambo-sim`` commands print and write: the run summary, the comparison table,
the JUnit XML of ``check``, and the measured values in them (``mambo_sim.cli`` calls these;
nothing here parses arguments or exits).
"""

from __future__ import annotations

import math

from mambo_sim.errors import one_line


def fmt_pos(v) -> str:
    return "[" + ", ".join(f"{x:+.2f}" for x in v) + "]"


def format_summary(result) -> str:
    """The one-screen text summary of a run."""
    s = result.summary
    sc = result.scenario
    lines = [
        f"{s.scenario} with {s.controller}: {s.sim_time_s:.3f} s simulated in "
        f"{s.wall_time_s:.2f} s ({s.real_time_factor:.0f}x real time), {s.steps} steps, "
        f"{s.loop} loop" + (f" ({s.loop_reason})" if s.loop_reason else ""),
        f"  {'':14}{'max |reference|':>17}{'max |actual|':>15}{'bound':>10}",
    ]
    from mambo_sim.run.metrics import BOUNDED_DESIGNS

    # Every design is measured against the scenario's controller.bounds, as compare and
    # --summary-json do; a design without a bound of its own (ude, pid, a plug-in) says so.
    over = False
    for label, ref, act, bound in (
        ("roll  phi", s.max_abs_roll_ref_deg, s.max_abs_roll_deg, s.roll_bound_deg),
        ("pitch theta", s.max_abs_pitch_ref_deg, s.max_abs_pitch_deg, s.pitch_bound_deg),
    ):
        mark_a = "!" if act >= bound else " "
        if ref is None:  # the controller gives no attitude reference
            ref_text = f"{'not given':>17} "
        else:
            ref_text = f"{ref:13.2f} deg" + ("!" if ref >= bound else " ")
            over = over or ref >= bound
        over = over or act >= bound
        lines.append(f"  {label:14}{ref_text}{act:10.2f} deg{mark_a}{bound:7.1f} deg")
    if s.controller not in BOUNDED_DESIGNS:
        lines.append(
            f"  (bound: the scenario's controller.bounds; {s.controller} has no bound of its own)"
        )
    if over:
        lines.append("  ! = at or over the bound")
    lines.append(
        f"  actual angle outside the bound {s.time_outside_bound_s:.3f} s, worst "
        f"{s.max_actual_over_bound_deg:+.2f} deg past it"
    )
    if sc.reference.waypoints:
        lines.append(
            f"  position error at each waypoint (just before the next is given; last at the "
            f"end), {sc.frame} frame:"
        )
        for i, w in enumerate(sc.reference.waypoints):
            err = s.waypoint_errors_m[i]
            reach = s.waypoint_reach_times_s[i]
            settle = s.waypoint_settle_times_s[i]
            where = f"    #{i + 1} t = {w.t_s:5.1f} s {fmt_pos(w.position_m)}:"
            if err is None:  # the run ended before the waypoint was given
                lines.append(f"{where} not given (run ended at {s.sim_time_s:.2f} s)")
                continue
            reached = (
                f"within 5 cm {reach:.2f} s after" if reach is not None else "never within 5 cm"
            )
            if reach is not None:
                reached += (
                    f", stays within from {settle:.2f} s"
                    if settle is not None
                    else ", not within 5 cm at the end of the leg"
                )
            lines.append(f"{where} {err:.3f} m ({reached})")
        if s.max_overshoot_m is not None:
            lines.append(
                f"  max overshoot (past a waypoint along its leg) "
                f"{s.max_overshoot_m:.3f} m"
                + (
                    ""
                    if s.max_departure_m is None
                    else f"; max departure (from a waypoint after first within 5 cm) "
                    f"{s.max_departure_m:.3f} m"
                )
            )
    lines.append(
        f"  final position error {fmt_m(s.final_position_error_m)}; rotor saturation "
        f"{s.rotor_saturation_s:.3f} s"
        + (f"; min k_b {s.min_k_b:.3g}" if s.min_k_b is not None else "")
    )
    if s.tracking_frames is not None:

        def num(v, fmt: str) -> str:
            return "-" if v is None else format(v, fmt)

        lines.append(
            f"  vision: {s.tracking_lost_frames} of {s.tracking_frames} frames lost "
            f"({s.tracking_lost_s:.3f} s, longest gap {s.max_tracking_gap_s:.3f} s); inliers "
            f"min {num(s.min_tracking_inliers, 'd')}, median "
            f"{num(s.median_tracking_inliers, '.0f')}; {s.wrong_model_frames} wrong models; "
            f"VO error max {num(s.max_vo_error_m, '.3f')} m, final "
            f"{num(s.final_vo_error_m, '.3f')} m"
        )
        if s.left_textured_area_s is not None:
            lines.append(f"  LEFT THE TEXTURED FLOOR at t = {s.left_textured_area_s:.3f} s")
    tilt_ref = "" if s.max_tilt_ref_deg is None else f", of the references {s.max_tilt_ref_deg:.2f}"
    lines.append(f"  camera tilt from vertical: max {s.max_tilt_deg:.2f} deg{tilt_ref} deg")
    if s.crashed:
        lines.append(f"  CRASH at t = {s.crash_time_s:.3f} s: {s.crash_reason}")
    else:
        lines.append("  crash: none")
    if s.failed and not s.crashed:
        lines.append(f"  FAILED: {s.failure_reason}")
    if s.interrupted:
        lines.append(f"  INTERRUPTED after {s.sim_time_s:.3f} s of simulated time")
    if s.controller_error is not None:
        lines.append(
            f"  CONTROLLER FAILED after {s.sim_time_s:.3f} s of simulated time: "
            f"{s.controller_error}"
        )
    for e in s.expectations:
        lines.append(
            f"  {'PASS' if e.passed else 'FAIL'} {e.controller}: {e.name} "
            f"(measured {fmt_value(e.value, e.limit)})"
        )
    return "\n".join(lines)


def fmt_m(v: float | None) -> str:
    return "not measured" if v is None or not math.isfinite(v) else f"{v:.3f} m"


def fmt_value(v, limit=None) -> str:
    """A measured value with the digits that show why it passed or failed its limit."""
    from mambo_sim.run.metrics import format_measured

    return format_measured(v, limit)


def junit_xml(cases, stopped, errored=(), *, signal_name: str = "SIGINT") -> bytes:
    """JUnit XML: one testcase per expectation; a run whose controller failed in flight is
    one ``error`` testcase (type ``controller``); a run a signal stopped is an ``error``
    (interrupted, by ``signal_name``), each run after it ``skipped``: an interrupted check
    never reads green."""
    import xml.etree.ElementTree as ET

    failures = sum(not c[3].passed for c in cases)
    suite = ET.Element(
        "testsuite",
        name="mambo-sim check",
        tests=str(len(cases) + len(stopped) + len(errored)),
        failures=str(failures),
        errors=str((1 if stopped else 0) + len(errored)),
        skipped=str(max(len(stopped) - 1, 0)),
    )
    for file, name, controller, message, wall in errored:
        case = ET.SubElement(
            suite,
            "testcase",
            classname=f"{name}.{controller}",
            name="controller failed",
            file=str(file),
            time=f"{wall:.3f}",
        )
        ET.SubElement(case, "error", type="controller", message=one_line(message))
    for file, name, controller, e, wall in cases:
        case = ET.SubElement(
            suite,
            "testcase",
            classname=f"{name}.{controller}",
            name=e.name,
            file=str(file),
            time=f"{wall:.3f}",
        )
        if not e.passed:
            detail = getattr(e, "detail", None)  # an ensemble expectation says how it was decided
            ET.SubElement(
                case, "failure", message=detail or f"measured {fmt_value(e.value, e.limit)}"
            )
    for k, (file, scenario, controller) in enumerate(stopped):
        case = ET.SubElement(
            suite,
            "testcase",
            classname=f"{scenario.name}.{controller}",
            name="interrupted" if k == 0 else "not run",
            file=str(file),
            time="0.000",
        )
        if k == 0:
            ET.SubElement(
                case,
                "error",
                type="interrupted",
                message=f"interrupted by {signal_name} during this run",
            )
        else:
            ET.SubElement(case, "skipped", message="not run: the check was interrupted")
    return ET.tostring(suite, encoding="utf-8", xml_declaration=True)


def format_comparison(results) -> str:
    """One side-by-side table of several runs of the same scenario."""
    names = [r.controller for r in results]
    w = max(14, *(len(n) + 2 for n in names))
    s0 = results[0].summary
    table: list[tuple[str, list[str]]] = []

    def row(label, values, fmt="{:.2f}", none="-"):
        cells = []
        for v in values:
            if v is None or (isinstance(v, float) and math.isnan(v)):
                cells.append(f"{none:>{w}}")
            elif isinstance(v, bool):
                cells.append(f"{('yes' if v else 'no'):>{w}}")
            else:
                cells.append(f"{fmt.format(v):>{w}}")
        table.append((label, cells))

    ss = [r.summary for r in results]
    ng = "not given"  # a controller without attitude references
    from mambo_sim.run.metrics import BOUNDED_DESIGNS

    # Every design measured against the scenario's controller.bounds, as run does.
    rb = f" (bound {s0.roll_bound_deg:g})"
    pb = f" (bound {s0.pitch_bound_deg:g})"
    row(f"max |phi_r| deg{rb}", [s.max_abs_roll_ref_deg for s in ss], none=ng)
    row(f"max |theta_r| deg{pb}", [s.max_abs_pitch_ref_deg for s in ss], none=ng)
    row("max |phi| deg (actual)", [s.max_abs_roll_deg for s in ss])
    row("max |theta| deg (actual)", [s.max_abs_pitch_deg for s in ss])
    row("actual past the bound deg (worst)", [s.max_actual_over_bound_deg for s in ss], "{:+.2f}")
    row("actual outside the bound s", [s.time_outside_bound_s for s in ss], "{:.3f}")
    for i, tw in enumerate(s0.waypoint_times_s):
        row(f"waypoint {i + 1} error m", [s.waypoint_errors_m[i] for s in ss], "{:.3f}")
        row(
            f"waypoint {i + 1} reach 5 cm after s (t={tw:g})",
            [s.waypoint_reach_times_s[i] for s in ss],
        )
        row(
            f"waypoint {i + 1} settled (stays in 5 cm) after s",
            [s.waypoint_settle_times_s[i] for s in ss],
        )
        row(
            f"waypoint {i + 1} leg max |phi_r| deg",
            [s.leg_max_abs_roll_ref_deg[i] for s in ss],
            none=ng,
        )
        row(
            f"waypoint {i + 1} leg max |theta_r| deg",
            [s.leg_max_abs_pitch_ref_deg[i] for s in ss],
            none=ng,
        )
    row("max overshoot past a waypoint m", [s.max_overshoot_m for s in ss], "{:.3f}")
    row("max departure after arrival m", [s.max_departure_m for s in ss], "{:.3f}")
    row("final position error m", [s.final_position_error_m for s in ss], "{:.3f}")
    row("rotor saturation s", [s.rotor_saturation_s for s in ss], "{:.3f}")
    row("min k_b", [s.min_k_b for s in ss], "{:.3g}", none="no k_b")
    row("max camera tilt deg (actual)", [s.max_tilt_deg for s in ss])
    row("max tilt of the references deg", [s.max_tilt_ref_deg for s in ss], none=ng)
    row("crashed", [s.crashed for s in ss])
    row("failed", [s.failed for s in ss])
    lw = max(len(label) for label, _ in table) + 2
    head = " " * (lw + 2) + "".join(f"{n:>{w}}" for n in names)
    rows = [f"{s0.scenario}: " + ", ".join(names), head]
    rows += [f"  {label:{lw}}" + "".join(cells) for label, cells in table]
    unbounded = [n for n in names if n not in BOUNDED_DESIGNS]
    if unbounded:
        rows.append(
            f"  (bound: the scenario's controller.bounds; {', '.join(unbounded)} "
            + ("has no bound of its own)" if len(unbounded) == 1 else "have no bound of their own)")
        )
    for s in ss:
        if s.crashed:
            rows.append(
                f"  {s.controller}: crashed at t = {s.crash_time_s:.3f} s: {s.crash_reason}"
            )
        elif s.failed:
            rows.append(f"  {s.controller}: failed: {s.failure_reason}")
        if s.controller_error is not None:
            rows.append(f"  {s.controller}: CONTROLLER FAILED: {s.controller_error}")
        for e in s.expectations:
            rows.append(
                f"  {'PASS' if e.passed else 'FAIL'} {s.controller}: {e.name} "
                f"(measured {fmt_value(e.value, e.limit)})"
            )
    return "\n".join(rows)
