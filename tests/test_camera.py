"""The down camera: offscreen frames, image motion against closed forms, reproducibility.

Skipped where no offscreen OpenGL exists (libegl1 + libgl1-mesa-dri, or libosmesa6).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from mambo_sim.plant import camera as cammod
from mambo_sim.plant.build import build_plant
from mambo_sim.run.simulate import simulate
from tests.helpers import small_scenario

ROOT = Path(__file__).resolve().parent.parent
CAMERA_BELOW_COM_M = 0.012  # models/mambo.xml camera "down"
FOVY_DEG = 60.0


def scenario(extra: str = "", duration: float = 2.0):
    return small_scenario(extra, duration=duration)


@pytest.fixture(scope="module")
def cam():
    plant = build_plant(scenario(), textures=True)
    try:
        c = cammod.OffscreenCamera(plant.model, "down", 160, 120)
    except cammod.CameraError as exc:
        pytest.skip(f"no offscreen OpenGL: {exc}")
    yield c
    c.close()


def test_phase_correlation_finds_a_known_shift() -> None:
    rng = np.random.default_rng(1)
    a = rng.random((120, 160)) * 255
    for dx, dy in [(3, 0), (0, -5), (-7, 4), (12, 9)]:
        b = np.roll(a, (dy, dx), axis=(0, 1))  # content moves by (dx, dy)
        fx, fy, peak = cammod.phase_correlation(a, b)
        assert (fx, fy) == pytest.approx((dx, dy), abs=0.02)
        assert peak > 0.5
    fx, fy, peak = cammod.phase_correlation(a, rng.random((120, 160)) * 255)
    assert peak < 0.1  # unrelated images: no correlation peak


def test_focal_length_from_fovy(cam) -> None:
    assert cam.focal_px == pytest.approx(60.0 / math.tan(math.radians(FOVY_DEG / 2)), rel=1e-12)


@pytest.mark.render
@pytest.mark.parametrize(("move", "expected"), [((1, 0), (0.0, 3.0)), ((0, 1), (3.0, 0.0))])
def test_translation_flow_matches_pinhole_geometry(cam, move, expected) -> None:
    """Moving d at height h shifts the floor by f d / h pixels: forward (+x) moves the image
    content down (+y, image up = body forward), left (+y) moves it right."""
    h = 0.8
    d = 3.0 * (h - CAMERA_BELOW_COM_M) / cam.focal_px  # a 3 px shift
    a = cammod.grey(cam.render([0, 0, h, 1, 0, 0, 0]))
    b = cammod.grey(cam.render([move[0] * d, move[1] * d, h, 1, 0, 0, 0]))
    fx, fy, peak = cammod.phase_correlation(a, b)
    assert (fx, fy) == pytest.approx(expected, abs=0.15)
    assert peak > 0.3


@pytest.mark.render
def test_image_is_rgb_uint8_of_the_configured_size(cam) -> None:
    img = cam.render([0, 0, 0.8, 1, 0, 0, 0])
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    assert img.std() > 5.0  # the checker floor is visible


@pytest.fixture(scope="module")
def runs(cam):  # the camera fixture skips these where there is no OpenGL
    extra = textwrap.dedent(
        """\
        sensors: {position_noise_m: 0.003, rate_noise_degps: 0.5, pose_rate_hz: 30}
        camera: {rate_hz: 10}
        """
    )
    return (
        simulate(scenario(extra)),
        simulate(scenario(extra)),
        simulate(scenario(extra + "seed: 9\n")),
    )


@pytest.mark.slow
@pytest.mark.render
def test_camera_frames_are_in_the_result(runs) -> None:
    res = runs[0]
    c = res.camera
    assert c is not None and c.name == "down"
    assert c.images.shape == (20, 120, 160, 3) and c.images.dtype == np.uint8
    np.testing.assert_allclose(c.t, np.arange(20) * 0.1, atol=1e-12)
    np.testing.assert_array_equal(c.step, np.arange(20) * 100)
    assert c.backend in cammod.BACKENDS
    assert np.isnan(c.image_diff[0]) and np.isnan(c.flow_px[0]).all()


@pytest.mark.slow
@pytest.mark.render
def test_camera_image_changes_when_the_vehicle_moves(runs) -> None:
    c = runs[0].camera
    moving = np.hypot(runs[0].trace.state.vx, runs[0].trace.state.vy)[c.step]
    assert moving[5] > 0.05  # the vehicle flies toward the waypoint
    assert c.image_diff[5] > 1.0
    assert not np.array_equal(c.images[0], c.images[5])


@pytest.mark.slow
@pytest.mark.render
def test_camera_is_identical_for_identical_seeds(runs) -> None:
    a, b, other = runs
    np.testing.assert_array_equal(a.camera.images, b.camera.images)
    np.testing.assert_array_equal(a.camera.flow_px, b.camera.flow_px)
    assert not np.array_equal(a.trace.qpos, other.trace.qpos)  # another seed, another flight


@pytest.mark.slow
@pytest.mark.render
def test_camera_rate_is_the_body_rate_in_camera_axes(runs) -> None:
    res = runs[0]
    c, s = res.camera, res.trace.state
    # camera x = body right (+y FRD), y = body forward (+x), z = body up (-z FRD)
    expected = np.column_stack([s.q, s.p, -s.r])[c.step]
    np.testing.assert_allclose(c.rate_radps, expected, atol=1e-12)


@pytest.mark.slow
@pytest.mark.render
def test_camera_does_not_change_the_flight(runs) -> None:
    extra = "sensors: {position_noise_m: 0.003, rate_noise_degps: 0.5, pose_rate_hz: 30}\n"
    plain = simulate(scenario(extra))
    assert plain.camera is None
    np.testing.assert_array_equal(plain.trace.qpos, runs[0].trace.qpos)


@pytest.mark.slow
@pytest.mark.subprocess
def test_osmesa_backend_in_a_fresh_process() -> None:
    code = textwrap.dedent(
        """\
        from mambo_sim.plant.camera import OffscreenCamera
        from mambo_sim.plant.build import build_plant
        from mambo_sim.scenario.spec import parse_scenario
        p = build_plant(parse_scenario("name: t\\nduration_s: 1\\n"), textures=True)
        with OffscreenCamera(p.model, "down", 160, 120, backend="osmesa") as c:
            print(c.backend, c.render([0, 0, 0.8, 1, 0, 0, 0]).mean())
        """
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("MUJOCO_GL", None)
    env.pop("PYOPENGL_PLATFORM", None)  # mujoco.egl sets it in this process when imported
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        check=False,
    )
    if out.returncode != 0 and "no offscreen OpenGL" in out.stderr:
        pytest.skip("OSMesa is not installed (libosmesa6)")
    assert out.returncode == 0, out.stderr
    backend, mean = out.stdout.split()
    assert backend == "osmesa" and float(mean) > 10.0
