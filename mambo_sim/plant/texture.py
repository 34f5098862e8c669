"""The floor the down camera tracks: a seeded, non-repeating, feature-rich grey texture made
in memory (no image file), and the MjSpec edit that lays it on the floor.

Why not the scene's checker: a checker repeating every 0.4 m gives ORB almost nothing to
match unambiguously (reference/findings.md item 11), so tracking would fail for reasons that
have nothing to do with the controller.  The texture here is multi-scale value noise (octaves
from ``coarsest_m`` down to two pixels, each a bicubic upsampling of seeded uniform noise,
amplitude falling with scale) plus a few hundred seeded marks (discs, bars) so that corners
exist at every scale the camera sees between 0.3 and 2 m altitude.  One texture image covers
``texture_size_m`` and repeats beyond it (MuJoCo texture repetition); the floor geom itself is
``floor_size_m`` wide and nothing lies outside it, so a flight that leaves it sees the sky
haze and loses tracking (``outside_floor``).
"""

from __future__ import annotations

import functools
import math

import cv2
import mujoco
import numpy as np

from mambo_sim.errors import ModelError

FLOOR_GEOM = "floor"
FLOOR_MATERIAL = "groundplane"
TEXTURE_NAME = "vision_floor"
TEXTURE_STREAM = 0x7E_47_0E  # SeedSequence spawn key: the floor's draws, apart from any other


@functools.lru_cache(maxsize=2)
def floor_texture(seed: int, size_px: int, texture_size_m: float) -> np.ndarray:
    """(size_px, size_px) uint8 grey texture, the same for the same arguments (cached: a
    sweep builds one plant per variant, and drawing a 2048 px texture costs more than
    compiling the plant)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, TEXTURE_STREAM]))
    px_per_m = size_px / texture_size_m
    img = np.zeros((size_px, size_px), dtype=np.float32)
    cells = 4  # coarsest octave: 4 cells across the whole texture
    while size_px / cells >= 2.0:
        grid = rng.random((cells + 1, cells + 1), dtype=np.float32) - 0.5
        # Upsample so that grid points sit size_px / cells pixels apart.
        big = cv2.resize(
            grid,
            (size_px + size_px // cells, size_px + size_px // cells),
            interpolation=cv2.INTER_CUBIC,
        )
        img += big[:size_px, :size_px]
        cells *= 2
        # equal amplitude per octave: fine detail stays as strong as the coarse shading,
        # since ORB needs corners at the pixel scale of every altitude
    img -= img.min()
    img *= 200.0 / max(float(img.max()), 1e-6)
    img += 25.0
    # Marks: discs and bars from 2 cm to 15 cm, dark or light.
    n_marks = int(60 * texture_size_m * texture_size_m)
    xs = rng.random(n_marks) * size_px
    ys = rng.random(n_marks) * size_px
    sizes = np.exp(rng.uniform(math.log(0.02), math.log(0.15), n_marks)) * px_per_m
    levels = np.where(rng.random(n_marks) < 0.5, 15.0, 240.0)
    kinds = rng.random(n_marks) < 0.5
    angles = rng.random(n_marks) * math.pi
    for x, y, s, lv, disc, a in zip(xs, ys, sizes, levels, kinds, angles, strict=True):
        if disc:
            cv2.circle(img, (int(x), int(y)), max(int(s / 2), 1), float(lv), -1)
        else:
            dx, dy = 0.5 * s * math.cos(a), 0.5 * s * math.sin(a)
            cv2.line(
                img,
                (int(x - dx), int(y - dy)),
                (int(x + dx), int(y + dy)),
                float(lv),
                max(int(s / 6), 1),
            )
    out = np.clip(img, 0, 255).astype(np.uint8)
    out.setflags(write=False)
    return out


def edit_spec(spec: mujoco.MjSpec, cfg) -> None:
    """The scene edits of a ``VisionConfig``: its floor, and the camera's field of view."""
    apply_floor(spec, cfg)
    if cfg.fovy_deg is not None:
        cam = spec.camera(cfg.camera)
        if cam is None:
            raise ModelError(f"the model has no camera named {cfg.camera!r} (vision.camera)")
        cam.fovy = cfg.fovy_deg


def apply_floor(spec: mujoco.MjSpec, cfg) -> None:
    """Lay the floor of ``cfg`` (a ``VisionConfig``) on the spec's floor geom.

    ``texture``: the generated texture, repeating every ``texture_size_m``; ``checker``: the
    scene's own checker (kept for comparison); ``plain``: one flat grey, nothing to track.
    The floor plane is ``floor_size_m`` wide in x and y (rendering only: a MuJoCo plane
    collides everywhere).
    """
    geom = spec.geom(FLOOR_GEOM)
    mat = spec.material(FLOOR_MATERIAL)
    if geom is None or mat is None:
        raise ModelError(f"the scene has no geom {FLOOR_GEOM!r} with material {FLOOR_MATERIAL!r}")
    half = 0.5 * cfg.floor_size_m
    geom.size = [half, half, float(geom.size[2])]
    if cfg.floor == "checker":
        return
    mat.reflectance = 0.0
    if cfg.floor == "plain":
        mat.textures = [""] * len(mat.textures)
        mat.rgba = [0.5, 0.5, 0.5, 1.0]
        return
    grey = floor_texture(cfg.floor_seed, cfg.texture_px, cfg.texture_size_m)
    tex = spec.add_texture(
        name=TEXTURE_NAME,
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        width=cfg.texture_px,
        height=cfg.texture_px,
        nchannel=3,
    )
    tex.data = np.repeat(grey[:, :, None], 3, axis=2).tobytes()
    textures = ["" for _ in mat.textures]
    textures[int(mujoco.mjtTextureRole.mjTEXROLE_RGB)] = TEXTURE_NAME
    mat.textures = textures
    mat.texuniform = True
    mat.texrepeat = [1.0 / cfg.texture_size_m, 1.0 / cfg.texture_size_m]
    mat.rgba = [1.0, 1.0, 1.0, 1.0]
