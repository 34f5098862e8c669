"""The step pipeline's shared stages (controllers.mixer, mambo_sim.pipeline.stages) against
independent references: numpy's solve and clip for the mixer, MuJoCo's own rotation matrix
for the crash screen's tilt, and the compiled copies against the CPython ones bit for bit."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from controllers.mixer import limits4, matrix_rows, mix_thrusts
from mambo_sim.fast import jit
from mambo_sim.pipeline.stages import crash_screen
from mambo_sim.plant import model as mm
from mambo_sim.plant.mixer import Mixer


@pytest.fixture(scope="module")
def mixer() -> Mixer:
    return Mixer(mm.load_model(mm.SCENE_XML))


def wrenches(mixer: Mixer, rng: np.random.Generator, n: int) -> np.ndarray:
    """Wrenches of thrusts from 0.5x below to 1.5x above the rotor range: many saturate."""
    lo, hi = np.array(mixer.thrust_min_N), np.array(mixer.thrust_max_N)
    f = rng.uniform(lo - 0.5 * (hi - lo), hi + 0.5 * (hi - lo), size=(n, 4))
    return f @ mixer.matrix.T


def test_mix_thrusts_is_the_solve_and_the_clip(mixer: Mixer) -> None:
    rng = np.random.default_rng(27)
    lo, hi = np.array(mixer.thrust_min_N), np.array(mixer.thrust_max_N)
    masks = set()
    for w in wrenches(mixer, rng, 400):
        req = np.linalg.solve(mixer.matrix, w)  # an independent inverse
        *f, mask = mix_thrusts(mixer.rows, mixer.thrust_min_N, mixer.thrust_max_N, *w)
        np.testing.assert_allclose(f, np.clip(req, lo, hi), rtol=1e-9, atol=1e-12)
        clipped = (req < lo - 1e-12) | (req > hi + 1e-12)
        assert mask == sum(1 << k for k in range(4) if clipped[k])
        masks.add(mask)
    assert len(masks) > 8  # the clip was exercised, not only the inverse


def test_mixer_keeps_its_public_api(mixer: Mixer) -> None:
    out = [0.0] * 4
    rng = np.random.default_rng(3)
    for w in wrenches(mixer, rng, 50):
        mask = mixer.mix(*w, out)
        assert (*out, mask) == mix_thrusts(mixer.rows, mixer.thrust_min_N, mixer.thrust_max_N, *w)
    with pytest.raises(FloatingPointError):
        mixer.mix(math.nan, 0.0, 0.0, 0.0, out)
    assert all(
        math.isnan(v)
        for v in mix_thrusts(mixer.rows, mixer.thrust_min_N, mixer.thrust_max_N, math.nan, 0, 0, 0)[
            :4
        ]
    )


def tilt_cos(qpos) -> float:
    """cos(tilt) from MuJoCo's rotation matrix of the quaternion: R_zz."""
    r = np.zeros(9)
    mujoco.mju_quat2Mat(r, np.asarray(qpos[3:7], dtype=float))
    return r[8]


def test_crash_screen_fires_past_90_deg_of_tilt_on_nan_and_on_contact() -> None:
    rng = np.random.default_rng(5)
    fired = 0
    for _ in range(500):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        qpos = [0.0, 0.0, 1.0, *q]
        state = (0.0,) * 15
        expect = tilt_cos(qpos) < 0.0
        assert crash_screen(state, qpos, 0) == expect
        fired += expect
        assert crash_screen(state, qpos, 1)  # a contact always
    assert 100 < fired < 400
    level = [0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0]
    for k in (0, 2, 5, 6, 12):  # x, z, vz, phi, p
        s = [0.0] * 15
        s[k] = math.nan
        assert crash_screen(tuple(s), level, 0)
        s[k] = math.inf
        assert crash_screen(tuple(s), level, 0)
    assert not crash_screen((0.0,) * 15, level, 0)


@pytest.mark.skipif(jit.jit_unavailable() is not None, reason="numba unavailable")
def test_the_compiled_stages_give_the_python_bits(mixer: Mixer) -> None:
    k = jit.kernels()
    rng = np.random.default_rng(11)
    inv = np.ascontiguousarray(mixer.inverse_matrix)
    lo, hi = np.array(mixer.thrust_min_N), np.array(mixer.thrust_max_N)
    assert k.matrix_rows(inv) == matrix_rows(inv) == mixer.rows
    assert k.limits4(lo) == limits4(lo) == mixer.thrust_min_N
    for w in wrenches(mixer, rng, 200):
        want = mix_thrusts(mixer.rows, mixer.thrust_min_N, mixer.thrust_max_N, *w)
        assert k.mix_thrusts(mixer.rows, mixer.thrust_min_N, mixer.thrust_max_N, *w) == want
        # the matrix rows and limits as control_variants and the vector env build them
        assert k.mix_thrusts(k.matrix_rows(inv), k.limits4(lo), k.limits4(hi), *w) == want
    for _ in range(200):
        q = rng.normal(size=4)
        qpos = np.array([0.0, 0.0, 1.0, *(q / np.linalg.norm(q))])
        state = tuple(rng.normal(size=15))
        assert k.crash_screen(state, qpos, 0) == crash_screen(state, qpos, 0)
