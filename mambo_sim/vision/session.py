"""Vision inside the step loop: the camera renders at its rate, the front end tracks, the
odometry estimates, and every frame is recorded with the truth it is judged against.

``build_vision`` makes a ``VisionSession`` for a scenario with ``vision:``; the loop calls its
``step`` once a physics step (``mambo_sim.run.simulate._loop``), and ``frames`` gives the
finished ``VisionFrames`` (also for an interrupted or crashed run).  With
``sensors.position: visual`` the measured state's x, y, vx, vy are replaced by the odometry's
estimate, so the position loop flies on what the camera sees.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mambo_sim.plant.frames import vec_mujoco_to_paper
from mambo_sim.plant.sensors import delay_steps, steps_at_rate
from mambo_sim.vision.frontend import FrontEnd
from mambo_sim.vision.odometry import CameraGeometry, VisualOdometry, measured_qpos, tilt_deg
from mambo_sim.vision.render import BlurCamera

if TYPE_CHECKING:  # annotations only
    from mambo_sim.scenario.spec import Scenario, VisionConfig

VISION_STREAM = 0x515_1A4  # SeedSequence spawn key of the vision seed


@dataclass(frozen=True)
class VisionFrames:
    """Every camera frame of a run (k frames), what the front end made of it, and the truth.

    Image axes: x right, y down, origin top left.  World vectors: MuJoCo z-up (x, y).
    ``keypoints``/``inlier_points`` are flat (sum, 2) arrays; frame j's rows are
    ``offsets[j]:offsets[j + 1]``.
    """

    t: np.ndarray  # (k,) s, end of each exposure
    step: np.ndarray  # (k,) int, physics row of each frame
    subframes: np.ndarray  # (k,) int, sub-frames averaged (blur)
    features: np.ndarray  # (k,) int
    matches: np.ndarray  # (k,) int
    inliers: np.ndarray  # (k,) int, of the accepted model (0: lost)
    reproj_px: np.ndarray  # (k,) mean inlier reprojection error, px (NaN: no model)
    lost: np.ndarray  # (k,) bool
    reinit: np.ndarray  # (k,) bool, keyframe taken after a loss (or the first frame)
    via: np.ndarray  # (k,) int: 0 none, 1 keyframe model, 2 previous frame chained
    model_error_px: np.ndarray  # (k,) corner distance accepted H vs true H (NaN: none)
    wrong: np.ndarray  # (k,) bool, accepted but model_error_px > wrong_model_px
    rate_degps: np.ndarray  # (k,) |body angular rate| at the frame (truth)
    tilt_deg: np.ndarray  # (k,) body tilt from vertical at the frame (truth)
    motion_px: np.ndarray  # (k,) image motion over the exposure (CameraGeometry.motion_px)
    outside: np.ndarray  # (k,) bool, part of the view lies beyond the textured floor
    vo_xy_m: np.ndarray  # (k, 2) odometry's body position estimate (z-up world), mid-exposure
    true_xy_m: np.ndarray  # (k, 2) true body position (z-up world) at mid-exposure
    images: np.ndarray  # (k, H, W) uint8 grey frames as the front end saw them
    keypoints: np.ndarray  # (sum, 2) float32
    inlier_points: np.ndarray  # (sum, 2) float32
    kp_offsets: np.ndarray  # (k + 1,) int
    inlier_offsets: np.ndarray  # (k + 1,) int
    focal_px: float
    frame_period_s: float
    wrong_model_px: float

    @property
    def vo_error_m(self) -> np.ndarray:
        """(k,) horizontal distance between the odometry and the truth."""
        return np.linalg.norm(self.vo_xy_m - self.true_xy_m, axis=1)


class VisionSession:
    """Camera + front end + odometry of one run, with preallocated per-frame records."""

    def __init__(self, plant, scenario: Scenario, n: int, dt: float) -> None:
        cfg = scenario.vision
        assert cfg is not None  # build_vision makes a session only for a vision: block
        self.cfg: VisionConfig = cfg
        self.dt = dt
        seed = cfg.seed if cfg.seed is not None else scenario.seed
        self.camera = BlurCamera(
            plant.model,
            cfg,
            dt=dt,
            seed=int(np.random.SeedSequence([seed, VISION_STREAM]).generate_state(1)[0]),
        )
        cam = self.camera.cam
        self.geom = CameraGeometry(
            plant.model, cam.camera_id, cfg.width_px, cfg.height_px, cam.focal_px
        )
        self.front = FrontEnd(cfg)
        s = scenario.sensors
        self.feeds_position = s is not None and s.position == "visual"
        self.steps = steps_at_rate(cfg.rate_hz, n, dt)
        self.is_frame = np.zeros(n + 1, dtype=bool)
        self.is_frame[self.steps] = True
        self.is_frame_list = self.is_frame.tolist()
        self.half_floor = 0.5 * cfg.floor_size_m
        k = len(self.steps)
        self.k = 0
        self.rec = {
            name: np.zeros(k, dtype=dt_)
            for name, dt_ in (
                ("t", float),
                ("step", int),
                ("subframes", int),
                ("features", int),
                ("matches", int),
                ("inliers", int),
                ("reproj_px", float),
                ("lost", bool),
                ("reinit", bool),
                ("via", int),
                ("model_error_px", float),
                ("wrong", bool),
                ("rate_degps", float),
                ("tilt_deg", float),
                ("motion_px", float),
                ("outside", bool),
            )
        }
        self.vo_xy = np.zeros((k, 2))
        self.true_xy = np.zeros((k, 2))
        self.images = np.zeros((k, cfg.height_px, cfg.width_px), dtype=np.uint8)
        self.kps: list[np.ndarray] = []
        self.inl: list[np.ndarray] = []
        # What the flight software measured since the exposure began.  The frame's time
        # stamp is the middle of its exposure; the measured sample of that instant arrives
        # ``sensors.delay_s`` later (the IMU is matched to the image by time stamp, as a
        # visual-inertial system does), and compensates the frame's rotation.
        self.delay_steps = delay_steps(s.delay_s, dt) if s is not None else 0
        self.seen_history: deque = deque(maxlen=self.camera.exposure_steps + self.delay_steps)
        self.vo: VisualOdometry | None = None
        self.kf_true: tuple[np.ndarray, np.ndarray] | None = None
        self.t_frame = None

    def step(self, i: int, qpos: list, state, seen):
        """One physics step: remember the pose, render and track at frame steps, and return
        what the controller sees (``seen`` with the visual x, y, vx, vy when it flies on
        vision).  ``state`` is the true state, ``qpos`` the true configuration (z-up)."""
        # the image motion of every row: the frame's blur is sampled for its largest
        self.camera.push(
            qpos,
            self.camera.flow_px_s(
                (state.p, state.q, state.r), math.hypot(state.vx, state.vy), -state.z
            ),
        )
        self.seen_history.append(seen)
        if self.is_frame_list[i]:
            self._frame(i, qpos, state, seen)
        if not self.feeds_position:
            return seen
        assert self.vo is not None  # frame 0 is a frame (is_frame_list[0]) and made it
        x, y, vx, vy = self.vo.estimate(i * self.dt)
        xn, yn, _ = vec_mujoco_to_paper(x, y, 0.0)
        vxn, vyn, _ = vec_mujoco_to_paper(vx, vy, 0.0)
        return seen._replace(x=xn, y=yn, vx=vxn, vy=vyn)

    def _frame(self, i: int, qpos: list, state, seen) -> None:
        n_cam = len(self.camera.history)
        back = n_cam - 1 - (n_cam - 1) // 2  # rows from the camera's middle sub-frame to now
        t = (i - back) * self.dt  # middle of the exposure
        hist = self.seen_history
        q_meas = measured_qpos(hist[len(hist) - 1 - max(back - self.delay_steps, 0)])
        if self.vo is None:
            self.vo = VisualOdometry(
                self.geom,
                lost_mode=self.cfg.lost_mode,
                velocity_tau_s=self.cfg.velocity_tau_s,
                x0=q_meas[0],
                y0=q_meas[1],
            )
        sub = self.camera.exposure_subframes()
        grey, q_mid = self.camera.frame(sub)
        assert q_mid is not None  # a frame is taken after at least one step of history
        tr = self.front.track(grey)
        x, y = self.vo.frame(t, tr, q_meas)
        pose_true = self.geom.pose(q_mid)
        err = math.nan
        if tr.reinit or tr.lost:
            self.kf_true = pose_true if tr.reinit else None
        else:
            if self.kf_true is not None and tr.H is not None:  # H is None only when lost
                err = self.geom.corner_error(tr.H, self.geom.homography(self.kf_true, pose_true))
            if tr.new_keyframe:
                self.kf_true = pose_true
        foot = self.geom.footprint(pose_true)
        outside = foot is None or bool(np.any(np.abs(foot) > self.half_floor))
        j = self.k
        r = self.rec
        r["t"][j], r["step"][j], r["subframes"][j] = i * self.dt, i, sub
        r["features"][j], r["matches"][j], r["inliers"][j] = tr.features, tr.matches, tr.inliers
        r["reproj_px"][j], r["lost"][j], r["reinit"][j], r["via"][j] = (
            tr.reproj_px,
            tr.lost,
            tr.reinit,
            tr.via,
        )
        r["model_error_px"][j] = err
        r["wrong"][j] = err > self.cfg.wrong_model_px  # NaN compares False
        r["rate_degps"][j] = math.degrees(math.sqrt(state.p**2 + state.q**2 + state.r**2))
        r["tilt_deg"][j] = tilt_deg(qpos)
        r["motion_px"][j] = self.geom.motion_px(self.camera.history)  # the exposure's rows
        r["outside"][j] = outside
        self.vo_xy[j] = x, y
        self.true_xy[j] = q_mid[0], q_mid[1]
        self.images[j] = grey
        self.kps.append(tr.keypoints)
        self.inl.append(tr.inlier_points)
        self.k = j + 1

    def frames(self) -> VisionFrames:
        k = self.k
        cfg = self.cfg

        def flat(parts):
            sizes = [len(p) for p in parts]
            off = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
            arr = (
                np.concatenate(parts).astype(np.float32) if parts else np.zeros((0, 2), np.float32)
            )
            return arr.reshape(-1, 2), off

        kp, kp_off = flat(self.kps[:k])
        il, il_off = flat(self.inl[:k])
        return VisionFrames(
            **{name: a[:k].copy() for name, a in self.rec.items()},
            vo_xy_m=self.vo_xy[:k].copy(),
            true_xy_m=self.true_xy[:k].copy(),
            images=self.images[:k].copy(),
            keypoints=kp,
            inlier_points=il,
            kp_offsets=kp_off,
            inlier_offsets=il_off,
            focal_px=float(self.camera.focal_px),
            frame_period_s=1.0 / cfg.rate_hz,
            wrong_model_px=float(cfg.wrong_model_px),
        )

    def close(self) -> None:
        self.camera.close()


def build_vision(plant, scenario: Scenario, n: int, dt: float) -> VisionSession | None:
    """The vision session of a scenario, or None without ``vision:``."""
    if scenario.vision is None:
        return None
    return VisionSession(plant, scenario, n, dt)
