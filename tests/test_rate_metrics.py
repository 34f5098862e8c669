"""The rate metrics of every design: peak reference rate, peak body rate and the image motion
a camera frame saw, each against an independent computation from the trace."""

from __future__ import annotations

import itertools
import math

import mujoco
import numpy as np
import pytest

from mambo_sim.plant import camera as cammod
from mambo_sim.plant.build import build_plant
from mambo_sim.run.simulate import simulate
from tests.helpers import small_scenario


@pytest.mark.parametrize("controller", ["bounded_ude", "ude", "rate_bounded_ude", "pid"])
def test_reference_and_body_rates_from_the_trace(controller) -> None:
    """200 Hz control on a 1 kHz trace: the references are held for 5 rows, so the rate is
    the change between control steps (rows 0, 5, 10, ...) over 5 ms; the body rate's norm
    from the Euler angles and their rates (ZYX kinematics), not from the recorded p, q, r."""
    from mambo_sim.scenario.spec import parse_scenario
    from tests.helpers import small_scenario_text

    sc = parse_scenario(
        small_scenario_text(),
        overrides=[f"controller.type={controller}", "controller.bounds.rate_dps=90"],
    )
    r = simulate(sc)
    c, s = r.trace.command, r.trace.state
    assert sc.control_decimation == 5
    for ref in (c.phi_r, c.theta_r):
        held = np.diff(ref)[np.arange(len(ref) - 1) % 5 != 4]
        assert np.all(held == 0.0)  # changes only from one control step to the next
    ctrl_rows = np.arange(0, len(c.theta_r), 5)
    want = (
        max(
            np.max(np.abs(np.diff(c.phi_r[ctrl_rows]))),
            np.max(np.abs(np.diff(c.theta_r[ctrl_rows]))),
        )
        / 0.005
        * 180.0
        / math.pi
    )
    assert r.summary.max_ref_rate_dps == pytest.approx(want, rel=1e-12)
    if controller == "rate_bounded_ude":
        assert r.summary.max_ref_rate_dps <= 90.0 * (1 + 1e-9)
    if controller == "bounded_ude":
        assert r.summary.max_ref_rate_dps > 120.0  # above the 90 deg/s the rate bound holds
    phi, th = s.phi, s.theta
    p = s.phi_dot - s.psi_dot * np.sin(th)
    q = s.theta_dot * np.cos(phi) + s.psi_dot * np.sin(phi) * np.cos(th)
    rr = -s.theta_dot * np.sin(phi) + s.psi_dot * np.cos(phi) * np.cos(th)
    want_body = float(np.max(np.sqrt(p * p + q * q + rr * rr))) * 180.0 / math.pi
    assert r.summary.max_body_rate_dps == pytest.approx(want_body, rel=1e-9)
    assert r.summary.to_json()["max_ref_rate_dps"] == r.summary.max_ref_rate_dps


def test_no_references_no_reference_rate() -> None:
    from mambo_sim.run.metrics import max_reference_rate_dps

    assert max_reference_rate_dps(None, None, 0.001) is None
    nan = np.full(4, np.nan)
    assert max_reference_rate_dps(nan, nan, 0.001) is None
    assert max_reference_rate_dps(np.array([0.0, 0.001, 0.001]), None, 0.001) == pytest.approx(
        math.degrees(1.0)
    )


@pytest.mark.slow
@pytest.mark.render
def test_image_motion_is_the_corner_path_from_mujocos_camera_poses() -> None:
    """Each frame's image motion against the floor points under the image corners, seen
    from MuJoCo's own camera poses (cam_xpos, cam_xmat: not the project's pose math), row
    to row over the exposure; a step flight, where the frames see a few px."""
    sc = small_scenario("vision: {noise_std: 2.0}\n", duration=0.6)
    try:
        r = simulate(sc)
    except cammod.CameraError as exc:
        pytest.skip(f"no offscreen OpenGL: {exc}")
    v = r.vision
    plant = build_plant(sc)
    m, d = plant.model, plant.data
    cid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, sc.vision.camera)
    f = v.focal_px
    w1, h1 = sc.vision.width_px - 1.0, sc.vision.height_px - 1.0
    cx, cy = w1 / 2, h1 / 2
    corners = [(0.0, 0.0), (w1, 0.0), (w1, h1), (0.0, h1)]  # pixel (u right, v down)

    def cam(q):
        d.qpos[:7] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)
        return d.cam_xpos[cid].copy(), d.cam_xmat[cid].reshape(3, 3).copy()

    def ray(u, v_):  # MuJoCo camera: x right, y up, looking along -z
        return np.array([(u - cx) / f, -(v_ - cy) / f, -1.0])

    def pixel(P, pos, R):
        c = R.T @ (P - pos)
        return np.array([cx + f * c[0] / -c[2], cy - f * c[1] / -c[2]])

    e = round(sc.vision.exposure_s / sc.physics.timestep_s)
    want = []
    for step in v.step.tolist():
        rows = r.trace.qpos[max(step - e + 1, 0) : step + 1]
        poses = [cam(q) for q in rows]
        paths = []
        for u, v_ in corners:
            p0, R0 = poses[0]
            dw = R0 @ ray(u, v_)
            P = p0 + dw * (-p0[2] / dw[2])  # the floor point under this corner
            px = [pixel(P, pos, R) for pos, R in poses]
            paths.append(sum(np.linalg.norm(b - a) for a, b in itertools.pairwise(px)))
        want.append(max(paths))
    # the corner's floor point is followed (not the fixed corner pixel): the same to first
    # order in the motion, which is a few px here
    np.testing.assert_allclose(v.motion_px, want, rtol=2e-2, atol=1e-3)
    assert r.summary.max_image_motion_px == float(np.max(v.motion_px)) > 0.5
    assert simulate(small_scenario(duration=0.3)).summary.max_image_motion_px is None
