"""The recording's default rerun blueprint: the paper's figures first, then one tab per part."""

from __future__ import annotations

from mambo_sim.recording.entities import BOUNDED_SIGNALS, SIGNALS_ROOT, TIMELINE, UDE_GROUPS
from mambo_sim.recording.legend import place_legend


def blueprint(results, prefixes, data=None, t_end: float = 0.0):
    """The default blueprint of a recording of ``results`` (one prefix per run).

    ``data`` (entity -> its series as (t, v) pairs, may be sampled) places each paper
    figure's legend where it covers no curve (legend.py); without it (the live view, whose
    data is not flown yet) the viewer's defaults apply.
    """
    import rerun.blueprint as rrb

    def ts(name, *entities, shared=()):
        contents = [f"{p}{e}" for p in prefixes for e in entities] + list(shared)
        extra = {}
        if data is not None:
            series = [s for e in contents for s in data.get(e, ())]
            place = place_legend(series, len(series), t_end)
            extra["plot_legend"] = rrb.PlotLegend(
                corner=getattr(rrb.components.Corner2D, place.corner)
            )
            if place.y_range is not None:
                extra["axis_y"] = rrb.ScalarAxis(range=place.y_range)
        return rrb.TimeSeriesView(name=name, origin="/", contents=contents, **extra)

    fig5 = rrb.Vertical(
        ts("Roll phi, phi_r (Fig. 5a) deg", "/attitude/roll", shared=["/attitude/roll_bound"]),
        ts(
            "Pitch theta, theta_r (Fig. 5b) deg",
            "/attitude/pitch",
            shared=["/attitude/pitch_bound"],
        ),
        ts("Yaw psi, psi_r (Fig. 5c) deg", "/attitude/yaw", "/attitude/yaw_ref"),
        name="Fig. 5",
    )
    fig6 = rrb.Vertical(
        ts("x, x_r (Fig. 6a) m, NED", "/position/x", "/position/x_ref"),
        ts("y, y_r (Fig. 6b) m, NED", "/position/y", "/position/y_ref"),
        ts("z, z_r (Fig. 6c) m, NED: down", "/position/z", "/position/z_ref"),
        name="Fig. 6a-c",
    )
    world = rrb.Spatial3DView(
        name="3D path (Fig. 6d), z-up world",
        origin="/",
        contents=["/world/**"] + [f"{p}/world/**" for p in prefixes if p],
        line_grid=rrb.LineGrid3D(visible=True, spacing=0.1),
    )
    paper = rrb.Horizontal(fig5, fig6, world, column_shares=[1, 1, 1.2], name="Paper figures")
    sigs = [r.trace.command.signals for r in results]
    bounded_runs = [
        p for p, sg in zip(prefixes, sigs, strict=True) if all(k in sg for k in BOUNDED_SIGNALS)
    ]
    ude_runs = [
        p
        for p, sg in zip(prefixes, sigs, strict=True)
        if all(f"d_hat_{ch}" in sg for _, chs, _ in UDE_GROUPS for ch in chs)
    ]

    def signal_view(name, keys, runs, shared=()):
        contents = [f"{p}{SIGNALS_ROOT}/{k}" for p in runs for k in keys] + list(shared)
        return rrb.TimeSeriesView(name=name, origin="/", contents=contents)

    tabs: list[rrb.Container] = [paper]
    if bounded_runs:  # the bounded design's views: only for runs with its signals
        phase = rrb.Spatial2DView(
            name="(u_b/u_max, k_b) phase portrait (Fig. 3)",
            origin="/",
            contents=["/bounded/phase/**"] + [f"{p}/bounded/phase/**" for p in bounded_runs if p],
            visual_bounds=rrb.VisualBounds2D(x_range=[-1.4, 1.4], y_range=[-1.3, 0.3]),
        )
        tabs.append(
            rrb.Horizontal(
                rrb.Vertical(
                    signal_view(
                        "u_b (eq 38), u_xi (eq 35), +-u_max",
                        ("u_b1", "u_xi1", "u_b2", "u_xi2"),
                        bounded_runs,
                        [f"{p}/bounded/u_max" for p in bounded_runs],
                    ),
                    signal_view("k_b (eq 39)", ("k_b1", "k_b2"), bounded_runs),
                ),
                phase,
                name="Bounded design",
            )
        )
    if ude_runs:
        tabs.append(
            rrb.Vertical(
                *[
                    signal_view(
                        f"UDE {loop} channels {', '.join(ch)}: D-hat (bright) and injected d "
                        f"(dark) {u}",
                        [f"d_hat_{c}" for c in ch],
                        ude_runs,
                        [f"{p}/disturbance/{loop}" for p in prefixes],
                    )
                    for loop, ch, u in UDE_GROUPS
                ],
                name="UDE estimates",
            )
        )
    # Every declared signal, one view per unit (a plug-in's signals appear here).
    by_unit: dict[str, list[str]] = {}
    for p, sg in zip(prefixes, sigs, strict=True):
        for k in sg:
            by_unit.setdefault(sg.units[k], []).append(f"{p}{SIGNALS_ROOT}/{k}")
    if by_unit:
        tabs.append(
            rrb.Grid(
                *[
                    rrb.TimeSeriesView(name=f"Controller signals [{u}]", origin="/", contents=c)
                    for u, c in by_unit.items()
                ],
                grid_columns=2,
                name="Controller signals",
            )
        )
    if not ude_runs:
        tabs.append(
            ts(
                "Injected disturbance d_eta rad/s^2, d_xi m/s^2",
                "/disturbance/attitude",
                "/disturbance/position",
            )
        )
    rotors = rrb.Grid(
        ts("Rotor speeds rad/s", "/rotors/speed"),
        ts("Rotor saturated (0/1)", "/rotors/saturated"),
        ts("Thrust F N", "/wrench/thrust"),
        ts("Torques N m (FRD body)", "/wrench/torque"),
        grid_columns=2,
        name="Rotors and wrench",
    )
    text = rrb.Horizontal(
        rrb.TextDocumentView(
            name="Summary", origin="/", contents=[f"{p}/summary" for p in prefixes]
        ),
        rrb.TextLogView(name="Events", origin="/", contents=[f"{p}/events" for p in prefixes]),
        name="Summary",
    )
    tabs.append(rotors)
    if any(getattr(r, "vision", None) is not None for r in results):
        tabs.append(_slam_tab(rrb, ts, prefixes))
    return rrb.Blueprint(
        rrb.Tabs(*tabs, text, active_tab=0),
        rrb.TimePanel(timeline=TIMELINE),
        collapse_panels=False,
    )


def _slam_tab(rrb, ts, prefixes):
    """The SLAM tab: what the front end saw and how well it tracked, against rate and tilt."""
    images = [
        rrb.Spatial2DView(
            name=f"Down camera{' ' + p.strip('/') if p else ''}: keypoints "
            "(yellow), RANSAC inliers (green)",
            origin=f"{p}/slam/image",
        )
        for p in prefixes
    ]
    series = rrb.Vertical(
        ts("Inliers and matches per frame", "/slam/inliers"),
        ts("Tracking lost (1)", "/slam/lost"),
        ts("Body angular rate deg/s", "/slam/rate"),
        ts("Tilt deg", "/slam/tilt"),
        ts("Visual odometry error m", "/slam/vo_error"),
    )
    log = rrb.TextLogView(
        name="Tracking events", origin="/", contents=[f"{p}/slam/events" for p in prefixes]
    )
    scatter = rrb.Vertical(
        *[
            rrb.Spatial2DView(
                name=f"Inliers (up) against {what}; lost frames red",
                origin="/",
                contents=[f"{p}/slam/inliers_vs_{key}" for p in prefixes],
            )
            for key, what in (("rate", "body rate deg/s"), ("tilt", "10 x tilt deg"))
        ]
    )
    return rrb.Horizontal(
        rrb.Vertical(*images, log, row_shares=[*([2] * len(images)), 1]),
        series,
        scatter,
        column_shares=[1, 1.2, 0.8],
        name="SLAM",
    )
