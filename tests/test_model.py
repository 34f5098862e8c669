"""Menagerie-style checks of models/mambo.xml and models/scene.xml (real MuJoCo, no mocks).

Expected values are written here from /work/shared/reference/mambo-parameters.md and the
paper (Sec. II, eqs 1-4, Sec. IV-A), never read back from the code under test.
"""

from __future__ import annotations

import math
import warnings
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from mambo_sim.errors import ModelError
from mambo_sim.plant import model as mm

MASS_KG = 0.073  # paper, Sec. IV-A
INERTIA_KGM2 = (5.829e-5, 7.169e-5, 1.0e-4)  # paper I_x, I_y; Simulink I_z (paper misprint)
ARM_M = 0.0624  # Simulink Airframe.d, the paper's l
ROTOR_HEIGHT_M = 0.015876  # Simulink Airframe.h, above the centre of mass
H_F = 4.72e-8  # N/(rad/s)^2
H_M = 1.1393e-10  # N m/(rad/s)^2
W_MIN, W_MAX = 372.03, 2630.67  # rad/s
PROP_J = 1.0209e-7  # kg m^2
# Paper "+" layout in MuJoCo FLU: rotor 1 front, 2 right (-y), 3 back, 4 left (+y).
PLUS_XY = {1: (1.0, 0.0), 2: (0.0, -1.0), 3: (-1.0, 0.0), 4: (0.0, 1.0)}


def _name2id(model: mujoco.MjModel, obj: mujoco.mjtObj, name: str) -> int:
    i = mujoco.mj_name2id(model, obj, name)
    assert i >= 0, f"no {obj.name} named {name!r}"
    return i


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mm.load_model(mm.SCENE_XML)


@pytest.fixture(scope="module")
def body(model: mujoco.MjModel) -> int:
    return _name2id(model, mujoco.mjtObj.mjOBJ_BODY, "mambo")


@pytest.mark.parametrize("path", [mm.SCENE_XML, mm.MAMBO_XML], ids=["scene", "mambo"])
def test_compiles_without_warnings(path) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        spec = mujoco.MjSpec.from_file(str(path))
        spec.compile()
        mujoco.MjModel.from_xml_path(str(path))
    assert [str(w.message) for w in caught] == []


def test_compile_warning_capture_is_not_vacuous() -> None:
    # The mechanism used above does see a compiler warning (example from MuJoCo's own tests).
    xml = """<mujoco><worldbody><flexcomp name="f" type="grid" count="3 3 1"
        spacing=".05 .05 .05" radius=".01" dim="2"/></worldbody></mujoco>"""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        mujoco.MjSpec.from_string(xml).compile()
    assert any("is not rigid" in str(w.message) for w in caught)


def test_mass_and_inertia(model: mujoco.MjModel, body: int) -> None:
    assert model.body_mass[body] == pytest.approx(MASS_KG, rel=1e-12)
    np.testing.assert_allclose(model.body_inertia[body], INERTIA_KGM2, rtol=1e-12, atol=0)
    # Principal axes are the body axes and the centre of mass is the body origin (paper's
    # assumption: gravity centre = geometric centre), so diag(I) is the paper's I_x, I_y, I_z.
    np.testing.assert_array_equal(model.body_ipos[body], [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(model.body_iquat[body], [1.0, 0.0, 0.0, 0.0])
    # Geoms are massless: the vehicle's total mass is the inertial's alone.
    assert mujoco.mj_getTotalmass(model) == pytest.approx(MASS_KG, rel=1e-12)


def test_paper_printed_inertia_is_refused() -> None:
    # The paper prints I_z = 1e-5; it breaks I_x + I_z >= I_y and MuJoCo refuses it.
    spec = mm.load_spec(mm.SCENE_XML)
    spec.body("mambo").inertia = [5.829e-5, 7.169e-5, 1.0e-5]
    with pytest.raises(ModelError, match=r"inertia must satisfy A \+ B >= C"):
        mm.compile_spec(spec)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_in_range_controls_raise_no_warnings(model: mujoco.MjModel, seed: int) -> None:
    rng = np.random.default_rng(seed)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    steps = round(1.0 / model.opt.timestep)
    for _ in range(steps):
        data.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(model, data)
    assert data.time == pytest.approx(1.0)
    assert [data.warning[i].number for i in range(len(data.warning))] == [0] * len(data.warning)
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))


def test_one_free_body(model: mujoco.MjModel, body: int) -> None:
    assert model.nbody == 2  # world + mambo
    assert model.njnt == 1
    assert model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert model.jnt_bodyid[0] == body
    assert model.body_parentid[body] == 0
    assert (model.nq, model.nv, model.nu) == (7, 6, 4)


def test_thrust_sites_in_paper_plus_layout(model: mujoco.MjModel, body: int) -> None:
    assert mm.rotor_constants(model).arm_length == ARM_M
    for k, (ux, uy) in PLUS_XY.items():
        sid = _name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"thrust{k}")
        assert model.site_bodyid[sid] == body
        np.testing.assert_allclose(
            model.site_pos[sid], [ARM_M * ux, ARM_M * uy, ROTOR_HEIGHT_M], rtol=0, atol=1e-15
        )
        # Identity orientation: the site's z axis, along which the rotor pushes, is body up.
        np.testing.assert_array_equal(model.site_quat[sid], [1.0, 0.0, 0.0, 0.0])


def test_rotor_numerics(model: mujoco.MjModel) -> None:
    c = mm.rotor_constants(model)
    assert (c.h_F, c.h_M, c.rotor_speed_min, c.rotor_speed_max) == (H_F, H_M, W_MIN, W_MAX)
    assert c.propeller_inertia == PROP_J


def test_actuators(model: mujoco.MjModel) -> None:
    c = mm.rotor_constants(model)
    for k in range(1, 5):
        aid = _name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"rotor{k}")
        sid = _name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"thrust{k}")
        assert model.actuator_trntype[aid] == mujoco.mjtTrn.mjTRN_SITE
        assert model.actuator_trnid[aid, 0] == sid
        # ctrl is the thrust in N: force = 1 * ctrl, no bias, no activation (no motor lag).
        assert model.actuator_gainprm[aid, 0] == 1.0
        assert model.actuator_biastype[aid] == mujoco.mjtBias.mjBIAS_NONE
        assert model.actuator_dyntype[aid] == mujoco.mjtDyn.mjDYN_NONE
        assert model.actuator_ctrllimited[aid]
        np.testing.assert_allclose(
            model.actuator_ctrlrange[aid],
            [c.h_F * c.rotor_speed_min**2, c.h_F * c.rotor_speed_max**2],
            rtol=1e-12,
            atol=0,
        )
        np.testing.assert_array_equal(model.actuator_gear[aid, :3], [0.0, 0.0, 1.0])
        assert model.actuator_gear[aid, 3] == 0.0 and model.actuator_gear[aid, 4] == 0.0


def test_gear_yaw_sign_follows_eq3(model: mujoco.MjModel) -> None:
    # Eq (3): tau_psi (about z_B, FRD down) = h_M (w2^2 + w4^2 - w1^2 - w3^2), and
    # h_M w_k^2 = (h_M/h_F) f_k.  About MuJoCo's +z (FLU up) the signs flip.
    c = mm.rotor_constants(model)
    ratio = c.h_M / c.h_F
    frd_sign = {1: -1.0, 2: 1.0, 3: -1.0, 4: 1.0}
    for k, s in frd_sign.items():
        aid = _name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"rotor{k}")
        assert model.actuator_gear[aid, 5] == pytest.approx(-s * ratio, rel=1e-12)


def test_hover_keyframe(model: mujoco.MjModel) -> None:
    key = model.key("hover")
    g = float(np.linalg.norm(model.opt.gravity))
    assert g == pytest.approx(9.81, rel=1e-15)
    np.testing.assert_allclose(key.ctrl, [MASS_KG * g / 4] * 4, rtol=1e-12, atol=0)
    np.testing.assert_array_equal(key.qpos[3:], [1.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(key.qvel, np.zeros(6))


def test_hover_keyframe_holds_position(model: mujoco.MjModel) -> None:
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
    start = data.qpos.copy()
    worst = 0.0
    for _ in range(round(5.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
        worst = max(worst, float(np.max(np.abs(data.qpos[:3] - start[:3]))))
    assert worst < 1e-6
    np.testing.assert_allclose(data.qpos[3:], start[3:], rtol=0, atol=1e-9)
    assert data.ncon == 0


def test_down_camera_looks_down(model: mujoco.MjModel, body: int) -> None:
    cid = _name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "down")
    assert model.cam_bodyid[cid] == body
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
    mujoco.mj_forward(model, data)
    axes = data.cam_xmat[cid].reshape(3, 3)  # columns: camera x, y, z in world
    np.testing.assert_allclose(-axes[:, 2], [0.0, 0.0, -1.0], atol=1e-15)  # optical axis
    np.testing.assert_allclose(axes[:, 1], [1.0, 0.0, 0.0], atol=1e-15)  # image up = forward
    assert data.cam_xpos[cid][2] < data.xpos[body][2]  # under the hull


def test_imu_site(model: mujoco.MjModel, body: int) -> None:
    sid = _name2id(model, mujoco.mjtObj.mjOBJ_SITE, "imu")
    assert model.site_bodyid[sid] == body
    np.testing.assert_array_equal(model.site_pos[sid], model.body_ipos[body])


def test_default_classes_visual_and_collision(model: mujoco.MjModel, body: int) -> None:
    spec = mm.load_spec(mm.SCENE_XML)
    assert spec.find_default("visual") is not None
    assert spec.find_default("collision") is not None
    # Class nesting from the MJCF itself: every class under "visual" is a visual class.
    root = ET.parse(mm.MAMBO_XML).getroot()
    visual_el = root.find(".//default[@class='visual']")
    visual_classes = {"visual"} | {e.get("class") for e in visual_el.iter("default")}
    n_visual = n_collision = 0
    for g in spec.geoms:
        gid = model.geom(g.name).id
        if model.geom_bodyid[gid] != body:
            continue
        assert g.mass == 0.0, g.name  # massless (class "mambo")
        cls = g.classname.name
        if cls in visual_classes:
            n_visual += 1
            assert model.geom_group[gid] == 2, g.name
            assert model.geom_contype[gid] == 0 and model.geom_conaffinity[gid] == 0, g.name
        elif cls == "collision":
            n_collision += 1
            assert model.geom_group[gid] == 3, g.name
            assert model.geom_contype[gid] != 0 and model.geom_conaffinity[gid] != 0, g.name
        else:
            pytest.fail(f"geom {g.name!r} is in class {cls!r}, neither visual nor collision")
    assert n_visual >= 1 and n_collision >= 1


def test_collision_box_spans_paper_dimension(model: mujoco.MjModel) -> None:
    # Paper Sec. IV: 18 cm x 18 cm.
    gid = model.geom("hull_collision").id
    assert model.geom_type[gid] == mujoco.mjtGeom.mjGEOM_BOX
    np.testing.assert_allclose(2 * model.geom_size[gid][:2], [0.18, 0.18], rtol=1e-12)


def test_shipped_names_exist(model: mujoco.MjModel) -> None:
    obj = mujoco.mjtObj
    names = [(obj.mjOBJ_BODY, "mambo"), (obj.mjOBJ_CAMERA, "down"), (obj.mjOBJ_SITE, "imu")]
    names += [(obj.mjOBJ_KEY, "hover")]
    names += [(obj.mjOBJ_SITE, f"thrust{k}") for k in range(1, 5)]
    names += [(obj.mjOBJ_ACTUATOR, f"rotor{k}") for k in range(1, 5)]
    names += [(obj.mjOBJ_NUMERIC, n) for n in mm.NUMERIC_NAMES]
    for o, n in names:
        _name2id(model, o, n)
    assert mm.NUMERIC_NAMES == (
        "h_F",
        "h_M",
        "rotor_speed_min",
        "rotor_speed_max",
        "propeller_inertia",
        "arm_length",
    )
    assert mm.actuator_ids(model) == tuple(model.actuator(f"rotor{k}").id for k in range(1, 5))


def test_top_level_element_order() -> None:
    # Menagerie order (with <custom> after <option>); absent elements are skipped.
    order = [
        "compiler",
        "option",
        "size",
        "custom",
        "default",
        "extension",
        "asset",
        "worldbody",
        "contact",
        "equality",
        "tendon",
        "actuator",
        "sensor",
        "keyframe",
    ]
    tags = [el.tag for el in ET.parse(mm.MAMBO_XML).getroot()]
    assert len(tags) == len(set(tags)), tags
    assert all(t in order for t in tags), tags
    assert tags == sorted(tags, key=order.index)


def test_motor_lag_option_is_first_order() -> None:
    # The optional motor lag the simulator applies: dyntype filter (RK4) via MjSpec.
    tau = 0.02
    spec = mm.load_spec(mm.SCENE_XML)
    for act in spec.actuators:
        act.dyntype = mujoco.mjtDyn.mjDYN_FILTER
        act.dynprm[0] = tau
    model = mm.compile_spec(spec)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
    data.act[:] = 0.0
    data.ctrl[:] = 0.2
    worst = 0.0
    for _ in range(200):
        mujoco.mj_step(model, data)
        worst = max(worst, abs(data.act[0] - 0.2 * (1.0 - math.exp(-data.time / tau))))
    assert worst < 1e-8
