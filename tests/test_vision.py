"""The visual front end, the floor, the blurred camera and flights on the visual estimate.

Truth comes from outside the code under test: homographies chosen by the test and applied
with cv2.warpPerspective, and the pinhole-over-a-plane formula evaluated from MuJoCo poses.
Skipped where no offscreen OpenGL exists (tests that render).
"""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET

import cv2
import numpy as np
import pytest

from mambo_sim.errors import ScenarioError
from mambo_sim.plant import camera as cammod
from mambo_sim.plant.build import build_plant
from mambo_sim.plant.texture import floor_texture
from mambo_sim.run.simulate import simulate
from mambo_sim.scenario.spec import VisionConfig, parse_scenario
from mambo_sim.vision.frontend import FrontEnd
from mambo_sim.vision.odometry import CameraGeometry
from tests.helpers import small_scenario

CFG = VisionConfig()
W, H = CFG.width_px, CFG.height_px


def patch(x0: int, y0: int, size=(W, H)) -> np.ndarray:
    """A W x H window of the default floor texture (no rendering)."""
    tex = floor_texture(0, 2048, 8.0)
    return np.ascontiguousarray(tex[y0 : y0 + size[1], x0 : x0 + size[0]])


def corner_error(Ha: np.ndarray, Hb: np.ndarray) -> float:
    c = np.array([[0, 0, 1], [W - 1, 0, 1], [W - 1, H - 1, 1], [0, H - 1, 1]], float)
    a, b = c @ Ha.T, c @ Hb.T
    return float(np.max(np.linalg.norm(a[:, :2] / a[:, 2:] - b[:, :2] / b[:, 2:], axis=1)))


# --- floor texture --------------------------------------------------------------------------


def test_texture_is_seeded_and_does_not_repeat() -> None:
    a, b, c = floor_texture(0, 512, 8.0), floor_texture(0, 512, 8.0), floor_texture(1, 512, 8.0)
    np.testing.assert_array_equal(a, b)
    assert np.mean(a != c) > 0.9
    # no window looks like another: normalised correlation of two distant windows is small
    w1, w2 = a[:96, :96].astype(float), a[300:396, 200:296].astype(float)
    w1, w2 = (w1 - w1.mean()) / w1.std(), (w2 - w2.mean()) / w2.std()
    assert abs(float(np.mean(w1 * w2))) < 0.3


# --- front end on synthetic images (no rendering) --------------------------------------------


@pytest.mark.slow
def test_front_end_recovers_a_known_homography() -> None:
    base = patch(0, 0, (400, 300))
    # a rotation of 4 deg, a 1.03 scale, a shift and a small perspective term
    c, s = 1.03 * math.cos(math.radians(4)), 1.03 * math.sin(math.radians(4))
    H_true = np.array([[c, -s, 6.0], [s, c, -4.0], [2e-5, -1e-5, 1.0]])
    # frame 1 is the centre of the base; frame 2 = warp of the base, same window
    T = np.array([[1, 0, -120.0], [0, 1, -90.0], [0, 0, 1]])  # base -> window pixels
    f1 = np.ascontiguousarray(base[90 : 90 + H, 120 : 120 + W])
    warped = cv2.warpPerspective(base, H_true, (400, 300), flags=cv2.INTER_LINEAR)
    f2 = np.ascontiguousarray(warped[90 : 90 + H, 120 : 120 + W])
    fe = FrontEnd(CFG)
    first = fe.track(f1)
    assert first.reinit and not first.lost
    tr = fe.track(f2)
    assert not tr.lost and tr.via == 1
    assert tr.inliers >= 100
    H_win = T @ H_true @ np.linalg.inv(T)  # the same map in window pixels
    assert corner_error(tr.H, H_win) < 1.5  # ORB keypoints are not sub-pixel: ~0.7 px each
    assert tr.reproj_px < 1.0


def test_tracking_is_lost_without_overlap_and_reinitialises() -> None:
    fe = FrontEnd(CFG)
    fe.track(patch(0, 0))
    lost = fe.track(patch(1000, 1200))  # another place on the floor: nothing in common
    assert lost.lost and lost.inliers == 0 and lost.H is None
    again = fe.track(patch(1000, 1200))  # the next frame becomes the keyframe
    assert again.reinit and again.lost
    back = fe.track(patch(1002, 1201))
    assert not back.lost and back.H[0, 2] == pytest.approx(-2.0, abs=0.3)


def test_untextured_image_is_lost() -> None:
    fe = FrontEnd(CFG)
    flat = np.full((H, W), 128, dtype=np.uint8)
    assert fe.track(flat).lost and fe.track(flat).lost


# --- camera geometry -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def plant():
    return build_plant(small_scenario("vision: {}\n"))


def test_translation_inverts_the_plane_homography(plant) -> None:
    """t = d (Hn - R) n gives back the second camera's position from H (an identity)."""
    cid = 0
    geom = CameraGeometry(plant.model, cid, W, H, 103.92)
    q1 = [0.1, -0.2, 0.8, *cv2_quat(3, -2, 10)]
    q2 = [0.25, -0.1, 0.75, *cv2_quat(-5, 6, 14)]
    p1, p2 = geom.pose(q1), geom.pose(q2)
    Hm = geom.homography(p1, p2)
    np.testing.assert_allclose(geom.translation(Hm, p1, p2[0]), p2[1], atol=1e-9)


def cv2_quat(roll_deg: float, pitch_deg: float, yaw_deg: float) -> list:
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_euler("ZYX", [yaw_deg, pitch_deg, roll_deg], degrees=True).as_quat()
    return [w, x, y, z]


# --- rendered camera (OpenGL) ----------------------------------------------------------------


@pytest.fixture(scope="module")
def cams():
    out = {}
    try:
        for floor in ("texture", "plain", "checker"):
            p = build_plant(small_scenario(f"vision: {{floor: {floor}}}\n"))
            out[floor] = (p, cammod.OffscreenCamera(p.model, "down", W, H))
    except cammod.CameraError as exc:
        pytest.skip(f"no offscreen OpenGL: {exc}")
    yield out
    for _, c in out.values():
        c.close()


def grey(cam, qpos) -> np.ndarray:
    return cv2.cvtColor(cam.render(qpos), cv2.COLOR_RGB2GRAY)


@pytest.mark.slow
@pytest.mark.render
def test_tracking_is_kept_at_hover_and_measures_the_motion(cams) -> None:
    """At hover on the textured floor every frame tracks, and H matches the true one."""
    p, cam = cams["texture"]
    geom = CameraGeometry(p.model, cam.camera_id, W, H, cam.focal_px)
    fe = FrontEnd(CFG)
    q0 = [0.0, 0.0, 0.8, 1.0, 0.0, 0.0, 0.0]
    fe.track(grey(cam, q0))
    for k in range(1, 6):  # drifting 4 mm a frame and tilting a little
        q = [0.004 * k, -0.002 * k, 0.8, *cv2_quat(0.5 * k, -0.3 * k, 0.2 * k)]
        tr = fe.track(grey(cam, q))
        assert not tr.lost and tr.inliers >= 150
        H_true = geom.homography(geom.pose(q0), geom.pose(q))
        assert corner_error(tr.H, H_true) < 1.5
        pos = geom.translation(tr.H, geom.pose(q0), geom.pose(q)[0])
        np.testing.assert_allclose(pos[:2], geom.pose(q)[1][:2], atol=2e-3)


@pytest.mark.slow
@pytest.mark.render
def test_untextured_floor_loses_tracking(cams) -> None:
    _, cam = cams["plain"]
    fe = FrontEnd(CFG)
    q = [0.0, 0.0, 0.8, 1.0, 0.0, 0.0, 0.0]
    assert all(fe.track(grey(cam, q)).lost for _ in range(3))


@pytest.mark.slow
@pytest.mark.render
def test_textured_floor_beats_the_checker(cams) -> None:
    n = {}
    for floor in ("texture", "checker"):
        _, cam = cams[floor]
        fe = FrontEnd(CFG)
        fe.track(grey(cam, [0, 0, 0.8, 1, 0, 0, 0]))
        n[floor] = fe.track(grey(cam, [0.05, 0.02, 0.8, 1, 0, 0, 0])).inliers
    assert n["texture"] > 4 * max(n["checker"], 1)


# --- flights -----------------------------------------------------------------------------------


def vision_run(extra: str = "", duration: float = 1.0, vision: str = "{noise_std: 2.0}"):
    sc = small_scenario(f"vision: {vision}\n" + extra, duration=duration)
    try:
        return simulate(sc)
    except cammod.CameraError as exc:
        pytest.skip(f"no offscreen OpenGL: {exc}")


@pytest.mark.slow
@pytest.mark.render
def test_vision_flight_is_deterministic_for_a_seed() -> None:
    a, b, c = vision_run(), vision_run(), vision_run("seed: 5\n")
    np.testing.assert_array_equal(a.vision.images, b.vision.images)
    np.testing.assert_array_equal(a.vision.inliers, b.vision.inliers)
    np.testing.assert_array_equal(a.vision.vo_xy_m, b.vision.vo_xy_m)
    assert a.summary.min_tracking_inliers == b.summary.min_tracking_inliers
    assert not np.array_equal(a.vision.images, c.vision.images)  # other noise
    # frames at the first physics step at or after k / 30 s
    assert a.vision.step.tolist() == [math.ceil(k * 1000 / 30 - 1e-9) for k in range(30)]
    assert a.summary.tracking_frames == 30 and a.summary.tracking_lost_frames == 0


@pytest.mark.slow
@pytest.mark.render
def test_vision_with_true_position_does_not_change_the_flight() -> None:
    plain = simulate(small_scenario(duration=1.0))
    seen = vision_run()
    np.testing.assert_array_equal(plain.trace.qpos, seen.trace.qpos)
    assert seen.summary.loop == "python" and seen.summary.loop_reason == "vision"


@pytest.mark.slow
@pytest.mark.render
def test_blur_sub_frames_follow_the_image_motion() -> None:
    """K = ceil(f |w| T) for a pure rotation (module docstring of vision.render)."""
    from mambo_sim.vision.render import BlurCamera

    p = build_plant(small_scenario("vision: {}\n"))
    try:
        cam = BlurCamera(p.model, CFG, dt=0.001, seed=0)
    except cammod.CameraError as exc:
        pytest.skip(f"no offscreen OpenGL: {exc}")
    try:
        for _ in range(20):
            cam.push([0.0, 0.0, 0.8, 1.0, 0.0, 0.0, 0.0])
        f = cam.focal_px
        w = 1.0  # rad/s about body x: f * 1 * 0.02 s = 2.08 px -> 3 sub-frames
        assert cam.subframes((w, 0.0, 0.0), 0.0, 0.8) == math.ceil(f * w * 0.02)
        assert cam.subframes((0.0, 0.0, 0.0), 0.0, 0.8) == 1
        assert cam.subframes((50.0, 0.0, 0.0), 0.0, 0.8) == 20  # one per physics row at most
    finally:
        cam.close()


@pytest.mark.slow
@pytest.mark.render
def test_visual_position_flight_reaches_the_first_waypoint() -> None:
    """The bounded design flown on visual odometry reaches the paper's first waypoint."""
    text = textwrap.dedent(
        """\
        name: vo_first_waypoint
        duration_s: 4
        frame: paper
        control_rate_hz: 200
        initial: {position_m: [0, 0, -0.8]}
        reference: {waypoints: [{t_s: 1, position_m: [-0.1, -0.1, -0.8]}]}
        sensors: {position: visual}
        vision: {}
        """
    )
    try:
        r = simulate(parse_scenario(text))
    except cammod.CameraError as exc:
        pytest.skip(f"no offscreen OpenGL: {exc}")
    s = r.summary
    assert not s.crashed and s.tracking_lost_frames == 0
    assert s.waypoint_reach_times_s[0] is not None  # within 5 cm (true position)
    assert s.waypoint_errors_m[0] < 0.03
    # the controller flew on the estimate, not the truth
    err = np.hypot(r.trace.measured.x - r.trace.state.x, r.trace.measured.y - r.trace.state.y)
    assert 0.0 < err.max() < 0.05


def test_visual_position_needs_vision() -> None:
    with pytest.raises(ScenarioError, match=r"sensors\.position"):
        small_scenario("sensors: {position: visual}\n")


@pytest.mark.slow
@pytest.mark.render
@pytest.mark.subprocess
def test_check_fails_when_tracking_is_lost(tmp_path) -> None:
    """An untextured floor loses every frame: the tracking_lost_frames expectation fails."""
    text = textwrap.dedent(
        """\
        name: blind
        duration_s: 0.5
        frame: paper
        initial: {position_m: [0, 0, -0.8]}
        vision: {floor: plain}
        expect:
          bounded_ude:
            tracking_lost_frames: {at_most: 0}
        """
    )
    path = tmp_path / "blind.yaml"
    path.write_text(text)
    out = subprocess.run(
        [sys.executable, "-m", "mambo_sim.cli", "check", str(path), "--junit", "j.xml"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    if "no offscreen OpenGL" in out.stdout + out.stderr:
        pytest.skip("no offscreen OpenGL")
    assert out.returncode == 1, out.stdout + out.stderr
    assert "tracking_lost_frames at_most 0" in out.stdout
    suite = ET.parse(tmp_path / "j.xml").getroot()
    assert suite.get("failures") == "1"
    text_ok = text.replace("floor: plain", "floor: texture")
    path.write_text(text_ok)
    ok = subprocess.run(
        [sys.executable, "-m", "mambo_sim.cli", "check", str(path)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert ok.returncode == 0, ok.stdout + ok.stderr


@pytest.mark.slow
@pytest.mark.render
def test_recording_has_the_slam_tab_and_series(tmp_path) -> None:
    import rerun as rr

    from mambo_sim import recording
    from mambo_sim.recording.blueprint import blueprint

    r = vision_run()
    path = tmp_path / "v.rrd"
    previous = rr.strict_mode()
    rr.set_strict_mode(True)
    try:
        recording.write_recording(path, [r])
    finally:
        rr.set_strict_mode(previous)
    ins = recording.inspect_recording(path)
    v = r.vision
    for entity in (
        "/slam/image",
        "/slam/image/keypoints",
        "/slam/image/inliers",
        "/slam/inliers_vs_rate",
        "/slam/inliers_vs_tilt",
    ):
        assert entity in ins.entities, entity
    for key, want in (
        ("/slam/inliers[inliers]", v.inliers),
        ("/slam/lost[lost]", v.lost),
        ("/slam/rate[body_rate]", v.rate_degps),
        ("/slam/tilt[tilt]", v.tilt_deg),
        ("/slam/vo_error[vo_error]", v.vo_error_m),
    ):
        np.testing.assert_array_equal(ins.resample(key, v.t), np.asarray(want, dtype=float))
    tabs = [c.name for c in blueprint([r], [""]).root_container.contents]
    assert "SLAM" in tabs
    assert "SLAM" not in [
        c.name for c in blueprint([simulate(small_scenario())], [""]).root_container.contents
    ]


def test_footprint_is_the_pinhole_view_of_the_floor(plant) -> None:
    """Level at height h: the image corner (0, 0) sees the floor at h_cam (c / f) from below
    the camera, image x = body right (-y world), image y = body backward (-x world)."""
    f = 103.92
    geom = CameraGeometry(plant.model, 0, W, H, f)
    h_cam = 0.8 - 0.012
    foot = geom.footprint(geom.pose([0.3, 0.1, 0.8, 1.0, 0.0, 0.0, 0.0]))
    cx, cy = 0.5 * (W - 1), 0.5 * (H - 1)
    # pixel (0, 0): left of the image (body left, +y) and top (body forward, +x)
    np.testing.assert_allclose(foot[0], [0.3 + h_cam * cy / f, 0.1 + h_cam * cx / f], atol=1e-12)
    assert geom.footprint(geom.pose([0, 0, 0.8, *cv2_quat(0, 89, 0)])) is None  # sees the sky


@pytest.mark.slow
@pytest.mark.render
def test_leaving_the_textured_floor_is_an_event() -> None:
    small = vision_run(duration=0.3, vision="{floor_size_m: 0.5}")  # view is 1.2 m wide
    assert small.summary.left_textured_area_s == 0.0 and small.vision.outside.all()
    assert vision_run(duration=0.3).summary.left_textured_area_s is None


@pytest.mark.slow
@pytest.mark.render
def test_blur_sub_frames_follow_the_largest_motion_over_the_exposure() -> None:
    """A rate that peaked early in the exposure still sets K; past the exposure it does not."""
    from mambo_sim.vision.render import BlurCamera

    p = build_plant(small_scenario("vision: {}\n"))
    try:
        cam = BlurCamera(p.model, CFG, dt=0.001, seed=0)
    except cammod.CameraError as exc:
        pytest.skip(f"no offscreen OpenGL: {exc}")
    try:
        f = cam.focal_px
        row = [0.0, 0.0, 0.8, 1.0, 0.0, 0.0, 0.0]
        peak = cam.flow_px_s((1.0, 0.0, 0.0), 0.0, 0.8)
        assert peak == pytest.approx(f * 1.0)
        cam.push(row, peak)  # the first row of a 20-row exposure moved at 1 rad/s ...
        for _ in range(19):
            cam.push(row, 0.0)  # ... the rest, and the frame's end, at rest
        assert cam.subframes((0.0, 0.0, 0.0), 0.0, 0.8) == 1  # the end alone: no blur
        assert cam.exposure_subframes() == math.ceil(f * 1.0 * 0.02)
        cam.push(row, 0.0)  # one more row: the peak is out of the exposure
        assert cam.exposure_subframes() == 1
    finally:
        cam.close()


def test_a_re_initialisation_frame_is_neither_lost_nor_tracked() -> None:
    """Frames: tracked, lost, lost, re-init (lost flag set by the front end), tracked."""
    from types import SimpleNamespace

    from mambo_sim.run.metrics import tracking_metrics

    k = 6
    frames = SimpleNamespace(
        t=np.arange(k) / 30.0,
        frame_period_s=1 / 30.0,
        lost=np.array([False, False, True, True, True, False]),
        reinit=np.array([True, False, False, False, True, False]),
        inliers=np.array([0, 80, 0, 0, 0, 60]),
        outside=np.zeros(k, bool),
        wrong=np.zeros(k, bool),
        vo_error_m=np.zeros(k),
        motion_px=np.zeros(k),
    )
    m = tracking_metrics(frames)
    assert m["tracking_lost_frames"] == 2
    assert m["max_tracking_gap_s"] == pytest.approx(2 / 30.0)
    assert m["tracking_lost_s"] == pytest.approx(2 / 30.0)
    assert m["min_tracking_inliers"] == 0 and m["median_tracking_inliers"] == 30.0  # 80 0 0 60
