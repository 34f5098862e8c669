"""The plant's fidelity options, each against a closed form or first principles.

Expected values come from the formulas (docs/plant.md) and from the model numerics as the
reference files give them, never from the code under test.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from mambo_sim.plant import aero
from mambo_sim.plant.build import build_plant
from mambo_sim.plant.frames import mujoco_from_state, state_from_mujoco
from mambo_sim.plant.model import SCENE_XML
from mambo_sim.run import simulate as simmod
from mambo_sim.run.controllers import build_controller, controller_context, scenario_params
from tests.helpers import small_scenario

# .ci/run runs this module with NUMBA_DISABLE_JIT=1 too (-m nojit): the Python paths.
pytestmark = pytest.mark.nojit

H_F = 4.72e-8  # N/(rad/s)^2, mambo-parameters.md
H_M = 1.1393e-10  # N m/(rad/s)^2
PROP_J = 1.0209e-7  # kg m^2
ARM_M = 0.0624
ROTOR_R = 0.033
W_MIN, W_MAX = 372.03, 2630.67


def scenario(extra: str = "", duration: float = 1.0, integrator: str = "RK4"):
    return small_scenario(extra, duration=duration, integrator=integrator)


# --- motor dynamics --------------------------------------------------------------------------


@pytest.mark.parametrize("integrator", ["RK4", "implicitfast"])
def test_motor_step_response_is_first_order(integrator) -> None:
    tau = 0.02
    plant = build_plant(scenario(f"plant: {{motor_tau_s: {tau}}}", integrator=integrator))
    m, d = plant.model, plant.data
    m.opt.gravity[:] = 0.0  # keep the body near its start; only the rotors matter
    lo, hi = 0.05, 0.25
    d.act[:] = lo
    d.ctrl[:] = hi
    dt = m.opt.timestep
    acts = []
    for _ in range(100):
        mujoco.mj_step(m, d)
        acts.append(d.act[0])
    t = dt * np.arange(1, 101)
    expected = hi - (hi - lo) * np.exp(-t / tau)
    np.testing.assert_allclose(acts, expected, rtol=0, atol=1e-9 * (hi - lo) * 100)
    # the applied thrust is the lagged state (one step behind, platform-facts.md)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.actuator_force, d.act, rtol=1e-12)


def test_motor_lag_stays_inside_the_rotor_speed_range() -> None:
    plant = build_plant(scenario("plant: {motor_tau_s: 0.01}"))
    m, d = plant.model, plant.data
    m.opt.gravity[:] = 0.0
    lo, hi = H_F * W_MIN**2, H_F * W_MAX**2
    np.testing.assert_allclose(m.actuator_ctrlrange[:, 0], lo, rtol=1e-4)
    np.testing.assert_allclose(m.actuator_ctrlrange[:, 1], hi, rtol=1e-4)
    d.act[:] = 0.5 * (lo + hi)
    d.ctrl[:] = 10.0  # far above the range: MuJoCo clamps ctrl
    for _ in range(300):
        mujoco.mj_step(m, d)
    assert np.all(d.act <= hi * (1 + 1e-12))
    np.testing.assert_allclose(d.act, hi, rtol=1e-6)


def test_no_motor_lag_by_default() -> None:
    plant = build_plant(scenario())
    assert plant.model.na == 0


# --- gyroscopic torque -----------------------------------------------------------------------


def _effects(plant_yaml: str):
    s = scenario(plant_yaml)
    plant = build_plant(s)
    fn = aero.plant_effects(plant, s.plant)
    assert fn is not None
    return plant, fn


def test_gyroscopic_torque_sign_and_size() -> None:
    plant, fn = _effects("plant: {gyroscopic: true}")
    w = (1500.0, 2100.0, 1700.0, 1900.0)  # rad/s; Omega = w2 + w4 - w1 - w3 = 800
    omega = w[1] + w[3] - w[0] - w[2]
    thrusts = [H_F * v * v for v in w]
    p, q, r = 0.7, -1.3, 0.4  # FRD body rates
    qpos = [0, 0, 0.8, 1, 0, 0, 0]
    qvel = [0, 0, 0, p, -q, -r]  # FLU
    fx, fy, fz, tx, ty, tz = fn(qpos, qvel, thrusts, plant.data)
    assert (fx, fy, fz) == (0.0, 0.0, 0.0)
    # level attitude: world z-up = body FLU; FRD torque = (tx, -ty, -tz)
    expected_frd = (PROP_J * omega * q, -PROP_J * omega * p, 0.0)
    np.testing.assert_allclose((tx, -ty, -tz), expected_frd, rtol=1e-9, atol=1e-15)
    assert tx == pytest.approx(1.0209e-7 * 800 * -1.3, rel=1e-6)  # -1.06e-4 N m


def _spinning_rotor_model(J: float, speeds: tuple[float, ...]) -> tuple[mujoco.MjModel, list]:
    """The Mambo body with four real propeller disks on hinges (tiny mass, spin inertia J)."""
    rotors = "".join(
        f'<body pos="{x} {y} 0.015876"><joint type="hinge" axis="0 0 1"/>'
        f'<inertial pos="0 0 0" mass="1e-9" diaginertia="{J / 2} {J / 2} {J}"/></body>'
        for x, y in [(ARM_M, 0), (0, -ARM_M), (-ARM_M, 0), (0, ARM_M)]
    )
    xml = f"""
    <mujoco><option gravity="0 0 0" timestep="0.0001"/>
      <worldbody><body name="b"><freejoint/>
        <inertial pos="0 0 0" mass="0.073" diaginertia="5.829e-5 7.169e-5 1.0e-4"/>
        {rotors}
      </body></worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    # Spin directions from eq (3): the reaction torque on the body is opposite to the spin,
    # and tau_psi (about z_B, down) = tau2 + tau4 - tau1 - tau3: rotors 2, 4 push the body
    # about +z_B (down), so they spin about -z_B = +z FLU; rotors 1, 3 spin about -z FLU.
    spins = [-speeds[0], speeds[1], -speeds[2], speeds[3]]
    return m, spins


def test_gyroscopic_torque_matches_spinning_rotor_bodies() -> None:
    """First principles: MuJoCo's own multibody dynamics of four spinning disks."""
    speeds = (1500.0, 2100.0, 1700.0, 1900.0)
    m, spins = _spinning_rotor_model(PROP_J, speeds)
    p, q, r = 0.7, -1.3, 0.0  # FRD
    accel = {}
    for spinning in (False, True):
        d = mujoco.MjData(m)
        d.qpos[3] = 1.0
        d.qvel[3:6] = (p, -q, -r)
        d.qvel[6:10] = spins if spinning else 0.0
        mujoco.mj_forward(m, d)
        accel[spinning] = d.qacc[3:6].copy()  # FLU body angular acceleration
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
    gyro_flu = accel[True] - accel[False]
    # the disks' transverse inertia (J/2 each) adds to the body's: compare torques
    gyro_torque = np.array([M[3, 3] * gyro_flu[0], M[4, 4] * gyro_flu[1]])
    # the same through the plant's effects function, as an angular acceleration
    plant, fn = _effects("plant: {gyroscopic: true}")
    thrusts = [H_F * v * v for v in speeds]
    _, _, _, tx, ty, _ = fn([0, 0, 0.8, 1, 0, 0, 0], [0, 0, 0, p, -q, -r], thrusts, plant.data)
    np.testing.assert_allclose(gyro_torque, (tx, ty), rtol=1e-6)
    # and the paper-frame reading: tau_phi = +J Omega q, tau_theta = -J Omega p (FRD)
    omega = speeds[1] + speeds[3] - speeds[0] - speeds[2]
    np.testing.assert_allclose(
        (gyro_torque[0], -gyro_torque[1]), (PROP_J * omega * q, -PROP_J * omega * p), rtol=1e-6
    )


def test_gyroscopic_torque_uses_lagged_rotor_speeds() -> None:
    plant, fn = _effects("plant: {gyroscopic: true, motor_tau_s: 0.02}")
    d = plant.data
    speeds = (1500.0, 2100.0, 1700.0, 1900.0)
    d.act[:] = [H_F * v * v for v in speeds]
    commanded = [0.18] * 4  # Omega would be 0 from these
    _, _, _, tx, _, _ = fn([0, 0, 0.8, 1, 0, 0, 0], [0, 0, 0, 0, 1.0, 0], commanded, d)
    assert tx == pytest.approx(-PROP_J * 800 * 1.0, rel=1e-9)  # q_FRD = -1


# --- drag --------------------------------------------------------------------------------------


def test_body_drag_force_is_minus_D_v_in_body_axes() -> None:
    D = (0.01, 0.02, 0.03)
    plant, fn = _effects(f"plant: {{body_drag_Ns_per_m: [{D[0]}, {D[1]}, {D[2]}]}}")
    yaw = math.radians(30)
    qpos = [0, 0, 0.8, math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]
    v = np.array([0.4, -0.2, 0.1])  # world z-up
    out = fn(qpos, [*v, 0, 0, 0], [0.18] * 4, plant.data)
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    expected = R @ (-np.array(D) * (R.T @ v))
    np.testing.assert_allclose(out[:3], expected, rtol=1e-12, atol=1e-16)
    assert out[3:] == (0.0, 0.0, 0.0)


def test_rotor_drag_is_proportional_to_the_sum_of_rotor_speeds() -> None:
    k = (10.2506e-7, 10.2506e-7, 0.0)  # Foerster 2015, Crazyflie x/y
    plant, fn = _effects(f"plant: {{rotor_drag_kg_per_rad: [{k[0]}, {k[1]}, {k[2]}]}}")
    speeds = (1900.0, 1950.0, 2000.0, 1800.0)
    thrusts = [H_F * w * w for w in speeds]
    v = (0.5, 0.3, -0.2)
    out = fn([0, 0, 0.8, 1, 0, 0, 0], [*v, 0, 0, 0], thrusts, plant.data)
    total = sum(speeds)
    np.testing.assert_allclose(
        out[:3], (-k[0] * total * v[0], -k[1] * total * v[1], 0.0), rtol=1e-9
    )
    assert out[0] == pytest.approx(-10.2506e-7 * 7650 * 0.5, rel=1e-9)


# --- ground effect -----------------------------------------------------------------------------


@pytest.mark.parametrize("z_over_R", [0.5, 0.75, 1.0, 2.0, 5.0, 24.0])
def test_ground_effect_ratio_is_cheeseman_bennett(z_over_R) -> None:
    z = z_over_R * ROTOR_R
    assert aero.ground_effect_ratio(z, ROTOR_R) == pytest.approx(
        1.0 / (1.0 - (1.0 / (4.0 * z_over_R)) ** 2), rel=1e-12
    )


def test_ground_effect_is_clamped_below_half_a_radius() -> None:
    at_clamp = 1.0 / (1.0 - 0.5**2)  # z/R = 0.5: 4/3
    for z in (0.0, -0.01, 0.25 * ROTOR_R, 0.4 * ROTOR_R):
        assert aero.ground_effect_ratio(z, ROTOR_R) == pytest.approx(at_clamp, rel=1e-12)


def test_ground_effect_force_on_a_level_vehicle() -> None:
    plant, fn = _effects("plant: {ground_effect: true}")
    assert plant.rotor_radius_m == pytest.approx(ROTOR_R)
    h = 0.05  # rotor height above the floor (rotors sit 0.015876 above the CoM)
    z_body = h - 0.015876
    f = [0.17, 0.18, 0.19, 0.20]
    out = fn([0, 0, z_body, 1, 0, 0, 0], [0] * 6, f, plant.data)
    ratio = 1.0 / (1.0 - (ROTOR_R / (4 * h)) ** 2)
    assert out[2] == pytest.approx((ratio - 1.0) * sum(f), rel=1e-9)
    # uneven thrusts: the extra thrusts make a torque r x F (FLU: rotor 1 at +x, 4 at +y)
    extra = [(ratio - 1.0) * v for v in f]
    assert out[3] == pytest.approx(ARM_M * (extra[3] - extra[1]), rel=1e-9)
    assert out[4] == pytest.approx(-ARM_M * (extra[0] - extra[2]), rel=1e-9)


# --- plant versus controller mismatch --------------------------------------------------------


def test_h_F_and_h_M_mismatch_scale_what_the_rotor_makes() -> None:
    plant = build_plant(scenario("plant: {h_F_scale: 1.1, h_M_scale: 0.8}"))
    m, d = plant.model, plant.data
    nominal = build_plant(scenario())
    np.testing.assert_array_equal(plant.mixer.matrix, nominal.mixer.matrix)  # controller's view
    d.ctrl[:] = 0.2
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.actuator_force, 1.1 * 0.2, rtol=1e-12)
    # thrust and yaw torque of rotor 1 through its gear: torque = h_M,plant w^2 with
    # w^2 = f_cmd / h_F,nominal
    w2 = 0.2 / H_F
    gear = m.actuator_gear[0]
    assert 1.1 * gear[5] == pytest.approx(0.8 * H_M * w2 / 0.2, rel=1e-4)
    assert plant.constants.h_F == pytest.approx(1.1 * H_F, rel=1e-9)
    assert plant.constants.h_M == pytest.approx(0.8 * H_M, rel=1e-9)
    assert plant.hover_ctrl_N == pytest.approx(plant.hover_thrust_N / 1.1, rel=1e-12)
    np.testing.assert_array_equal(m.actuator_ctrlrange, nominal.model.actuator_ctrlrange)


def test_arm_length_mismatch_moves_the_rotors_not_the_mixer() -> None:
    plant = build_plant(scenario("plant: {arm_length_m: 0.07}"))
    nominal = build_plant(scenario())
    for k, (x, y) in enumerate([(1, 0), (0, -1), (-1, 0), (0, 1)]):
        np.testing.assert_allclose(
            plant.rotor_pos_body[k], (0.07 * x, 0.07 * y, 0.015876), atol=1e-12
        )
    assert plant.constants.arm_length == 0.07
    np.testing.assert_array_equal(plant.mixer.matrix, nominal.mixer.matrix)
    # the plant's roll torque for a roll command is l_plant / l_nominal times the nominal
    d = plant.data
    d.ctrl[:] = [0.18, 0.17, 0.18, 0.19]
    mujoco.mj_forward(plant.model, d)
    bid = plant.body
    torque = np.zeros(6)
    for k in range(4):
        torque += _actuator_wrench_about_com(plant.model, d, k, bid)
    assert torque[3] == pytest.approx(0.07 * (0.19 - 0.17), rel=1e-9)


def _actuator_wrench_about_com(m, d, k, bid):
    """World (force, torque about the CoM) of actuator k from qfrc_actuator's definition."""
    sid = m.actuator_trnid[k, 0]
    R = d.site_xmat[sid].reshape(3, 3)
    f = d.actuator_force[k]
    force = R @ (m.actuator_gear[k, :3] * f)
    torque = R @ (m.actuator_gear[k, 3:] * f) + np.cross(d.site_xpos[sid] - d.xipos[bid], force)
    return np.concatenate([force, torque])


def test_inertia_override_and_scale() -> None:
    plant = build_plant(
        scenario("plant: {inertia_kgm2: [6.0e-5, 7.0e-5, 1.1e-4], inertia_scale: 2}")
    )
    np.testing.assert_allclose(plant.inertia_kgm2, (1.2e-4, 1.4e-4, 2.2e-4), rtol=1e-12)


def test_effects_params_are_the_config_by_name() -> None:
    """``E`` is an EffectsParams holding the config's values under their names."""
    s = scenario(
        "plant: {body_drag_Ns_per_m: [0.01, 0.02, 0.03], rotor_drag_kg_per_rad: [1e-5, 2e-5, 0],"
        " ground_effect: true}"
    )
    plant = build_plant(s)
    E = aero.effects_params(plant, s.plant)
    assert type(E) is aero.EffectsParams and E._fields == aero.EFFECTS_FIELDS
    assert (E.gyroscopic, E.body_drag, E.rotor_drag, E.ground_effect) == (0.0, 1.0, 1.0, 1.0)
    assert (E.D_x, E.D_y, E.D_z) == (0.01, 0.02, 0.03)
    assert (E.k_x, E.k_y, E.k_z) == (1e-5, 2e-5, 0.0)
    assert E.R == ROTOR_R and E.inv_h_F == 1.0 / H_F
    assert E.z_min == s.plant.ground_effect_min_z_over_R * ROTOR_R
    rotors = plant.rotor_pos_body
    assert [(E[17 + 2 * k], E[18 + 2 * k]) for k in range(4)] == [
        (float(x), float(y)) for x, y, _ in rotors
    ]
    assert (E.rotor1_px, E.rotor4_py) == (float(rotors[0][0]), float(rotors[3][1]))


def test_effects_off_by_default() -> None:
    s = scenario()
    plant = build_plant(s)
    assert aero.plant_effects(plant, s.plant) is None


def test_effects_wrench_adds_to_the_disturbance_wrench() -> None:
    """A world force disturbance plus drag: xfrc_applied carries both, the Trace each."""
    s = scenario(
        """\
        plant: {body_drag_Ns_per_m: [0.05, 0.05, 0.05]}
        disturbances:
          - {kind: force, vector: [0.01, 0.0, 0.0], frame: world}
        """
    )
    res = simmod.simulate(s)
    tr = res.trace
    assert tr.plant_wrench_world is not None
    np.testing.assert_allclose(tr.wrench_world[:, 0], 0.01)  # paper x = MuJoCo x
    v = tr.state.vx
    # drag force on a near-level vehicle: about -D v (world x)
    np.testing.assert_allclose(tr.plant_wrench_world[:, 0], -0.05 * v, atol=2e-5)
    assert np.abs(tr.plant_wrench_world[:, 0]).max() > 1e-4


# --- with every option off, the run is the original one ---------------------------------------


def _reference_run(s):
    """The step loop as it was before plant effects and sensors existed (copied logic)."""
    from mambo_sim.plant.build import INTEGRATORS
    from mambo_sim.plant.mixer import Mixer
    from mambo_sim.plant.model import compile_spec, load_spec
    from mambo_sim.run.references import reference_steps

    spec = load_spec(SCENE_XML)
    spec.option.timestep = s.physics.timestep_s
    spec.option.integrator = INTEGRATORS[s.physics.integrator]
    m = compile_spec(spec)
    d = mujoco.MjData(m)
    mixer = Mixer(compile_spec(load_spec(SCENE_XML)))
    dt, n, decim = s.physics.timestep_s, s.n_steps, s.control_decimation
    t = np.arange(n) * dt
    refs = reference_steps(s, t)
    ctrl = build_controller(
        s.controller.type, controller_context(s), scenario_params(s, s.controller.type), where="t"
    )  # the same one
    state0 = simmod.initial_state(s)
    qpos0, qvel0 = mujoco_from_state(state0)
    d.qpos[:], d.qvel[:] = qpos0, qvel0
    hover = float(m.body_mass[1]) * float(-m.opt.gravity[2]) / 4.0
    d.ctrl[:] = hover
    mujoco.mj_forward(m, d)
    ctrl.reset(0.0, state0, refs[0])
    thrusts = [hover] * 4
    qpos_rows = np.zeros((n, 7))
    for i in range(n):
        qpos = d.qpos.tolist()
        state = state_from_mujoco(qpos, d.qvel.tolist())
        if i % decim == 0:
            cmd = ctrl.update(i * dt, state, refs[i])
            mixer.mix(cmd.F, cmd.tau_phi, cmd.tau_theta, cmd.tau_psi, thrusts)
            d.ctrl[:] = thrusts
        mujoco.mj_step(m, d)
        qpos_rows[i] = qpos
    return qpos_rows


def test_all_options_off_is_bit_identical_to_the_original_loop() -> None:
    s = scenario(duration=2.0)
    assert s.sensors is None and s.camera is None
    want = _reference_run(s)
    for compiled in (None, False):  # the compiled loop where it can fly, the Python loop
        res = simmod.simulate(s, compiled=compiled)
        assert res.trace.measured is None and res.trace.plant_wrench_world is None
        assert res.camera is None
        np.testing.assert_array_equal(res.trace.qpos, want)


def test_full_loop_with_nothing_on_equals_the_plain_loop() -> None:
    """The full loop itself adds nothing: perfect sensors give the plain loop's run."""
    s = scenario(duration=1.0)
    plain = simmod.simulate(s)
    perfect = simmod.simulate(scenario("sensors: {}", duration=1.0))
    np.testing.assert_array_equal(plain.trace.qpos, perfect.trace.qpos)
    for a, b in zip(perfect.trace.measured, plain.trace.state, strict=True):
        np.testing.assert_array_equal(a, b)


def test_textures_only_when_a_camera_renders() -> None:
    """A plant without camera: leaves out the textures; the flight is the same to the bit
    (tests/test_camera.py flies one scenario both ways)."""
    plain = build_plant(small_scenario())
    assert plain.model.ntex == 0 and plain.model.nmat >= 1  # the floor keeps its colour
    seen = build_plant(small_scenario("camera: {rate_hz: 10}\n"))
    assert seen.model.ntex == 2
    assert build_plant(small_scenario(), textures=True).model.ntex == 2
    assert build_plant(small_scenario("camera: {rate_hz: 10}\n"), textures=False).model.ntex == 0
