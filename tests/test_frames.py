"""mambo_sim.plant.frames against scipy, elementary rotations written out here, and MuJoCo physics.

Paper (eqs 5-10): NED world, FRD body, R = R_z(psi) R_y(theta) R_x(phi).  MuJoCo: z-up
world, FLU body, quaternions w, x, y, z.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from controllers.base import State
from mambo_sim.plant import frames
from mambo_sim.plant import model as mm
from mambo_sim.plant.mixer import Mixer

HALF_PI = 0.5 * math.pi
PITCH_MARGIN = 1e-3  # stay this far from the gimbal lock at theta = +-pi/2


def rate_tol(theta: float) -> float:
    """1e-12, widened by the conditioning 1/cos^2(theta) of W(phi, theta) near gimbal lock.

    Near theta = +-pi/2 an error of one ulp in theta (asin) moves 1/cos(theta) by
    ulp/cos^2(theta): no implementation does better.  Within |theta| < 1.0 rad it is 1e-12.
    """
    return 1e-12 * max(1.0, 0.3 / math.cos(theta) ** 2)


def rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotmat(q_wxyz) -> np.ndarray:
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, np.asarray(q_wxyz, dtype=float))
    return out.reshape(3, 3)


def random_euler(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 3) of phi, psi in (-pi, pi) and theta in (-pi/2, pi/2)."""
    phi = rng.uniform(-math.pi, math.pi, n)
    theta = rng.uniform(-HALF_PI + PITCH_MARGIN, HALF_PI - PITCH_MARGIN, n)
    psi = rng.uniform(-math.pi, math.pi, n)
    return np.stack([phi, theta, psi], axis=1)


def body_rates_reference(phi, theta, phi_dot, theta_dot, psi_dot) -> np.ndarray:
    """omega_B = phi_dot e1 + R_x(phi)^T theta_dot e2 + R_x(phi)^T R_y(theta)^T psi_dot e3."""
    e1, e2, e3 = np.eye(3)
    return phi_dot * e1 + rx(phi).T @ (theta_dot * e2) + rx(phi).T @ ry(theta).T @ (psi_dot * e3)


def random_state(rng: np.random.Generator) -> State:
    phi, theta, psi = random_euler(rng, 1)[0]
    rates = rng.uniform(-5.0, 5.0, 3)
    p, q, r = body_rates_reference(phi, theta, *rates)
    pos, vel = rng.uniform(-3.0, 3.0, 3), rng.uniform(-2.0, 2.0, 3)
    return State(*pos, *vel, phi, theta, psi, *rates, p, q, r)


# -- quaternion order, Euler angles ---------------------------------------------------------


def test_quaternion_order_round_trip() -> None:
    np.testing.assert_array_equal(frames.quat_wxyz_to_xyzw([1.0, 2.0, 3.0, 4.0]), [2, 3, 4, 1])
    np.testing.assert_array_equal(frames.quat_xyzw_to_wxyz([2.0, 3.0, 4.0, 1.0]), [1, 2, 3, 4])
    q = np.random.default_rng(0).normal(size=(50, 4))
    np.testing.assert_array_equal(frames.quat_xyzw_to_wxyz(frames.quat_wxyz_to_xyzw(q)), q)
    # scipy reads the converted quaternion as the same rotation MuJoCo reads the original as.
    for qi in q:
        qi = qi / np.linalg.norm(qi)
        scipy_mat = Rotation.from_quat(frames.quat_wxyz_to_xyzw(qi)).as_matrix()
        np.testing.assert_allclose(scipy_mat, rotmat(qi), atol=1e-14)


def test_scipy_intrinsic_zyx_is_rz_ry_rx() -> None:
    # The reference itself: scipy "ZYX" (upper case = intrinsic), angles given (psi, theta, phi).
    phi, theta, psi = 0.3, -0.4, 1.1
    mat = Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()
    np.testing.assert_allclose(mat, rz(psi) @ ry(theta) @ rx(phi), atol=1e-15)


def test_euler_quat_euler_round_trip() -> None:
    for phi, theta, psi in random_euler(np.random.default_rng(1), 500):
        q = frames.quat_from_euler(phi, theta, psi)
        assert math.fsum(v * v for v in q) == pytest.approx(1.0, abs=1e-15)
        np.testing.assert_allclose(frames.euler_from_quat(*q), [phi, theta, psi], atol=1e-12)


def test_quat_from_euler_matches_scipy_and_rz_ry_rx() -> None:
    for phi, theta, psi in random_euler(np.random.default_rng(2), 200):
        q = np.array(frames.quat_from_euler(phi, theta, psi))
        ref = frames.quat_xyzw_to_wxyz(Rotation.from_euler("ZYX", [psi, theta, phi]).as_quat())
        sign = 1.0 if np.dot(q, ref) > 0 else -1.0  # q and -q are the same rotation
        np.testing.assert_allclose(q, sign * ref, atol=1e-12)
        np.testing.assert_allclose(rotmat(q), rz(psi) @ ry(theta) @ rx(phi), atol=1e-12)


def test_euler_from_quat_matches_scipy() -> None:
    rng = np.random.default_rng(3)
    checked = 0
    while checked < 200:
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        psi, theta, phi = Rotation.from_quat(frames.quat_wxyz_to_xyzw(q)).as_euler("ZYX")
        if abs(theta) > HALF_PI - PITCH_MARGIN:
            continue
        np.testing.assert_allclose(frames.euler_from_quat(*q), [phi, theta, psi], atol=1e-12)
        checked += 1


def test_known_attitudes() -> None:
    # Positive pitch about y_B (FRD: right) turns the nose x_B up, toward -z (NED).
    nose = rotmat(frames.quat_from_euler(0.0, 0.2, 0.0)) @ [1.0, 0.0, 0.0]
    assert nose[2] == pytest.approx(-math.sin(0.2), abs=1e-15)
    # Positive roll lowers the right side +y_B: toward +z (NED, down).
    right = rotmat(frames.quat_from_euler(0.2, 0.0, 0.0)) @ [0.0, 1.0, 0.0]
    assert right[2] == pytest.approx(math.sin(0.2), abs=1e-15)
    # Positive yaw turns the nose from north toward east (+y NED).
    nose = rotmat(frames.quat_from_euler(0.0, 0.0, 0.2)) @ [1.0, 0.0, 0.0]
    assert nose[1] == pytest.approx(math.sin(0.2), abs=1e-15)


# -- Euler rates <-> body rates ---------------------------------------------------------------


def test_euler_rates_body_rates_round_trip_and_reference() -> None:
    rng = np.random.default_rng(4)
    for phi, theta, _ in random_euler(rng, 300):
        rates = rng.uniform(-5.0, 5.0, 3)
        pqr = frames.body_rates_from_euler_rates(phi, theta, *rates)
        np.testing.assert_allclose(pqr, body_rates_reference(phi, theta, *rates), atol=1e-12)
        back = frames.euler_rates_from_body_rates(phi, theta, *pqr)
        np.testing.assert_allclose(back, rates, rtol=1e-12, atol=rate_tol(theta))
        pqr2 = rng.uniform(-5.0, 5.0, 3)
        again = frames.body_rates_from_euler_rates(
            phi, theta, *frames.euler_rates_from_body_rates(phi, theta, *pqr2)
        )
        np.testing.assert_allclose(again, pqr2, rtol=1e-12, atol=1e-12)


# -- MuJoCo <-> paper -------------------------------------------------------------------------


def test_mujoco_paper_maps_are_rotation_by_pi_about_x() -> None:
    flip = rx(math.pi).round()  # diag(1, -1, -1)
    rng = np.random.default_rng(5)
    for _ in range(100):
        v = rng.normal(size=3)
        np.testing.assert_array_equal(frames.vec_mujoco_to_paper(*v), flip @ v)
        np.testing.assert_array_equal(frames.vec_paper_to_mujoco(*v), flip @ v)
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        # FRD-in-NED = flip . (FLU-in-z-up) . flip
        paper = frames.quat_mujoco_to_paper(*q)
        np.testing.assert_allclose(rotmat(paper), flip @ rotmat(q) @ flip, atol=1e-15)
        np.testing.assert_array_equal(frames.quat_paper_to_mujoco(*paper), q)


def test_state_round_trip_through_qpos_qvel() -> None:
    rng = np.random.default_rng(6)
    for _ in range(300):
        state = random_state(rng)
        qpos, qvel = frames.mujoco_from_state(state)
        assert len(qpos) == 7 and len(qvel) == 6
        back = frames.state_from_mujoco(qpos, qvel)
        np.testing.assert_allclose(back[:9], state[:9], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(back[9:], state[9:], rtol=1e-12, atol=rate_tol(state.theta))


def test_qpos_qvel_round_trip_through_state() -> None:
    rng = np.random.default_rng(7)
    checked = 0
    while checked < 300:
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        qpos = np.concatenate([rng.uniform(-3.0, 3.0, 3), q])
        qvel = rng.uniform(-5.0, 5.0, 6)
        state = frames.state_from_mujoco(qpos, qvel)
        if abs(state.theta) > HALF_PI - PITCH_MARGIN:
            continue
        qpos2, qvel2 = frames.mujoco_from_state(state)
        sign = 1.0 if np.dot(qpos2[3:], q) > 0 else -1.0
        np.testing.assert_allclose(qpos2[:3], qpos[:3], atol=1e-12)
        np.testing.assert_allclose(np.multiply(sign, qpos2[3:]), q, atol=1e-12)
        np.testing.assert_allclose(qvel2, qvel, rtol=1e-12, atol=rate_tol(state.theta))
        checked += 1


def test_state_at_rest() -> None:
    s = frames.state_at_rest(1.0, 2.0, -0.8, psi=0.4)
    qpos, qvel = frames.mujoco_from_state(s)
    np.testing.assert_allclose(qpos[:3], [1.0, -2.0, 0.8], atol=0)  # altitude 0.8 m
    np.testing.assert_array_equal(qvel, np.zeros(6))
    assert frames.state_from_mujoco(qpos, qvel).psi == pytest.approx(0.4, abs=1e-15)


# -- physics: eqs (5)-(10) against MuJoCo -----------------------------------------------------


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mm.load_model(mm.SCENE_XML)


@pytest.fixture(scope="module")
def mixer(model: mujoco.MjModel) -> Mixer:
    return Mixer(model)


def _set(model, data, state: State, wrench, mixer: Mixer) -> None:
    mujoco.mj_resetData(model, data)
    qpos, qvel = frames.mujoco_from_state(state)
    data.qpos[:] = qpos
    data.qvel[:] = qvel
    out = [0.0] * 4
    assert mixer.mix(*wrench, out) == 0
    data.ctrl[:] = out
    mujoco.mj_forward(model, data)


def _attitude(phi, theta, psi) -> State:
    return State(0.0, 0.0, -1.0, 0.3, -0.2, 0.1, phi, theta, psi, *([0.0] * 6))


@pytest.mark.parametrize(
    ("phi", "theta", "psi"),
    [(0.0, 0.1, 0.0), (0.1, 0.0, 0.0), (0.0, 0.0, 0.7), (0.1, 0.05, 0.7), (-0.08, 0.12, -2.0)],
    ids=["pitch", "roll", "yaw", "roll_pitch_yaw", "mixed_negative"],
)
@pytest.mark.parametrize("F", [0.4, 0.71613, 1.1])
def test_linear_acceleration_matches_eqs_8_to_10(model, mixer, phi, theta, psi, F) -> None:
    data = mujoco.MjData(model)
    m = model.body_mass[model.body("mambo").id]
    g = float(np.linalg.norm(model.opt.gravity))
    assert g == 9.81
    _set(model, data, _attitude(phi, theta, psi), (F, 0.0, 0.0, 0.0), mixer)
    got = frames.vec_mujoco_to_paper(*data.qacc[0:3])
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cpsi, spsi = math.cos(psi), math.sin(psi)
    expected = (
        -(F / m) * (cpsi * sth * cphi + spsi * sphi),  # eq (8)
        -(F / m) * (spsi * sth * cphi - cpsi * sphi),  # eq (9)
        -(F / m) * cth * cphi + g,  # eq (10)
    )
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(data.qacc[3:6], 0.0, atol=1e-9)  # no torque, no rates


def test_tilt_in_the_paper_frame_is_the_physical_tilt(model) -> None:
    """Rotor sites in MuJoCo's world, independent of frames' own sign conventions."""
    data = mujoco.MjData(model)
    site = {k: model.site(f"thrust{k}").id for k in range(1, 5)}
    arm = mm.rotor_constants(model).arm_length
    for phi, theta, psi, check in [
        (0.0, 0.1, 0.0, lambda x: x[1][2] - x[3][2] - 2 * arm * math.sin(0.1)),  # nose up
        (0.1, 0.0, 0.0, lambda x: x[4][2] - x[2][2] - 2 * arm * math.sin(0.1)),  # right down
        (0.0, 0.0, 0.3, lambda x: x[1][1] + arm * math.sin(0.3)),  # nose toward east = -y
    ]:
        qpos, _ = frames.mujoco_from_state(_attitude(phi, theta, psi))
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        xs = {k: data.site_xpos[i] for k, i in site.items()}
        assert check(xs) == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize("axis", [0, 1, 2], ids=["tau_phi", "tau_theta", "tau_psi"])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_pure_torque_gives_eqs_5_to_7_at_zero_rates(model, mixer, axis, sign) -> None:
    data = mujoco.MjData(model)
    bid = model.body("mambo").id
    inertia = model.body_inertia[bid]  # I_x, I_y, I_z (FLU and FRD share principal values)
    m, g = model.body_mass[bid], float(np.linalg.norm(model.opt.gravity))
    tau = [0.0, 0.0, 0.0]
    tau[axis] = sign * (2e-3 if axis < 2 else 2e-4)  # N m, inside the feasible set at hover
    _set(model, data, frames.state_at_rest(0.0, 0.0, -1.0), (m * g, *tau), mixer)
    alpha = frames.vec_mujoco_to_paper(*data.qacc[3:6])  # FRD body = Euler accel. at level
    np.testing.assert_allclose(alpha, np.divide(tau, inertia), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(data.qacc[0:3], 0.0, atol=1e-9)  # hover thrust balances g

    # Positive torque -> the matching Euler angle grows (nose up for tau_theta > 0).
    for _ in range(20):
        mujoco.mj_step(model, data)
    s = frames.state_from_mujoco(data.qpos, data.qvel)
    angles = (s.phi, s.theta, s.psi)
    t = data.time
    assert angles[axis] == pytest.approx(0.5 * tau[axis] / inertia[axis] * t * t, rel=1e-6)
    assert sign * angles[axis] > 0
    others = [angles[i] for i in range(3) if i != axis]
    np.testing.assert_allclose(others, 0.0, atol=1e-15)


def test_velocity_and_position_conventions(model, mixer) -> None:
    """Constant thrust, zero rates: the NED position after 10 ms is p + v t + a t^2 / 2."""
    data = mujoco.MjData(model)
    m = model.body_mass[model.body("mambo").id]
    g = float(np.linalg.norm(model.opt.gravity))
    phi, theta, psi, F = 0.1, -0.05, 0.6, 0.6
    start = State(0.5, -0.3, -1.0, 1.0, 2.0, -0.5, phi, theta, psi, *([0.0] * 6))
    _set(model, data, start, (F, 0.0, 0.0, 0.0), mixer)
    a = np.array(frames.vec_mujoco_to_paper(*data.qacc[0:3]))
    a_eq = -(F / m) * (rz(psi) @ ry(theta) @ rx(phi))[:, 2] + [0.0, 0.0, g]  # eqs (8)-(10)
    np.testing.assert_allclose(a, a_eq, atol=1e-12)
    for _ in range(10):
        mujoco.mj_step(model, data)
    s = frames.state_from_mujoco(data.qpos, data.qvel)
    t = data.time
    p0, v0 = np.array(start[0:3]), np.array(start[3:6])
    np.testing.assert_allclose(s[0:3], p0 + v0 * t + 0.5 * a_eq * t * t, atol=1e-12)
    np.testing.assert_allclose(s[3:6], v0 + a_eq * t, atol=1e-12)
    np.testing.assert_allclose(s[6:9], [phi, theta, psi], atol=1e-12)


@pytest.mark.parametrize("axis", [0, 1, 2], ids=["p", "q", "r"])
def test_body_rates_in_the_paper_frame(model, mixer, axis) -> None:
    """A spin about one principal axis is steady: from level, that Euler angle = rate * t."""
    data = mujoco.MjData(model)
    m = model.body_mass[model.body("mambo").id]
    g = float(np.linalg.norm(model.opt.gravity))
    rates = [0.0, 0.0, 0.0]
    rates[axis] = 0.7  # rad/s, FRD body = Euler rate at level attitude
    start = State(0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, *rates, *rates)
    _set(model, data, start, (m * g, 0.0, 0.0, 0.0), mixer)
    for _ in range(100):
        mujoco.mj_step(model, data)
    s = frames.state_from_mujoco(data.qpos, data.qvel)
    expected = np.multiply(rates, data.time)
    np.testing.assert_allclose([s.phi, s.theta, s.psi], expected, atol=1e-12)
    np.testing.assert_allclose([s.p, s.q, s.r], rates, atol=1e-12)
