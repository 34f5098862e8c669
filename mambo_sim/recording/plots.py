"""Static figures like the paper's Fig. 5 and Fig. 6 from a recording (matplotlib, optional).

One PNG of ``FIG_SIZE_PX`` (1600 x 1200 px): left column roll, pitch (with the +-bound
lines) and yaw, actual and reference (Fig. 5a-c); middle column x, y, z and their
references in the paper's NED frame (Fig. 6a-c); right column the flown 3D path with the
waypoints (Fig. 6d), drawn with y and z axes reversed so that it looks like the z-up world
while its tick labels stay NED.  A comparison recording overlays every controller.
Everything comes from the file alone (``recording.inspect_recording``).
"""

from __future__ import annotations

import contextlib
import os
import uuid
from pathlib import Path

import numpy as np

from mambo_sim.errors import RecordingError
from mambo_sim.plant.frames import vec_mujoco_to_paper

FIG_SIZE_PX = (1600, 1200)
DPI = 100
_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2")
_BOUND = "#d62728"
_REF = "#ff7f0e"


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg", force=True)
        import matplotlib.pyplot as plt
    except ImportError:
        raise RecordingError(
            'plotting needs matplotlib, an optional extra: pip install -e ".[plot]"'
        ) from None
    return plt


def plot_recording(path: Path, out: Path, *, overwrite: bool = False) -> Path:
    """Draw Fig. 5 and Fig. 6 of the recording at ``path`` into the PNG ``out``; return it."""
    from mambo_sim.recording import inspect_recording
    from mambo_sim.recording.writer import check_new_file

    path, out = Path(path), Path(out)
    check_new_file(out, suffixes=(".png",), kind="PNG figure", overwrite=overwrite)
    plt = _pyplot()
    ins = inspect_recording(path)
    if not ins.runs:
        raise RecordingError(f"{path}: not a mambo-sim recording (no embedded run summary)")
    fig = _figure(plt, ins)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(f".{out.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp.png")
        try:
            fig.savefig(tmp, dpi=DPI, format="png")
            if not overwrite and out.exists():
                raise RecordingError(f"{out} exists; pass --overwrite to replace it")
            os.replace(tmp, out)
        finally:
            with contextlib.suppress(OSError):
                tmp.unlink()
    except OSError as exc:
        raise RecordingError(f"{out}: cannot write ({exc.strerror})") from None
    finally:
        plt.close(fig)
    return out


def _series(ins, key: str) -> tuple[np.ndarray, np.ndarray]:
    if key not in ins.series:
        return np.zeros(0), np.zeros(0)
    return ins.times[key], ins.series[key]


def _figure(plt, ins):
    w, h = FIG_SIZE_PX
    fig = plt.figure(figsize=(w / DPI, h / DPI), dpi=DPI)
    gs = fig.add_gridspec(
        3,
        3,
        width_ratios=[1, 1, 1.45],
        hspace=0.35,
        wspace=0.25,
        left=0.05,
        right=0.99,
        top=0.92,
        bottom=0.06,
    )
    runs = ins.runs
    compare = len(runs) > 1
    first = runs[0]["summary"]
    titles = ("(a) roll", "(b) pitch", "(c) yaw")
    att = (
        ("roll", "phi", "phi_r", "roll_bound"),
        ("pitch", "theta", "theta_r", "pitch_bound"),
        ("yaw", "psi", "psi_r", None),
    )
    for row, (entity, act, ref, bound) in enumerate(att):
        ax = fig.add_subplot(gs[row, 0])
        for i, run in enumerate(runs):
            p, c = run.get("prefix", ""), _COLORS[i % len(_COLORS)]
            label = f" {run['controller']}" if compare else ""
            ref_entity = entity if entity != "yaw" else "yaw_ref"
            ax.plot(
                *_series(ins, f"{p}/attitude/{entity}[{act}]"),
                color=c,
                lw=1.4,
                label=f"{_greek(act)}{label}",
            )
            ref_key = f"{p}/attitude/{ref_entity}[{ref}]"
            if ref_key in ins.series:  # a controller may give no attitude reference
                ax.plot(
                    *_series(ins, ref_key),
                    color=c if compare else _REF,
                    lw=1.0,
                    ls="--",
                    alpha=0.9,
                    label=f"{_greek(ref)}{label}",
                )
        if bound is not None:
            b = first["roll_bound_deg"] if entity == "roll" else first["pitch_bound_deg"]
            for sgn in (1, -1):
                ax.axhline(
                    sgn * b,
                    color=_BOUND,
                    ls=":",
                    lw=1.2,
                    label=f"±{b:g} deg bound" if sgn > 0 else None,
                )
        ax.set_title(f"Fig. 5{titles[row]}")
        ax.set_ylabel(f"{entity} (deg)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
        if row == 2:
            ax.set_xlabel("sim_time (s)")
    for row, axis in enumerate("xyz"):
        ax = fig.add_subplot(gs[row, 1])
        for i, run in enumerate(runs):
            p, c = run.get("prefix", ""), _COLORS[i % len(_COLORS)]
            label = f" {run['controller']}" if compare else ""
            ax.plot(
                *_series(ins, f"{p}/position/{axis}[{axis}]"),
                color=c,
                lw=1.4,
                label=f"{axis}{label}",
            )
            if i == 0 or not compare:
                ax.plot(
                    *_series(ins, f"{p}/position/{axis}_ref[{axis}_r]"),
                    color="#555555" if compare else _REF,
                    lw=1.0,
                    ls="--",
                    label=f"{axis}_r",
                )
        ax.set_title(f"Fig. 6({'abc'[row]}) {axis}")
        ax.set_ylabel(f"{axis} (m, NED{', down' if axis == 'z' else ''})")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
        if row == 2:
            ax.set_xlabel("sim_time (s)")
    ax3 = fig.add_subplot(gs[:, 2], projection="3d")
    allp = []
    for i, run in enumerate(runs):
        p, c = run.get("prefix", ""), _COLORS[i % len(_COLORS)]
        x, y, z = _path(ins, p)
        if len(x):
            allp.append(np.column_stack([x, y, z]))
            ax3.plot(x, y, z, color=c, lw=1.5, label=run["controller"])
            s = run["summary"]
            if s.get("crashed"):
                ax3.scatter(
                    [x[-1]],
                    [y[-1]],
                    [z[-1]],
                    color=_BOUND,
                    marker="x",
                    s=80,
                    label=f"crash ({run['controller']})",
                )
    wp = _waypoints(ins)
    if len(wp):
        ax3.plot(wp[:, 0], wp[:, 1], wp[:, 2], color="#555555", ls="--", lw=1.0, label="reference")
        ax3.scatter(
            wp[:, 0],
            wp[:, 1],
            wp[:, 2],
            color="k",
            s=25,
            depthshade=False,
            label="start and waypoints",
        )
    if len(wp):
        allp.append(wp)
    _limits_3d(ax3, allp)
    ax3.invert_yaxis()  # NED drawn as the z-up world: a rotation by pi about x
    ax3.invert_zaxis()
    ax3.set_xlabel("x north (m)")
    ax3.set_ylabel("y east (m)")
    ax3.set_zlabel("z down (m)")
    ax3.set_title("Fig. 6(d) 3D path (NED, drawn up = up)")
    ax3.legend(fontsize=7, loc="upper left")
    status = []
    for run in runs:
        s = run["summary"]
        if s.get("crashed"):
            status.append(f"{run['controller']} crashed at {s.get('crash_time_s', 0):.2f} s")
        if s.get("interrupted"):
            status.append(f"{run['controller']} interrupted at {s.get('sim_time_s', 0):.2f} s")
    names = ", ".join(r["controller"] for r in runs)
    fig.suptitle(
        f"{first.get('scenario', '')}: {names}" + (f"  [{'; '.join(status)}]" if status else "")
    )
    return fig


def _limits_3d(ax, parts, min_span: float = 0.5) -> None:
    """Equal scale on the three axes, each spanning at least ``min_span`` m."""
    pts = np.concatenate(parts) if parts else np.zeros((0, 3))
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if not len(pts):
        return
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    mid, span = (lo + hi) / 2, max(float(np.max(hi - lo)) * 1.1, min_span)
    ax.set_xlim(mid[0] - span / 2, mid[0] + span / 2)
    ax.set_ylim(mid[1] - span / 2, mid[1] + span / 2)
    ax.set_zlim(mid[2] - span / 2, mid[2] + span / 2)
    ax.set_box_aspect((1, 1, 1))


def _path(ins, p: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x, y, z on one time grid (series are stored at their own change rows; see recording)."""
    keys = [f"{p}/position/{a}[{a}]" for a in "xyz"]
    if any(k not in ins.series or not len(ins.series[k]) for k in keys):
        return np.zeros(0), np.zeros(0), np.zeros(0)
    t = np.unique(np.concatenate([ins.times[k] for k in keys]))
    x, y, z = (ins.resample(k, t) for k in keys)
    return x, y, z


def _waypoints(ins) -> np.ndarray:
    """Start and waypoints in NED from /world/waypoints (stored in the z-up world)."""
    pts = ins.static.get(("/world/waypoints", "Points3D:positions"))
    if not pts:
        return np.zeros((0, 3))
    return np.array([vec_mujoco_to_paper(*p) for p in pts], dtype=float)


def _greek(name: str) -> str:
    base, _, sub = name.partition("_")
    sym = {"phi": "φ", "theta": "θ", "psi": "ψ"}.get(base, base)
    return f"{sym}_{sub}" if sub else sym
