"""The mixer against eqs (1)-(4) written out here, and against the wrench MuJoCo applies.

Eqs (1)-(4), f_k = h_F w_k^2, tau_k = h_M w_k^2, FRD body frame:
    tau_phi = h_F l (w4^2 - w2^2),  tau_theta = h_F l (w1^2 - w3^2),
    tau_psi = h_M (w2^2 + w4^2 - w1^2 - w3^2),  F = h_F (w1^2 + w2^2 + w3^2 + w4^2).
The wrench is read back from MuJoCo two independent ways: the free joint's actuator
generalised force (world-frame force, body-frame torque) and the accelerations.
"""

from __future__ import annotations

import itertools
import math

import mujoco
import numpy as np
import pytest

from mambo_sim.plant import model as mm
from mambo_sim.plant.mixer import Mixer


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mm.load_model(mm.SCENE_XML)


@pytest.fixture(scope="module")
def mixer(model: mujoco.MjModel) -> Mixer:
    return Mixer(model)


@pytest.fixture(scope="module")
def consts(model: mujoco.MjModel) -> mm.RotorConstants:
    return mm.rotor_constants(model)


def paper_wrench(f: np.ndarray, c: mm.RotorConstants) -> np.ndarray:
    """Eqs (1)-(4) from the rotor speeds w_k^2 = f_k / h_F."""
    w2 = np.asarray(f, dtype=float) / c.h_F
    arm, hF, hM = c.arm_length, c.h_F, c.h_M
    return np.array(
        [
            hF * (w2[0] + w2[1] + w2[2] + w2[3]),  # F, eq (4)
            hF * arm * (w2[3] - w2[1]),  # tau_phi, eq (1)
            hF * arm * (w2[0] - w2[2]),  # tau_theta, eq (2)
            hM * (w2[1] + w2[3] - w2[0] - w2[2]),  # tau_psi, eq (3)
        ]
    )


def thrust_range(c: mm.RotorConstants) -> tuple[float, float]:
    return c.h_F * c.rotor_speed_min**2, c.h_F * c.rotor_speed_max**2


def random_thrusts(rng: np.random.Generator, c: mm.RotorConstants, n: int) -> np.ndarray:
    lo, hi = thrust_range(c)
    margin = 1e-6 * (hi - lo)
    return rng.uniform(lo + margin, hi - margin, size=(n, 4))


def scales(c: mm.RotorConstants) -> np.ndarray:
    """Full-scale magnitude of each wrench channel, for the absolute part of tolerances."""
    _, hi = thrust_range(c)
    return np.array([4 * hi, c.arm_length * hi, c.arm_length * hi, c.h_M / c.h_F * hi])


def assert_wrench_close(got, want, c: mm.RotorConstants) -> None:
    """Relative 1e-9 per channel, with 1e-9 of the channel's full scale for near-zero values."""
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    bound = 1e-9 * np.abs(want) + 1e-9 * scales(c)
    assert np.all(np.abs(got - want) <= bound), (got, want, got - want)


def random_quat(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def rotmat(quat: np.ndarray) -> np.ndarray:
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, quat)
    return out.reshape(3, 3)


def wrench_from_mujoco(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[np.ndarray, ...]:
    """Paper-frame (F, tau_phi, tau_theta, tau_psi) from qfrc_actuator and from qacc.

    Needs mj_forward at zero angular velocity (no gyroscopic term in qacc).
    """
    bid = model.body("mambo").id
    R = rotmat(data.qpos[3:7])  # body FLU -> world
    m = model.body_mass[bid]
    inertia = model.body_inertia[bid]
    # Free joint: qfrc[0:3] is the world-frame force, qfrc[3:6] the body-frame torque.
    f_body = R.T @ data.qfrc_actuator[0:3]
    t_body = data.qfrc_actuator[3:6]
    from_qfrc = np.array([f_body[2], t_body[0], -t_body[1], -t_body[2]])
    assert abs(f_body[0]) < 1e-12 and abs(f_body[1]) < 1e-12  # thrust along body z only
    # Newton-Euler: m (a - g) = force (world); I alpha = torque (body), omega = 0.
    f_body_acc = R.T @ (m * (data.qacc[0:3] - model.opt.gravity))
    t_body_acc = inertia * data.qacc[3:6]
    from_qacc = np.array([f_body_acc[2], t_body_acc[0], -t_body_acc[1], -t_body_acc[2]])
    return from_qfrc, from_qacc


def test_matrix_equals_eqs_1_to_4_exactly(mixer: Mixer, consts: mm.RotorConstants) -> None:
    for k in range(4):
        unit = np.zeros(4)
        unit[k] = 1.0  # 1 N on rotor k alone
        np.testing.assert_allclose(
            mixer.matrix[:, k], paper_wrench(unit, consts), rtol=1e-15, atol=0, err_msg=f"rotor {k}"
        )
    arm, k_m = consts.arm_length, consts.h_M / consts.h_F
    expected = [[1, 1, 1, 1], [0, -arm, 0, arm], [arm, 0, -arm, 0], [-k_m, k_m, -k_m, k_m]]
    np.testing.assert_array_equal(mixer.matrix, expected)


def test_forward_matches_eqs(mixer: Mixer, consts: mm.RotorConstants) -> None:
    rng = np.random.default_rng(10)
    for f in random_thrusts(rng, consts, 200):
        np.testing.assert_allclose(
            mixer.forward(f), paper_wrench(f, consts), rtol=1e-13, atol=1e-15
        )


def test_inverse_inside_feasible_set(mixer: Mixer, consts: mm.RotorConstants) -> None:
    rng = np.random.default_rng(11)
    out = [0.0] * 4
    for f in random_thrusts(rng, consts, 200):
        wrench = paper_wrench(f, consts)
        alloc = mixer.inverse(*wrench)
        assert alloc.saturated == () and not alloc.is_saturated
        np.testing.assert_allclose(alloc.requested_N, f, rtol=1e-12)
        np.testing.assert_allclose(alloc.thrust_N, f, rtol=1e-12)
        np.testing.assert_allclose(alloc.rotor_speed_radps, np.sqrt(f / consts.h_F), rtol=1e-12)
        assert mixer.mix(*wrench, out) == 0
        np.testing.assert_allclose(out, f, rtol=1e-12)


def test_hover_allocation(model: mujoco.MjModel, mixer: Mixer) -> None:
    m = model.body_mass[model.body("mambo").id]
    g = float(np.linalg.norm(model.opt.gravity))
    alloc = mixer.inverse(m * g, 0.0, 0.0, 0.0)
    np.testing.assert_allclose(alloc.thrust_N, model.key("hover").ctrl, rtol=1e-12)


def test_end_to_end_wrench_mj_forward(
    model: mujoco.MjModel, mixer: Mixer, consts: mm.RotorConstants
) -> None:
    """Random feasible wrench -> mix() -> ctrl -> MuJoCo, at random attitudes."""
    rng = np.random.default_rng(12)
    data = mujoco.MjData(model)
    out = [0.0] * 4
    for f in random_thrusts(rng, consts, 50):
        wrench = paper_wrench(f, consts)
        mujoco.mj_resetData(model, data)
        data.qpos[:3] = rng.uniform(-1.0, 1.0, 3) + np.array([0.0, 0.0, 2.0])
        data.qpos[3:7] = random_quat(rng)
        data.qvel[:3] = rng.uniform(-1.0, 1.0, 3)  # linear velocity changes nothing
        assert mixer.mix(*wrench, out) == 0
        data.ctrl[:] = out
        mujoco.mj_forward(model, data)
        from_qfrc, from_qacc = wrench_from_mujoco(model, data)
        assert_wrench_close(from_qfrc, wrench, consts)
        assert_wrench_close(from_qacc, wrench, consts)


def test_end_to_end_wrench_mj_step(
    model: mujoco.MjModel, mixer: Mixer, consts: mm.RotorConstants
) -> None:
    """Through mj_step (RK4): the body-frame torque and the thrust magnitude don't depend on
    the state of the stage MuJoCo evaluated last, so they are read after the step."""
    rng = np.random.default_rng(13)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
    out = [0.0] * 4
    for f in random_thrusts(rng, consts, 100):
        wrench = paper_wrench(f, consts)
        mixer.mix(*wrench, out)
        data.ctrl[:] = out
        mujoco.mj_step(model, data)
        t_body = data.qfrc_actuator[3:6]
        got = [np.linalg.norm(data.qfrc_actuator[0:3]), t_body[0], -t_body[1], -t_body[2]]
        assert_wrench_close(got, wrench, consts)
    assert all(data.warning[i].number == 0 for i in range(len(data.warning)))


def test_saturation_report_names_exactly_the_rotors(
    mixer: Mixer, consts: mm.RotorConstants
) -> None:
    lo, hi = thrust_range(consts)
    mid = 0.5 * (lo + hi)
    excess = 0.05 * (hi - lo)
    out = [0.0] * 4
    cases = 0
    for n in range(0, 5):
        for subset in itertools.combinations(range(4), n):
            for sides in itertools.product((+1, -1), repeat=n):
                req = np.full(4, mid)
                for k, s in zip(subset, sides, strict=True):
                    req[k] = hi + excess * (1 + k) if s > 0 else lo - excess * (1 + k)
                alloc = mixer.inverse(*paper_wrench(req, consts))
                expected = tuple(k + 1 for k in subset)
                assert alloc.saturated == expected, (req, alloc)
                assert alloc.is_saturated == bool(subset)
                clipped = np.clip(req, lo, hi)
                np.testing.assert_allclose(alloc.requested_N, req, rtol=1e-12)
                np.testing.assert_allclose(alloc.thrust_N, clipped, rtol=1e-12)
                np.testing.assert_allclose(
                    alloc.excess_N, [req[k] - clipped[k] for k in subset], rtol=1e-9
                )
                w_bound = [
                    consts.rotor_speed_max if req[k] > hi else consts.rotor_speed_min
                    for k in subset
                ]
                w_req = [math.copysign(math.sqrt(abs(req[k]) / consts.h_F), req[k]) for k in subset]
                np.testing.assert_allclose(
                    alloc.excess_radps, np.subtract(w_req, w_bound), rtol=1e-9, atol=1e-9
                )
                mask = mixer.mix(*paper_wrench(req, consts), out)
                assert mask == sum(1 << k for k in subset)
                np.testing.assert_allclose(out, clipped, rtol=1e-12)
                cases += 1
    assert cases == 81  # sum over subsets of 2^|S| = 3^4


def test_mix_refuses_nan(mixer: Mixer) -> None:
    with pytest.raises(FloatingPointError):
        mixer.mix(float("nan"), 0.0, 0.0, 0.0, [0.0] * 4)


# X-frame variants: the "+" layout turned by 45 degrees, a = d sqrt(2)/2, rotor numbers and
# spin directions kept.  Positions in MuJoCo FLU (x forward, y left).
def _x_layouts(d: float, k: float) -> dict[str, tuple[dict[int, tuple[float, float]], list]]:
    a = d * math.sqrt(2.0) / 2.0
    return {
        # Turned clockwise seen from above: 1 front-right, 2 back-right, 3 back-left, 4 front-left.
        "x_cw": (
            {1: (a, -a), 2: (-a, -a), 3: (-a, a), 4: (a, a)},
            [[1, 1, 1, 1], [-a, -a, a, a], [a, -a, -a, a], [-k, k, -k, k]],
        ),
        # Turned counter-clockwise: 1 front-left, 2 front-right, 3 back-right, 4 back-left.
        "x_ccw": (
            {1: (a, a), 2: (a, -a), 3: (-a, -a), 4: (-a, a)},
            [[1, 1, 1, 1], [a, -a, -a, a], [a, a, -a, -a], [-k, k, -k, k]],
        ),
    }


@pytest.mark.parametrize("layout", ["x_cw", "x_ccw"])
def test_x_frame_variant(layout: str, consts: mm.RotorConstants) -> None:
    d, k = consts.arm_length, consts.h_M / consts.h_F
    positions, expected = _x_layouts(d, k)[layout]
    spec = mm.load_spec(mm.SCENE_XML)
    for rotor, (x, y) in positions.items():
        site = spec.site(f"thrust{rotor}")
        site.pos = [x, y, site.pos[2]]
    model = mm.compile_spec(spec)
    mixer = Mixer(model)
    np.testing.assert_allclose(mixer.matrix, expected, rtol=1e-12, atol=1e-18)
    # The closed-form arm: every roll/pitch entry is +-d sqrt(2)/2 = 0.04412 m.
    np.testing.assert_allclose(np.abs(mixer.matrix[1:3]), 0.0441234631, rtol=1e-8)

    # And MuJoCo applies the X-frame wrench the mixer was asked for.
    rng = np.random.default_rng(14)
    data = mujoco.MjData(model)
    out = [0.0] * 4
    for f in random_thrusts(rng, consts, 20):
        wrench = np.asarray(expected, dtype=float) @ f
        assert mixer.mix(*wrench, out) == 0
        np.testing.assert_allclose(out, f, rtol=1e-12)
        mujoco.mj_resetData(model, data)
        data.qpos[3:7] = random_quat(rng)
        data.ctrl[:] = out
        mujoco.mj_forward(model, data)
        from_qfrc, from_qacc = wrench_from_mujoco(model, data)
        assert_wrench_close(from_qfrc, wrench, consts)
        assert_wrench_close(from_qacc, wrench, consts)
