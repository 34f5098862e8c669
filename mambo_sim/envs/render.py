"""``render()`` of the envs: the ``down`` and ``chase`` cameras side by side, as the videos.

``rgb_array``: an (height, 2 width, 3) uint8 frame of the current true pose, drawn by
``recording.video.ViewRenderer`` (both views in one offscreen GL context, plant/camera.py's
EGL or OSMesa) with the video's overlay (time, tilt, roll and pitch bars against the
scenario's bound).  ``human``: the same frame in an OpenCV window; it needs a display
(``DISPLAY`` or ``WAYLAND_DISPLAY``) and an OpenCV built with a GUI, and says so at the env's
construction when either is missing.  The scene is models/scene.xml, as for the videos.
"""

from __future__ import annotations

import contextlib
import math
import os
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # annotations only (OpenGL is imported when a frame is made)
    from mambo_sim.recording.video import ViewRenderer

RENDER_MODES = ("rgb_array", "human")
DEFAULT_RENDER_SIZE = (320, 240)  # each view, px


def check_render_mode(render_mode: str | None, width: int, height: int) -> None:
    """ValueError naming the argument for a mode or size the env cannot render."""
    if render_mode is None:
        return
    if render_mode not in RENDER_MODES:
        raise ValueError(
            f"render_mode: expected None or one of "
            f"{', '.join(map(repr, RENDER_MODES))}, got {render_mode!r}"
        )
    for name, v in (("render_width", width), ("render_height", height)):
        if not (isinstance(v, int) and 32 <= v <= 4096):
            raise ValueError(f"{name}: expected an integer number of px in 32..4096, got {v!r}")
    if render_mode == "human":
        why = no_display()
        if why is not None:
            raise ValueError(
                f"render_mode='human': {why}; use render_mode='rgb_array' "
                "(frames as arrays) or record_path= (mambo-sim video)"
            )


def no_display() -> str | None:
    """Why a window cannot be shown here (None: it can)."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return "no display (DISPLAY and WAYLAND_DISPLAY are unset)"
    try:
        import cv2
    except ImportError:
        return "OpenCV is not installed"
    info = cv2.getBuildInformation()
    gui = info.split("GUI:", 1)[1].split("\n", 1)[0].strip() if "GUI:" in info else "NONE"
    if gui.upper().startswith("NONE"):
        return "this OpenCV has no GUI (opencv-python-headless)"
    return None


class EnvRenderer:
    """Frames of one env; the GL context is made at the first frame, freed by ``close``."""

    def __init__(
        self, mode: str, width: int, height: int, bounds_deg: tuple[float, float], title: str
    ) -> None:
        self.mode = mode
        self.width, self.height = width, height
        self.bounds_deg = bounds_deg
        self.title = title
        self._views: ViewRenderer | None = None  # made when a frame is first asked for
        self._window = f"mambo-sim: {title}"

    def frame(self, qpos, t_s: float, roll_rad: float, pitch_rad: float) -> np.ndarray:
        from mambo_sim.recording.video import ViewRenderer, flight_overlay

        if self._views is None:
            from mambo_sim.plant.model import SCENE_XML, load_model

            self._views = ViewRenderer(load_model(SCENE_XML), self.width, self.height)
        rb, pb = self.bounds_deg
        text, bars = flight_overlay(
            self.width,
            self.height,
            t_s,
            math.degrees(roll_rad),
            math.degrees(pitch_rad),
            rb,
            pb,
            self.title,
        )
        return np.ascontiguousarray(self._views.frame(qpos, text, bars))

    def show(self, image: np.ndarray) -> None:
        import cv2

        cv2.imshow(self._window, cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
        cv2.waitKey(1)

    def close(self) -> None:
        if self._views is not None:
            self._views.close()
            self._views = None
        if self.mode == "human":
            import cv2

            with contextlib.suppress(cv2.error):  # never shown: no window to destroy
                cv2.destroyWindow(self._window)
