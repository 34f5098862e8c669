"""Where the MJCF files are, and the rotor constants the model carries.

Python never keeps a second copy of a model value: h_F, h_M, the rotor speed range, the
propeller inertia and the arm length are ``<custom><numeric>`` entries of models/mambo.xml.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco

from mambo_sim.errors import ModelError
from mambo_sim.resources import models_dir

MODELS_DIR = models_dir()  # package data when installed from a wheel, else the checkout's
MAMBO_XML = MODELS_DIR / "mambo.xml"
SCENE_XML = MODELS_DIR / "scene.xml"
BODY_NAME = "mambo"
ROTOR_ACTUATORS = ("rotor1", "rotor2", "rotor3", "rotor4")
NUMERIC_NAMES = (
    "h_F",
    "h_M",
    "rotor_speed_min",
    "rotor_speed_max",
    "propeller_inertia",
    "arm_length",
)


@dataclass(frozen=True)
class RotorConstants:
    """Rotor constants read from the model's custom numerics."""

    h_F: float  # N/(rad/s)^2, f_k = h_F w_k^2
    h_M: float  # N m/(rad/s)^2, tau_k = h_M w_k^2
    rotor_speed_min: float  # rad/s
    rotor_speed_max: float  # rad/s
    propeller_inertia: float  # kg m^2, J of eqs (5)-(6)
    arm_length: float  # m, centre to rotor (the paper's l)


def load_spec(path: Path | str = SCENE_XML) -> mujoco.MjSpec:
    """Parse an MJCF file into an editable spec; ``ModelError`` names the file on failure."""
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"{path}: model file not found")
    try:
        return mujoco.MjSpec.from_file(str(path))
    except Exception as exc:  # mujoco raises ValueError with its own parser message
        raise ModelError(f"{path}: {exc}") from exc


def compile_spec(spec: mujoco.MjSpec, *, source: Path | str = SCENE_XML) -> mujoco.MjModel:
    """Compile a spec; ``ModelError`` carries MuJoCo's message (e.g. the inertia inequality)."""
    try:
        return spec.compile()
    except Exception as exc:
        raise ModelError(f"{source}: {exc}") from exc


def load_model(path: Path | str = SCENE_XML) -> mujoco.MjModel:
    """Load and compile an MJCF file as it is."""
    return compile_spec(load_spec(path), source=path)


def rotor_constants(model: mujoco.MjModel) -> RotorConstants:
    """The rotor constants of a compiled model."""
    values = {}
    for name in NUMERIC_NAMES:
        try:
            values[name] = float(model.numeric(name).data[0])
        except KeyError as exc:
            raise ModelError(f"model has no <numeric name={name!r}> in <custom>") from exc
    return RotorConstants(**values)


def body_id(model: mujoco.MjModel) -> int:
    """Id of the vehicle body."""
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, BODY_NAME)
    if bid < 0:
        raise ModelError(f"model has no body named {BODY_NAME!r}")
    return bid


def actuator_ids(model: mujoco.MjModel) -> tuple[int, ...]:
    """Ids of the four rotor actuators, in the paper's rotor order 1..4."""
    ids = []
    for name in ROTOR_ACTUATORS:
        aid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        if aid < 0:
            raise ModelError(f"model has no actuator named {name!r}")
        ids.append(aid)
    return tuple(ids)
