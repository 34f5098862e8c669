"""The Mambo's down camera as a sensor: frames rendered inside the step loop at the camera
rate, with an exposure time (motion blur by averaging sub-frames) and optional seeded sensor
noise, as grey uint8 images for the front end.

Blur.  A frame that ends at physics row i integrates the scene over the exposure window, the
last ``exposure_steps`` rows.  It is the mean of K sub-frames rendered at poses spread evenly
over the window (K = 1: the middle row).  K adapts to the motion (reference/findings.md item
12): one sub-frame per pixel of predicted image motion over the exposure, at most one per
physics row and at most ``max_subframes``.  Sub-frames spaced several pixels apart would make
ghost copies that track better than true blur; one per pixel does not, at a fraction of the
cost of one per row.  The motion predicted is that of the image corners from the body rates
and the velocity (a bound on |flow| of a pinhole over a floor at the camera's height):
f |w_xy| + |w_z| r_corner + f |v_xy| / h, at its largest over the exposure's rows (``push``
takes each row's), times the exposure: the motion at the end of the exposure alone
under-samples a frame whose motion peaked earlier in it.

What the front end needs only: grey levels (BT.601, as OpenCV's RGB2GRAY) at the configured
size; one GL context for the whole run, preallocated buffers.
"""

from __future__ import annotations

import math
from collections import deque

import cv2
import numpy as np

from mambo_sim.plant.camera import OffscreenCamera

NOISE_STREAM = 0xC4_3E_9A  # SeedSequence spawn key: the camera's noise draws


class BlurCamera:
    """Renders blurred, noisy grey frames of one model camera from a history of qpos rows."""

    def __init__(self, model, cfg, *, dt: float, seed: int) -> None:
        self.cfg = cfg
        self.cam = OffscreenCamera(model, cfg.camera, cfg.width_px, cfg.height_px, cfg.backend)
        self.width, self.height = cfg.width_px, cfg.height_px
        self.dt = dt
        self.focal_px = self.cam.focal_px
        self.exposure_steps = max(1, round(cfg.exposure_s / dt))
        cap = self.exposure_steps if cfg.max_subframes is None else cfg.max_subframes
        self.max_subframes = max(1, min(cap, self.exposure_steps))
        self.corner_px = 0.5 * math.hypot(self.width, self.height)
        self.history: deque = deque(maxlen=self.exposure_steps)  # qpos rows, newest last
        self.flows: deque = deque(maxlen=self.exposure_steps)  # px/s of each row, likewise
        self._grey = np.empty((self.height, self.width), dtype=np.uint8)
        self._acc = np.zeros((self.height, self.width), dtype=np.float32)
        self._tmp = np.empty((self.height, self.width), dtype=np.float32)
        self._noise = np.empty((self.height, self.width), dtype=np.float32)
        self._out = np.empty((self.height, self.width), dtype=np.uint8)
        self.rng = np.random.default_rng(np.random.SeedSequence([seed, NOISE_STREAM]))

    def push(self, qpos: list, flow_px_s: float = 0.0) -> None:
        """Record one physics row's configuration and its predicted image motion
        (``flow_px_s``; call every step, before ``frame``)."""
        self.history.append(qpos)
        self.flows.append(flow_px_s)

    def flow_px_s(
        self, rate_body: tuple[float, float, float], speed_xy: float, height_m: float
    ) -> float:
        """The predicted corner speed in px/s at one instant (module docstring)."""
        wx, wy, wz = rate_body
        f = self.focal_px
        return (
            f * math.hypot(wx, wy) + abs(wz) * self.corner_px + f * speed_xy / max(height_m, 0.05)
        )

    def exposure_subframes(self) -> int:
        """K for the largest motion over the exposure's rows (as ``push`` recorded them)."""
        flow = max(self.flows) if self.flows else 0.0
        k = math.ceil(flow * self.exposure_steps * self.dt - 1e-9)
        return max(1, min(k, self.max_subframes, len(self.history)))

    def subframes(
        self, rate_body: tuple[float, float, float], speed_xy: float, height_m: float
    ) -> int:
        """K for the motion at one instant only (``exposure_subframes`` is the loop's)."""
        flow_px_s = self.flow_px_s(rate_body, speed_xy, height_m)
        k = math.ceil(flow_px_s * self.exposure_steps * self.dt - 1e-9)
        return max(1, min(k, self.max_subframes, len(self.history)))

    def frame(self, k: int) -> tuple[np.ndarray, np.ndarray | None]:
        """The grey frame from the last rows of the history with k sub-frames, and the qpos
        row at mid-exposure (the pose the blurred image stands for).  The array is the
        camera's buffer: copy it to keep it."""
        rows = self.history
        n = len(rows)
        mid = rows[(n - 1) // 2] if n else None
        picks = [(n - 1) // 2] if k <= 1 else [round(j * (n - 1) / (k - 1)) for j in range(k)]
        acc, tmp = self._acc, self._tmp
        for j, idx in enumerate(picks):
            raw = self.cam.render_raw(rows[idx])
            cv2.cvtColor(raw, cv2.COLOR_RGB2GRAY, dst=self._grey)
            if len(picks) == 1:
                break
            if j == 0:
                acc[:] = self._grey
            else:
                np.add(acc, self._grey, out=acc, casting="unsafe")
        if len(picks) > 1 or self.cfg.noise_std > 0.0:
            if len(picks) > 1:
                np.multiply(acc, 1.0 / len(picks), out=tmp)
            else:
                tmp[:] = self._grey
            if self.cfg.noise_std > 0.0:
                self.rng.standard_normal(out=self._noise, dtype=np.float32)
                tmp += self._noise * np.float32(self.cfg.noise_std)
            np.clip(tmp + 0.5, 0.0, 255.0, out=tmp)
            self._grey[:] = tmp  # truncation of x + 0.5: rounding
        cv2.flip(self._grey, 0, dst=self._out)  # OpenGL rows run bottom-up
        return self._out, mid

    def close(self) -> None:
        self.cam.close()
