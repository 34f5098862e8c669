"""Visual odometry: the camera's position from the front end's homographies, the measured
attitude (IMU) and the measured altitude (ultrasound), as the Mambo's flight software does.

Geometry (docs/vision.md).  Camera frames use OpenCV's axes (x right, y down, z along the
optical axis).  For the floor z = 0 of the z-up world and a keyframe camera 1 at p1 with
rotation R1 (world -> camera) and height d = p1_z, floor points satisfy n^T X1 = d with
n = -R1 e_z, and a second camera (R2, p2) sees X2 = (R + t n^T / d) X1, R = R2 R1^T,
t = R2 (p1 - p2).  So the normalised homography Hn = K^-1 H K, scaled so that its middle
singular value is 1 (a property of every planar homography), gives t = d (Hn - R) n and
p2 = p1 - R2^T t.  Rotation and height come from the measured state; the image gives the
translation.  Only x and y of the estimate are used (z stays the altimeter's).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from mambo_sim.plant.frames import mujoco_from_state

#: MuJoCo camera axes (x right, y up, looking along -z) -> OpenCV's (x right, y down, +z).
GL_TO_CV = np.diag([1.0, -1.0, -1.0])


def intrinsics(width: int, height: int, focal_px: float) -> np.ndarray:
    """K of a pinhole with square pixels, principal point at the image centre (pixel centres
    at integer coordinates, as OpenCV's keypoints)."""
    return np.array(
        [[focal_px, 0.0, 0.5 * (width - 1)], [0.0, focal_px, 0.5 * (height - 1)], [0.0, 0.0, 1.0]]
    )


def body_rotation(qpos: np.ndarray | list[float]) -> np.ndarray:
    """(3, 3) FLU body axes in the z-up world (columns) from a qpos row (quaternion wxyz)."""
    out = np.empty(9)
    mujoco.mju_quat2Mat(out, np.asarray(qpos[3:7], dtype=float))
    return out.reshape(3, 3)


class CameraGeometry:
    """Where the camera sits on the body and how it projects."""

    def __init__(self, model, camera_id: int, width: int, height: int, focal_px: float) -> None:
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, model.cam_quat[camera_id])
        self.R_bc = rot.reshape(3, 3) @ GL_TO_CV  # OpenCV camera axes in the body (columns)
        self.p_bc = np.array(model.cam_pos[camera_id], dtype=float)  # in the body, from CoM
        self.K = intrinsics(width, height, focal_px)
        self.K_inv = np.linalg.inv(self.K)
        w1, h1 = width - 1.0, height - 1.0
        self.corners = np.array([[0.0, 0.0, 1.0], [w1, 0.0, 1.0], [w1, h1, 1.0], [0.0, h1, 1.0]])

    def pose(self, qpos: np.ndarray | list[float]) -> tuple[np.ndarray, np.ndarray]:
        """(R world -> camera, camera position in the world) of a body configuration."""
        R_wb = body_rotation(qpos)
        R_wc = R_wb @ self.R_bc
        return R_wc.T, np.asarray(qpos[:3], dtype=float) + R_wb @ self.p_bc

    def homography(self, pose1, pose2) -> np.ndarray:
        """The floor's homography camera 1 pixels -> camera 2 pixels (H[2, 2] = 1)."""
        R1, p1 = pose1
        R2, p2 = pose2
        n = -R1[:, 2]
        d = p1[2]
        H = self.K @ (R2 @ R1.T + np.outer(R2 @ (p1 - p2), n) / d) @ self.K_inv
        return H / H[2, 2]

    def translation(self, H: np.ndarray, pose1, R2: np.ndarray) -> np.ndarray:
        """Camera 2's world position from H (1 -> 2), camera 1's pose and camera 2's rotation."""
        R1, p1 = pose1
        Hn = self.K_inv @ H @ self.K
        Hn = Hn / np.linalg.svd(Hn, compute_uv=False)[1]
        if np.linalg.det(Hn) < 0.0:
            Hn = -Hn
        n = -R1[:, 2]
        t = p1[2] * ((Hn - R2 @ R1.T) @ n)
        return p1 - R2.T @ t

    def footprint(self, pose) -> np.ndarray | None:
        """(4, 2) world x, y of the image corners on the floor; None if a corner sees no floor."""
        R, p = pose
        rays = (R.T @ (self.K_inv @ self.corners.T)).T  # world directions
        if np.any(rays[:, 2] >= -1e-9):
            return None
        s = -p[2] / rays[:, 2]
        return p[:2] + rays[:, :2] * s[:, None]

    def motion_px(self, rows) -> float:
        """The image motion over consecutive qpos ``rows`` (an exposure): the longest path
        (px) an image corner travels, from the floor's true homography between each pair
        of consecutive rows (the corners move most under a rotation: a pinhole's flow grows
        with the distance from the centre).  0 for fewer than two rows."""
        rows = list(rows)
        total = np.zeros(4)
        prev = self.pose(rows[0]) if rows else None
        for q in rows[1:]:
            cur = self.pose(q)
            b = self.corners @ self.homography(prev, cur).T
            total += np.linalg.norm(b[:, :2] / b[:, 2:] - self.corners[:, :2], axis=1)
            prev = cur
        return float(np.max(total))

    def corner_error(self, H: np.ndarray, H_true: np.ndarray) -> float:
        """Largest distance (px) between where H and H_true put the image corners."""
        a = self.corners @ H.T
        b = self.corners @ H_true.T
        return float(np.max(np.linalg.norm(a[:, :2] / a[:, 2:] - b[:, :2] / b[:, 2:], axis=1)))


class VisualOdometry:
    """Position estimate from tracked frames; held or dead-reckoned while tracking is lost.

    Frames come at ``frame``; ``estimate(t)`` gives (x, y, vx, vy) in the z-up world at any
    step: the last frame's position moved on by the velocity estimate (constant-velocity
    prediction between frames).  ``lost_mode`` hold: while lost the position stays and the
    velocity is zero; dead_reckon: the last velocity carries on.
    """

    def __init__(
        self, geom: CameraGeometry, *, lost_mode: str, velocity_tau_s: float, x0: float, y0: float
    ) -> None:
        self.geom = geom
        self.lost_mode = lost_mode
        self.tau = velocity_tau_s
        # (R world -> camera, estimated camera position) of the keyframe
        self.kf_pose: tuple[np.ndarray, np.ndarray] | None = None
        self.t_last: float | None = None
        self.x, self.y = x0, y0  # body position estimate at t_last
        self.vx = self.vy = 0.0

    def estimate(self, t: float) -> tuple[float, float, float, float]:
        if self.t_last is None:
            return self.x, self.y, 0.0, 0.0
        dt = t - self.t_last
        return self.x + self.vx * dt, self.y + self.vy * dt, self.vx, self.vy

    def frame(self, t: float, track, qpos_meas: list) -> tuple[float, float]:
        """Update with one frame's ``Track``; ``qpos_meas`` is the measured state as a qpos
        row (attitude from the IMU, z from the altimeter; its x, y are not used).  Returns
        the body (x, y) estimate at t."""
        R_wb = body_rotation(qpos_meas)
        R2 = (R_wb @ self.geom.R_bc).T
        off = R_wb @ self.geom.p_bc
        if track.reinit or track.lost or track.H is None or self.kf_pose is None:
            x, y, vx, vy = self.estimate(t)
            if self.lost_mode == "hold" or self.t_last is None:
                x, y, vx, vy = self.x, self.y, 0.0, 0.0
            if track.reinit or self.kf_pose is None:  # a new keyframe at the estimate
                self.kf_pose = (R2, np.array([x + off[0], y + off[1], qpos_meas[2] + off[2]]))
            self.x, self.y, self.vx, self.vy, self.t_last = x, y, vx, vy, t
            return x, y
        cam = self.geom.translation(track.H, self.kf_pose, R2)
        x, y = float(cam[0] - off[0]), float(cam[1] - off[1])
        if self.t_last is not None and t > self.t_last:
            dt = t - self.t_last
            a = dt / (self.tau + dt)  # first-order low-pass of the frame-to-frame velocity
            self.vx += a * ((x - self.x) / dt - self.vx)
            self.vy += a * ((y - self.y) / dt - self.vy)
        self.x, self.y, self.t_last = x, y, t
        if track.new_keyframe:
            cam[2] = qpos_meas[2] + off[2]  # the altimeter's height for the next keyframe
            self.kf_pose = (R2, cam)
        return x, y


def measured_qpos(state) -> list:
    """A qpos row (z-up world, wxyz) of a paper-frame state: the frame boundary's inverse."""
    return mujoco_from_state(state)[0]


def tilt_deg(qpos: list) -> float:
    """Angle between the body z axis and the world vertical, deg."""
    x, y = qpos[4], qpos[5]
    return math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y)))))
