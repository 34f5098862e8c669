"""A video of a flight: the ``down`` and ``chase`` cameras side by side, time, tilt and bound.

Frames are rendered offscreen by MuJoCo (plant/camera.py's EGL / OSMesa context) from the
vehicle's pose, either of a finished run (its Trace) or of a recording (its 100 Hz
``/world/vehicle`` transform), and encoded to H.264 by PyAV (the optional extra ``video``).
Each frame shows the simulated time, the roll and pitch as bars against the bound (green
inside, red at or over it) and the bound in numbers, drawn with MuJoCo's own overlay font.
The scene is models/scene.xml: plant changes of the scenario (mass, motor lag) do not change
what the cameras see.
"""

from __future__ import annotations

import contextlib
import errno
import math
import os
import uuid
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from mambo_sim.errors import RecordingError

VIEWS = ("down", "chase")  # model cameras, left to right
DEFAULT_FPS = 30
DEFAULT_SIZE = (480, 360)  # each view, px


@dataclass(frozen=True)
class Flight:
    """What a video needs of a run: poses and tilt over time (z-up world, wxyz)."""

    t: np.ndarray  # (n,) s
    qpos: np.ndarray  # (n, 7) position m, quaternion wxyz
    roll_deg: np.ndarray  # (n,) phi, paper frame
    pitch_deg: np.ndarray  # (n,) theta
    roll_bound_deg: float
    pitch_bound_deg: float
    title: str

    def at(self, times: np.ndarray) -> np.ndarray:
        """Row index of the last sample at or before each time."""
        return np.clip(np.searchsorted(self.t, times + 1e-9, side="right") - 1, 0, len(self.t) - 1)


def flight_of_result(result) -> Flight:
    tr = result.trace
    b = result.scenario.controller.bounds
    return Flight(
        t=np.asarray(tr.t, dtype=float),
        qpos=np.asarray(tr.qpos, dtype=float),
        roll_deg=np.degrees(tr.state.phi),
        pitch_deg=np.degrees(tr.state.theta),
        roll_bound_deg=float(b.roll_deg),
        pitch_bound_deg=float(b.pitch_deg),
        title=f"{result.summary.scenario} / {result.controller}",
    )


def flight_of_recording(path: Path, *, run: str | None = None) -> Flight:
    """The flight of one run of a recording (``run``: its controller; default the first)."""
    from mambo_sim.recording.reader import inspect_recording

    ins = inspect_recording(Path(path))
    if not ins.runs:
        raise RecordingError(f"{path}: no mambo-sim runs in it (no embedded summary)")
    names = [str(r.get("controller")) for r in ins.runs]
    if run is None:
        chosen = ins.runs[0]
    elif run in names:
        chosen = ins.runs[names.index(run)]
    else:
        from mambo_sim.errors import did_you_mean

        raise RecordingError(
            f"--run: expected one of {', '.join(names)}, got {run!r}" + did_you_mean(run, names)
        )
    p = chosen.get("prefix") or ""
    key_t = (f"{p}/world/vehicle", "Transform3D:translation")
    key_q = (f"{p}/world/vehicle", "Transform3D:quaternion")
    if key_t not in ins.columns or key_q not in ins.columns:
        raise RecordingError(f"{path}: has no {p}/world/vehicle transform to draw")
    ct, cq = ins.columns[key_t], ins.columns[key_q]
    t = ct.t
    pos = ct.numpy().reshape(len(t), 3)
    xyzw = cq.numpy().reshape(len(cq.t), 4)
    quat = np.column_stack([xyzw[:, 3], xyzw[:, :3]])  # rerun's xyzw -> MuJoCo's wxyz
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)  # stored as float32
    roll = ins.resample(f"{p}/attitude/roll[phi]", t)
    pitch = ins.resample(f"{p}/attitude/pitch[theta]", t)
    s = chosen["summary"]
    return Flight(
        t=t,
        qpos=np.column_stack([pos, quat]),
        roll_deg=roll,
        pitch_deg=pitch,
        roll_bound_deg=float(s["roll_bound_deg"]),
        pitch_bound_deg=float(s["pitch_bound_deg"]),
        title=f"{s.get('scenario')} / {chosen.get('controller')}",
    )


class ViewRenderer:
    """Both views (``VIEWS``, left to right) into one offscreen buffer and one GL context,
    overlay drawn on top, read back once (the video's and the env's ``render()``)."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int, backend: str = "auto"):
        from mambo_sim.plant.camera import CameraError, open_gl_context

        self.model = model
        self.w, self.h = width, height
        vis = model.vis
        vis.quality.offsamples = 0
        vis.global_.offwidth = max(vis.global_.offwidth, 2 * width)
        vis.global_.offheight = max(vis.global_.offheight, height)
        self.cams = []
        for name in VIEWS:
            cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
            if cid < 0:
                raise CameraError(f"the model has no camera named {name!r}")
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            cam.fixedcamid = cid
            self.cams.append(cam)
        self.backend, self._gl = open_gl_context(2 * width, height, backend)
        self._ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx)
        self._scene = mujoco.MjvScene(model, maxgeom=max(100, 2 * model.ngeom))
        self._opt = mujoco.MjvOption()
        self._data = mujoco.MjData(model)
        self._buf = np.empty((height, 2 * width, 3), dtype=np.uint8)

    def frame(self, qpos, text: dict, bars) -> np.ndarray:
        """One frame; ``text``: mjtGridPos -> (left column, right column) over the whole
        frame; ``bars``: rectangles and colours drawn last."""
        m, d = self.model, self._data
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)  # the chase camera tracks the subtree centre of mass
        mujoco.mj_camlight(m, d)
        self._gl.make_current()
        for k, cam in enumerate(self.cams):
            rect = mujoco.MjrRect(k * self.w, 0, self.w, self.h)
            mujoco.mjv_updateScene(
                m, d, self._opt, None, cam, mujoco.mjtCatBit.mjCAT_ALL, self._scene
            )
            self._scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
            self._scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
            mujoco.mjr_render(rect, self._scene, self._ctx)
        full = mujoco.MjrRect(0, 0, 2 * self.w, self.h)
        for (grid, view), (left, right) in text.items():
            rect = mujoco.MjrRect(view * self.w, 0, self.w, self.h)
            mujoco.mjr_overlay(mujoco.mjtFont.mjFONT_NORMAL, grid, rect, left, right, self._ctx)
        for rect, rgba in bars:
            mujoco.mjr_rectangle(mujoco.MjrRect(*rect), *rgba)
        mujoco.mjr_readPixels(self._buf, None, full, self._ctx)
        return np.flipud(self._buf)

    def close(self) -> None:
        from mambo_sim.plant.camera import free_gl

        free_gl(self._gl, self._ctx)
        self._gl = self._ctx = None


BAR_GREEN = (0.2, 0.75, 0.3, 1.0)
BAR_RED = (0.9, 0.15, 0.15, 1.0)
BAR_BACK = (0.15, 0.15, 0.15, 0.8)
BOUND_MARK = (1.0, 1.0, 1.0, 1.0)


def tilt_bars(
    width: int, height: int, roll: float, pitch: float, roll_b: float, pitch_b: float
) -> list[tuple[tuple[int, int, int, int], tuple]]:
    """Rectangles (x, y, w, h from the bottom left; rgba) of the two tilt bars.

    Placed right of the roll / pitch text at the bottom left of the left view (roll
    below, pitch above, like the text); each bar spans 1.5 x the bound, the white mark is
    the bound, the fill |angle|.
    """
    out = []
    bw, x0 = int(0.55 * width), int(0.4 * width)
    line = 27  # px per overlay text line (mjFONTSCALE_150)
    bh = 12
    for j, (angle, bound) in enumerate(((roll, roll_b), (pitch, pitch_b))):
        y = 8 + j * line + (line - bh) // 2
        span = 1.5 * bound if bound > 0 else 1.0
        fill = int(bw * min(abs(angle) / span, 1.0)) if math.isfinite(angle) else 0
        mark = int(bw * bound / span)
        out.append(((x0, y, bw, bh), BAR_BACK))
        out.append(((x0, y, fill, bh), BAR_RED if abs(angle) >= bound else BAR_GREEN))
        out.append(((x0 + mark - 1, y - 2, 3, bh + 4), BOUND_MARK))
    return out


def flight_overlay(
    width: int,
    height: int,
    t_s: float,
    roll: float,
    pitch: float,
    roll_b: float,
    pitch_b: float,
    title: str,
) -> tuple[dict, list]:
    """The text and tilt bars of one frame (``ViewRenderer.frame``'s ``text`` and ``bars``):
    time, tilt, roll and pitch (deg) against the bounds, the title and the views' names."""
    tilt = math.degrees(
        math.acos(min(1.0, math.cos(math.radians(roll)) * math.cos(math.radians(pitch))))
    )
    text = {
        (mujoco.mjtGridPos.mjGRID_TOPLEFT, 0): (
            "t\ntilt\nbound",
            f"{t_s:.2f} s\n{tilt:.2f} deg\n{roll_b:g} / {pitch_b:g} deg",
        ),
        (mujoco.mjtGridPos.mjGRID_BOTTOMLEFT, 0): (
            "pitch\nroll",
            f"{pitch:+6.2f} deg\n{roll:+6.2f} deg",
        ),
        (mujoco.mjtGridPos.mjGRID_TOPRIGHT, 1): ("", title),
        (mujoco.mjtGridPos.mjGRID_TOPRIGHT, 0): ("", "down camera"),
        (mujoco.mjtGridPos.mjGRID_BOTTOMRIGHT, 1): ("", "chase camera"),
    }
    return text, tilt_bars(width, height, roll, pitch, roll_b, pitch_b)


def write_video(
    flight: Flight,
    out: Path,
    *,
    fps: int = DEFAULT_FPS,
    size: tuple[int, int] = DEFAULT_SIZE,
    speed: float = 1.0,
    overwrite: bool = False,
    progress=None,
    backend: str = "auto",
) -> int:
    """Encode ``flight`` to ``out`` (.mp4, H.264); return the number of frames.

    One frame every ``speed / fps`` s of simulated time; ``size`` is each view's width and
    height (even numbers).  Written under a temporary name, then renamed.
    """
    out = Path(out)
    check_video_path(out, overwrite=overwrite)
    av = _import_av()
    from mambo_sim.plant.model import SCENE_XML, load_model

    w, h = size
    if w % 2 or h % 2 or w < 32 or h < 32:
        raise RecordingError(
            f"--size: expected even width and height of at least 32 px, got {w}x{h}"
        )
    if not (fps > 0 and speed > 0):
        raise RecordingError(f"--fps and --speed must be > 0, got {fps} and {speed}")
    end = float(flight.t[-1]) if len(flight.t) else 0.0
    times = np.arange(0.0, end + 1e-9, speed / fps)
    rows = flight.at(times)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp.mp4")
    renderer = ViewRenderer(load_model(SCENE_XML), w, h, backend)
    try:
        with av.open(str(tmp), mode="w") as container:
            stream = container.add_stream("libx264", rate=fps)
            stream.width, stream.height = 2 * w, h
            stream.pix_fmt = "yuv420p"
            stream.options = {"crf": "20", "preset": "veryfast"}
            for k, (ts, i) in enumerate(zip(times, rows, strict=True)):
                roll, pitch = float(flight.roll_deg[i]), float(flight.pitch_deg[i])
                text, bars = flight_overlay(
                    w,
                    h,
                    ts,
                    roll,
                    pitch,
                    flight.roll_bound_deg,
                    flight.pitch_bound_deg,
                    flight.title,
                )
                img = renderer.frame(flight.qpos[i], text, bars)
                frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(img), format="rgb24")
                for packet in stream.encode(frame):
                    container.mux(packet)
                if progress is not None:
                    progress(k + 1, len(times))
            for packet in stream.encode():
                container.mux(packet)
        _commit(tmp, out, overwrite=overwrite)
    except OSError as exc:  # PyAV's errors (a full disk: ENOSPC) are OSErrors
        why = exc.strerror or str(exc)
        if getattr(exc, "errno", None) == errno.ENOSPC:
            why = f"no space left on the device holding {out.parent}"
        raise RecordingError(
            f"{out}: cannot write the video ({why}); nothing was written under this name"
        ) from None
    finally:
        renderer.close()
        with contextlib.suppress(OSError):
            tmp.unlink()
    return len(times)


def check_video_path(out: Path, *, overwrite: bool) -> None:
    from mambo_sim.recording.writer import check_new_file

    check_new_file(out, suffixes=(".mp4",), kind="video", overwrite=overwrite)


def _commit(tmp: Path, out: Path, *, overwrite: bool) -> None:
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        if not overwrite and out.exists():
            raise RecordingError(f"{out} exists; pass --overwrite to replace it")
        os.replace(tmp, out)
    except OSError as exc:
        raise RecordingError(f"{out}: cannot write ({exc.strerror})") from None


def _import_av():
    try:
        import av
    except ImportError:
        raise RecordingError('video needs PyAV: pip install "mambo-sim[video]" (or av)') from None
    return av
