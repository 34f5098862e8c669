"""Static Fig. 5 / Fig. 6 figures from recordings."""

from __future__ import annotations

import signal
import sys

import numpy as np
import pytest

from mambo_sim import recording
from mambo_sim.errors import RecordingError
from mambo_sim.recording import plots as plotting
from mambo_sim.run.simulate import simulate
from mambo_sim.scenario.spec import parse_scenario

pytestmark = pytest.mark.slow

pytest.importorskip("matplotlib")

SCENARIO = """
name: plot
duration_s: 1.5
frame: paper
initial: {position_m: [0, 0, -0.8]}
reference:
  waypoints:
    - {t_s: 0.2, position_m: [-0.1, 0.3, -0.8]}
"""


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    d = tmp_path_factory.mktemp("plot")
    sc = parse_scenario(SCENARIO)
    one = recording.write_recording(d / "one.rrd", [simulate(sc)])
    both = recording.write_recording(
        d / "cmp.rrd", [simulate(sc, controller=c) for c in ("bounded_ude", "ude")]
    )
    return one, both


def read_png(path):
    import matplotlib.image as mpimg

    return mpimg.imread(path)


@pytest.mark.parametrize("which", [0, 1], ids=["run", "compare"])
def test_png_of_fixed_size_and_not_blank(recordings, tmp_path, which):
    out = plotting.plot_recording(recordings[which], tmp_path / "fig.png")
    img = read_png(out)
    w, h = plotting.FIG_SIZE_PX
    assert img.shape[:2] == (h, w)
    rgb = img[..., :3]
    assert rgb.std() > 0.05
    not_white = np.mean(np.any(rgb < 0.9, axis=-1))
    assert 0.03 < not_white < 0.9
    blue = np.mean((rgb[..., 2] > 0.6) & (rgb[..., 0] < 0.3))  # the run's own colour is drawn
    assert blue > 1e-4


def test_refuses_to_overwrite(recordings, tmp_path):
    out = tmp_path / "fig.png"
    out.write_bytes(b"keep me")
    with pytest.raises(RecordingError, match="pass --overwrite"):
        plotting.plot_recording(recordings[0], out)
    assert out.read_bytes() == b"keep me"
    plotting.plot_recording(recordings[0], out, overwrite=True)
    assert read_png(out).shape[:2] == plotting.FIG_SIZE_PX[::-1]
    with pytest.raises(RecordingError, match="PNG"):
        plotting.plot_recording(recordings[0], tmp_path / "fig.jpg")


def test_cli_plot_exit_codes(recordings, tmp_path, capsys):
    from mambo_sim.cli import main

    previous = signal.getsignal(signal.SIGTERM)
    try:
        out = tmp_path / "f.png"
        assert main(["plot", str(recordings[1]), "-o", str(out)]) == 0
        before = out.read_bytes()
        assert main(["plot", str(recordings[1]), "-o", str(out)]) == 2
        assert "--overwrite" in capsys.readouterr().err
        assert out.read_bytes() == before
        assert main(["plot", str(recordings[1]), "-o", str(out), "--overwrite"]) == 0
        assert main(["plot", str(tmp_path / "missing.rrd"), "-o", str(tmp_path / "g.png")]) == 2
    finally:
        signal.signal(signal.SIGTERM, previous)


def test_without_matplotlib(recordings, tmp_path, monkeypatch):
    for name in list(sys.modules):
        if name == "matplotlib" or name.startswith("matplotlib."):
            monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    with pytest.raises(RecordingError, match=r'pip install -e "\.\[plot\]"'):
        plotting.plot_recording(recordings[0], tmp_path / "fig.png")
    assert not (tmp_path / "fig.png").exists()
