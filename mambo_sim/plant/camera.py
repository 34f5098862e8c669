"""Images of a model camera (the Mambo's ``down`` camera), rendered offscreen on the CPU, and
the image motion a SLAM front end would have to follow (docs/plant.md).

The camera never changes the flight, so the frames are rendered after the loop from the
Trace's ``qpos`` rows: a run with a camera flies bit-identically to one without, and the loop
pays nothing for it.

OpenGL.  ``MUJOCO_GL`` is read once, when ``mujoco`` is first imported, and every mambo_sim
module imports mujoco before any scenario is known; setting it "when the camera is on" is
therefore too late in most programs.  So this module does not rely on it: it creates the
offscreen context itself from ``mujoco.egl`` or ``mujoco.osmesa`` (the classes MUJOCO_GL
would select) and makes the same MjrContext / mjv_updateScene / mjr_render /
mjr_readPixels calls as ``mujoco.Renderer``.  Order: MUJOCO_GL if it names egl or osmesa,
then EGL (libegl1 + libgl1-mesa-dri: llvmpipe on the CPU), then OSMesa (libosmesa6).  A
fallback inside one process works only while PyOpenGL has not fixed its platform yet; when
it has, start the process with MUJOCO_GL=osmesa.  Shadows, reflections and multisampling
(``offsamples``) are off: with them a frame costs ten times more or worse on llvmpipe
(docs/performance.md, "Figures behind the code").
"""

from __future__ import annotations

import importlib
import math
import os
import sys
from dataclasses import dataclass

import mujoco
import numpy as np

from mambo_sim.errors import MamboSimError
from mambo_sim.plant.sensors import steps_at_rate

BACKENDS = ("egl", "osmesa")


class CameraError(MamboSimError):
    """No offscreen OpenGL context could be made, or the camera does not exist."""


@dataclass(frozen=True)
class CameraFrames:
    """The camera of one run: frames and what moves between them.

    Image axes: x to the right, y down, origin top left.  ``rate_radps`` is the camera's
    angular velocity in its own frame (MuJoCo/OpenGL camera axes: x right, y up, z out of
    the image, the camera looks along -z).
    """

    name: str  # camera name in the model
    t: np.ndarray  # (k,) s, frame times
    step: np.ndarray  # (k,) int, the Trace row of each frame
    images: np.ndarray  # (k, H, W, 3) uint8 RGB
    rate_radps: np.ndarray  # (k, 3) camera angular velocity at the frame, camera axes
    image_diff: np.ndarray  # (k,) mean |grey_k - grey_(k-1)|, grey levels 0..255; NaN first
    flow_px: np.ndarray  # (k, 2) phase-correlation shift (x, y) from the previous frame, px
    flow_peak: np.ndarray  # (k,) phase-correlation peak: 1 a pure shift, near 0 no match
    focal_px: float  # focal length in pixels, from fovy and the height
    backend: str  # "egl" or "osmesa"

    @property
    def flow_px_per_s(self) -> np.ndarray:
        """(k, 2) image motion per second (flow over the frame interval)."""
        dt = np.diff(self.t, prepend=np.nan)
        return self.flow_px / dt[:, None]


def open_gl_context(width: int, height: int, backend: str = "auto"):
    """(name, context) of the first offscreen backend that works; CameraError if none."""
    from mambo_sim import INVALID_MUJOCO_GL_VAR

    bad = os.environ.get(INVALID_MUJOCO_GL_VAR)
    if bad is not None:  # set aside when mambo_sim was imported (mambo_sim/__init__.py)
        raise CameraError(
            f"MUJOCO_GL={bad!r} is not an OpenGL backend: expected egl or "
            "osmesa (or unset: EGL, then OSMesa) for offscreen rendering"
        )
    if backend == "auto":
        env = os.environ.get("MUJOCO_GL", "").strip().lower()
        order = [env] if env in BACKENDS else []
        order += [b for b in BACKENDS if b not in order]
    else:
        order = [backend]
    errors = []
    for name in order:
        platform_before = os.environ.get("PYOPENGL_PLATFORM")
        try:
            module = importlib.import_module(f"mujoco.{name}")
            ctx = module.GLContext(width, height)
            ctx.make_current()
            return name, ctx
        except Exception as exc:  # every failure is reported below
            errors.append(f"{name}: {type(exc).__name__}: {exc}")
            # mujoco.egl / mujoco.osmesa set PYOPENGL_PLATFORM; undo it for the next one,
            # which only helps while PyOpenGL has not chosen its platform yet.
            if platform_before is None and "OpenGL.platform" not in sys.modules:
                os.environ.pop("PYOPENGL_PLATFORM", None)
    raise CameraError(
        "no offscreen OpenGL context (" + "; ".join(errors) + "). Install libegl1 and "
        "libgl1-mesa-dri (EGL) or libosmesa6 (OSMesa), or set MUJOCO_GL=osmesa before "
        "starting Python"
    )


def free_gl(gl, ctx) -> None:
    """Free a MuJoCo render context ``ctx`` and then the GL context ``gl`` it was made in
    (either may be None): the render context's buffers belong to its GL context, which must
    be current when they are freed."""
    if ctx is not None:
        gl.make_current()
        ctx.free()
    if gl is not None:
        gl.free()


class OffscreenCamera:
    """Renders one model camera into (H, W, 3) uint8 images; ``close`` frees the context."""

    def __init__(
        self, model: mujoco.MjModel, name: str, width: int, height: int, backend: str = "auto"
    ) -> None:
        cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
        if cid < 0:
            raise CameraError(f"the model has no camera named {name!r}")
        self.model = model
        self.camera_id = cid
        self.width, self.height = width, height
        vis = model.vis
        vis.quality.offsamples = 0  # no multisampling (rendering only; physics unaffected)
        vis.global_.offwidth = max(vis.global_.offwidth, width)
        vis.global_.offheight = max(vis.global_.offheight, height)
        self.backend, self._gl = open_gl_context(width, height, backend)
        self._ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx)
        self._scene = mujoco.MjvScene(model, maxgeom=max(100, 2 * model.ngeom))
        self._option = mujoco.MjvOption()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = cid
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._data = mujoco.MjData(model)
        self._buf = np.empty((height, width, 3), dtype=np.uint8)
        fovy = math.radians(float(model.cam_fovy[cid]))
        self.focal_px = 0.5 * height / math.tan(0.5 * fovy)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.cam_quat[cid])
        self.axes_in_body = rot.reshape(3, 3)  # columns: camera x, y, z in the body frame

    def render(self, qpos) -> np.ndarray:
        """The image at one configuration (a new array)."""
        return np.flipud(self.render_raw(qpos)).copy()  # OpenGL rows run bottom-up

    def render_raw(self, qpos) -> np.ndarray:
        """The image at one configuration in OpenGL row order (bottom row first), in a buffer
        that the next call overwrites: for callers that flip and convert it themselves."""
        m, d = self.model, self._data
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)
        self._gl.make_current()
        mujoco.mjv_updateScene(
            m, d, self._option, None, self._cam, mujoco.mjtCatBit.mjCAT_ALL, self._scene
        )
        flags = self._scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        mujoco.mjr_render(self._rect, self._scene, self._ctx)
        mujoco.mjr_readPixels(self._buf, None, self._rect, self._ctx)
        return self._buf

    def close(self) -> None:
        free_gl(self._gl, self._ctx)
        self._gl = self._ctx = None

    def __enter__(self) -> OffscreenCamera:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def grey(images: np.ndarray) -> np.ndarray:
    """(..., H, W, 3) uint8 -> (..., H, W) float grey levels (ITU-R BT.601 weights)."""
    return images @ np.array([0.299, 0.587, 0.114])


def _spectrum(g: np.ndarray, win: np.ndarray) -> np.ndarray:
    return np.fft.rfft2((g - g.mean()) * win)


def _shift_from_spectra(fa: np.ndarray, fb: np.ndarray, shape) -> tuple[float, float, float]:
    h, w = shape
    cross = fb * np.conj(fa)
    cross /= np.abs(cross) + 1e-12
    r = np.fft.irfft2(cross, s=shape)
    iy, ix = np.unravel_index(int(np.argmax(r)), r.shape)
    peak = float(r[iy, ix])

    def refine(c_m: float, c_0: float, c_p: float) -> float:
        den = c_m - 2.0 * c_0 + c_p
        return 0.5 * (c_m - c_p) / den if den < 0.0 else 0.0

    dy = iy + refine(r[(iy - 1) % h, ix], r[iy, ix], r[(iy + 1) % h, ix])
    dx = ix + refine(r[iy, (ix - 1) % w], r[iy, ix], r[iy, (ix + 1) % w])
    if dy > h / 2:
        dy -= h
    if dx > w / 2:
        dx -= w
    return float(dx), float(dy), peak


def phase_correlation(a: np.ndarray, b: np.ndarray) -> tuple[float, float, float]:
    """(dx, dy, peak): the shift that carries grey image ``a`` onto ``b`` (b(x) = a(x - d)).

    Hann-windowed normalised cross-power spectrum, integer peak refined by a parabola on
    each axis; ``peak`` is the correlation maximum (1 for a pure circular shift, small when
    the two images share little).
    """
    win = np.outer(np.hanning(a.shape[0]), np.hanning(a.shape[1]))
    return _shift_from_spectra(_spectrum(a, win), _spectrum(b, win), a.shape)


def image_motion(images: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(image_diff (k,), flow_px (k, 2), flow_peak (k,)) between consecutive frames."""
    k = len(images)
    diff = np.full(k, np.nan)
    flow = np.full((k, 2), np.nan)
    peak = np.full(k, np.nan)
    if k == 0:
        return diff, flow, peak
    shape = images.shape[1:3]
    win = np.outer(np.hanning(shape[0]), np.hanning(shape[1]))
    prev = grey(images[0])
    f_prev = _spectrum(prev, win)
    for i in range(1, k):
        g = grey(images[i])
        f = _spectrum(g, win)
        diff[i] = float(np.mean(np.abs(g - prev)))
        dx, dy, pk = _shift_from_spectra(f_prev, f, shape)
        flow[i] = dx, dy
        peak[i] = pk
        prev, f_prev = g, f
    return diff, flow, peak


def record_camera(
    plant, cfg, t: np.ndarray, qpos: np.ndarray, qvel_ang_flu: np.ndarray, dt: float
) -> CameraFrames:
    """Render the frames of a finished run (Trace rows ``t``, ``qpos``, body rates FLU)."""
    n = len(t)
    steps = steps_at_rate(cfg.rate_hz, n, dt)
    with OffscreenCamera(plant.model, cfg.name, cfg.width_px, cfg.height_px, cfg.backend) as cam:
        images = np.empty((len(steps), cfg.height_px, cfg.width_px, 3), dtype=np.uint8)
        for j, i in enumerate(steps):
            images[j] = cam.render(qpos[i])
        axes = cam.axes_in_body
        focal, backend = cam.focal_px, cam.backend
    rate = qvel_ang_flu[steps] @ axes if len(steps) else np.zeros((0, 3))
    diff, flow, peak = image_motion(images)
    return CameraFrames(
        name=cfg.name,
        t=t[steps].copy(),
        step=steps,
        images=images,
        rate_radps=rate,
        image_diff=diff,
        flow_px=flow,
        flow_peak=peak,
        focal_px=focal,
        backend=backend,
    )
