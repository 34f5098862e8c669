"""Video: MuJoCo offscreen frames of both cameras, H.264 by PyAV, decoded back here."""

from __future__ import annotations

import numpy as np
import pytest

av = pytest.importorskip("av")

from mambo_sim.recording import video, write_recording  # noqa: E402
from mambo_sim.run.simulate import simulate  # noqa: E402
from tests.helpers import mambo, small_scenario  # noqa: E402

W, H = 320, 240


def _decode(path):
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        assert s.codec_context.name == "h264"
        return [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]


def _hover_flight(roll_deg) -> video.Flight:
    n = len(roll_deg)
    qpos = np.tile([0.0, 0.0, 0.8, 1.0, 0.0, 0.0, 0.0], (n, 1))
    return video.Flight(
        t=np.arange(n) * 0.1,
        qpos=qpos,
        roll_deg=np.asarray(roll_deg, float),
        pitch_deg=np.zeros(n),
        roll_bound_deg=12.0,
        pitch_bound_deg=12.0,
        title="test",
    )


@pytest.mark.slow
def test_frames_show_both_views_and_the_tilt_against_the_bound(tmp_path):
    out = tmp_path / "f.mp4"
    n = video.write_video(_hover_flight([5.0, 15.0]), out, fps=10, size=(W, H))
    frames = _decode(out)
    assert n == len(frames) == 2
    assert frames[0].shape == (H, 2 * W, 3)
    # The hover pose: the chase view (right half) shows the red hull in its middle.
    mid = frames[0][H // 3 : 2 * H // 3, W + W // 3 : W + 2 * W // 3].reshape(-1, 3).astype(int)
    assert np.count_nonzero((mid[:, 0] > 150) & (mid[:, 1] < 80) & (mid[:, 2] < 80)) > 50
    # The roll bar: filled over |phi| / (1.5 bound) of its length, green inside the bound,
    # red over it; dark after the fill.
    for frame, roll, colour in ((frames[0], 5.0, 1), (frames[1], 15.0, 0)):
        (x0, y, bw, bh), _ = video.tilt_bars(W, H, roll, 0.0, 12.0, 12.0)[0]
        row = H - 1 - (y + bh // 2)
        fill = bw * roll / 18.0
        inside = frame[row, int(x0 + 0.5 * fill)].astype(int)
        after = frame[row, int(x0 + fill + 0.25 * (bw - fill))].astype(int)
        assert inside[colour] > 120 and inside[colour] > inside[1 - colour] + 60, inside
        assert after.max() < 90, after


@pytest.mark.slow
@pytest.mark.render
@pytest.mark.subprocess
def test_video_of_a_recording_from_the_cli(tmp_path):
    r = simulate(small_scenario(duration=0.5))
    rrd = write_recording(tmp_path / "run.rrd", [r])
    res = mambo(
        "video", str(rrd), "-o", "flight.mp4", "--fps", "10", "--size", f"{W}x{H}", cwd=tmp_path
    )
    assert res.returncode == 0, res.stderr
    frames = _decode(tmp_path / "flight.mp4")
    assert len(frames) == 5  # t = 0, 0.1, ..., 0.4 of the 0.5 s (rows up to 0.499 s)
    assert frames[0].shape == (H, 2 * W, 3)
    res = mambo("video", str(rrd), "-o", "flight.mp4", cwd=tmp_path)
    assert res.returncode == 2 and "exists; pass --overwrite" in res.stderr
    res = mambo("video", str(rrd), "-o", "x.mp4", "--run", "udee", cwd=tmp_path)
    assert res.returncode == 2 and "--run" in res.stderr and "bounded_ude" in res.stderr


def test_flight_of_a_recording_matches_the_trace(tmp_path):
    r = simulate(small_scenario(duration=0.5))
    rrd = write_recording(tmp_path / "run.rrd", [r])
    f = video.flight_of_recording(rrd)
    rows = np.rint(f.t / 0.001).astype(int)
    np.testing.assert_allclose(f.qpos[:, :3], r.trace.qpos[rows, :3], atol=1e-6)  # float32
    np.testing.assert_allclose(
        np.abs(np.sum(f.qpos[:, 3:] * r.trace.qpos[rows, 3:], axis=1)), 1.0, atol=1e-6
    )  # the same rotation (q or -q)
    np.testing.assert_allclose(f.roll_deg, np.degrees(r.trace.state.phi[rows]), rtol=0, atol=1e-12)


@pytest.mark.slow
@pytest.mark.subprocess
def test_run_writes_a_video_of_the_result(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("name: s\nduration_s: 0.3\ninitial: {position_m: [0, 0, 0.8]}\n")
    res = mambo(
        "run",
        str(p),
        "--no-record",
        "--video",
        "v.mp4",
        "--fps",
        "10",
        "--size",
        "96x64",
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stderr
    assert "video: v.mp4 (3 frames at 10 fps" in res.stdout
    assert [f.shape for f in _decode(tmp_path / "v.mp4")] == [(64, 192, 3)] * 3
