"""Scenario files: YAML -> typed, validated, frozen dataclasses, once, at the boundary.

Every field is documented in docs/scenarios.md and in the JSON Schema that
``mambo-sim schema`` prints (both come from the dataclasses below).  Bad input raises one
``ScenarioError`` naming the file, the line, the field path and what was expected.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from controllers import BUILTIN_CONTROLLERS, PRESETS, UDE_NAMES
from controllers.base import NominalModel
from controllers.gains import Gains
from mambo_sim.errors import ControllerError, ScenarioError
from mambo_sim.files import read_text_bounded
from mambo_sim.plant.sensors import check_scenario as check_sensors
from mambo_sim.resources import find_scenario
from mambo_sim.run.controllers import PLUGIN_TYPE_PATTERN, check_params, check_type, load_factory
from mambo_sim.run.metrics import EXPECTABLE_METRICS, RELATIONS
from mambo_sim.scenario.config import (
    ConfigError,
    did_you_mean,
    from_data,
    json_schema,
    markdown_fields,
    spec,
)

Vec3 = tuple[float, float, float]
_NOMINAL = NominalModel()
MAX_STEPS = 20_000_000  # a run keeps every step in memory: about 4 GB at this size



@dataclass(frozen=True)
class Physics:
    """MuJoCo's step."""

    timestep_s: float = field(
        default=0.001, metadata=spec("physics time step", unit="s", ge=1e-5, le=0.02)
    )
    integrator: Literal["RK4", "implicitfast", "implicit", "Euler"] = field(
        default="RK4", metadata=spec("MuJoCo integrator")
    )


@dataclass(frozen=True)
class Initial:
    """Initial state; the vehicle starts hovering there (no takeoff)."""

    position_m: Vec3 = field(metadata=spec("initial position, in the scenario's frame", unit="m"))
    velocity_mps: Vec3 = field(
        default=(0.0, 0.0, 0.0), metadata=spec("initial velocity, scenario frame", unit="m/s")
    )
    yaw_deg: float = field(default=0.0, metadata=spec("initial yaw, scenario frame", unit="deg"))


@dataclass(frozen=True)
class Waypoint:
    """A position the reference moves to at time ``t_s``."""

    t_s: float = field(metadata=spec("time the waypoint is given", unit="s", ge=0))
    position_m: Vec3 = field(metadata=spec("waypoint position, scenario frame", unit="m"))


@dataclass(frozen=True)
class ReferenceConfig:
    """The position and yaw reference. Before the first waypoint it is the initial position."""

    waypoints: tuple[Waypoint, ...] = field(default=(), metadata=spec("timed waypoints"))
    profile: Literal["step", "min_jerk"] = field(
        default="step",
        metadata=spec("step: jump at t_s (the paper); min_jerk: smooth over transition_s"),
    )
    transition_s: float = field(
        default=2.0, metadata=spec("min_jerk transition time", unit="s", gt=0)
    )
    yaw_deg: float = field(default=0.0, metadata=spec("yaw reference, scenario frame", unit="deg"))


def _gains_config_class() -> type:
    fields = [
        ("preset", str, field(default="calibrated", metadata=spec("gain preset name"))),
    ]
    for f in dataclasses.fields(Gains):
        fields.append(
            (f.name, float | None, field(default=None, metadata=spec(f"override of {f.name}")))
        )
    return dataclasses.make_dataclass(
        "GainsConfig",
        fields,
        frozen=True,
        namespace={"__doc__": "A gain preset plus per-gain overrides (Table I symbols)."},
    )


GainsConfig = _gains_config_class()


@dataclass(frozen=True)
class BoundsConfig:
    """Roll and pitch limits of the bounded design (phi_max, theta_max)."""

    roll_deg: float = field(default=12.0, metadata=spec("phi_max", unit="deg", gt=0, le=90))
    pitch_deg: float = field(default=12.0, metadata=spec("theta_max", unit="deg", gt=0, le=90))
    rate_dps: float | None = field(
        default=None,
        metadata=spec("w_max: bound on |d phi_r/dt| and |d theta_r/dt| (rate_bounded_ude "
                      "only; the others ignore it; null: no rate bound)", unit="deg/s", gt=0),
    )  # fmt: skip
    k_b_min: float = field(
        default=0.05,
        metadata=spec("anti-latch remedy of rate_bounded_ude (only): k_b >= k_b_min, by "
                      "clipping u_xi to u_max sqrt(1 - k_b_min^2) (0: none)", ge=0, le=0.99),
    )  # fmt: skip


@dataclass(frozen=True)
class NominalConfig:
    """The controller's model of the vehicle; the paper's values unless set."""

    mass_kg: float = field(default=_NOMINAL.m_kg, metadata=spec("m", unit="kg", gt=0))
    I_x_kgm2: float = field(default=_NOMINAL.I_x_kgm2, metadata=spec("I_x", unit="kg m^2", gt=0))
    I_y_kgm2: float = field(default=_NOMINAL.I_y_kgm2, metadata=spec("I_y", unit="kg m^2", gt=0))
    I_z_kgm2: float = field(default=_NOMINAL.I_z_kgm2, metadata=spec("I_z", unit="kg m^2", gt=0))
    g_mps2: float = field(default=_NOMINAL.g_mps2, metadata=spec("g", unit="m/s^2", gt=0))

    def model(self) -> NominalModel:
        return NominalModel(self.mass_kg, self.I_x_kgm2, self.I_y_kgm2, self.I_z_kgm2, self.g_mps2)


@dataclass(frozen=True)
class ControllerConfig:
    """Which controller flies, with which gains and bounds."""

    type: str = field(
        default="bounded_ude",
        metadata=spec("a built-in controller (bounded_ude, ude, saturated_ude, "
                      "rate_bounded_ude, pid) or a "
                      "plug-in, package.module:ClassName (docs/api.md)"),
    )  # fmt: skip
    params: dict[str, Any] = field(
        default_factory=dict,
        metadata=spec("keyword arguments of the controller's constructor (pid and plug-ins; "
                      "the UDE designs take gains, bounds, reference_rate, yaw_map instead)"),
    )  # fmt: skip
    gains: GainsConfig = field(default_factory=GainsConfig, metadata=spec("gains"))  # type: ignore[valid-type]
    bounds: BoundsConfig = field(default_factory=BoundsConfig, metadata=spec("angle bounds"))
    nominal: NominalConfig = field(default_factory=NominalConfig, metadata=spec("nominal model"))
    reference_rate: Literal["zero", "closed_form"] = field(
        default="zero",
        metadata=spec(
            "d(phi_r)/dt, d(theta_r)/dt fed to eq (30): zero (all designs), or closed_form "
            "(bounded only: d(u_b)/dt / K from eq 38; docs/reproduction.md shows what it does)"
        ),
    )
    yaw_map: Literal["paper", "rotate"] = field(
        default="paper",
        metadata=spec(
            "paper: eqs (36)-(37) as printed (right at yaw 0 only; unstable past the yaw "
            "limit in docs/reproduction.md); rotate (NOT the paper's design): u_xi in the "
            "yaw-rotated frame first, so the bounds hold on body tilt at any yaw"
        ),
    )

    def __post_init__(self) -> None:
        problem = check_type(self.type)
        if problem is not None:
            raise ConfigError("type", problem)
        if self.type in UDE_NAMES and self.params:
            raise ConfigError("params", f"expected no params for {self.type} (its settings are "
                              "controller.gains, bounds, reference_rate and yaw_map), got "
                              f"{sorted(self.params)}")  # fmt: skip
        if self.gains.preset not in PRESETS:
            raise ConfigError(
                "gains.preset",
                f"expected one of {', '.join(map(repr, PRESETS))}, got {self.gains.preset!r}"
                + did_you_mean(self.gains.preset, PRESETS),
            )
        try:
            self.gains_values()
        except ValueError as exc:  # Gains.check names the field first: "T_xi1 must be > 0"
            name = str(exc).split(" ", 1)[0]
            raise ConfigError(f"gains.{name}", f"expected {str(exc).split(' ', 1)[1]}") from None

    def gains_values(self) -> Gains:
        overrides = {
            f.name: getattr(self.gains, f.name)
            for f in dataclasses.fields(Gains)
            if getattr(self.gains, f.name) is not None
        }
        return dataclasses.replace(PRESETS[self.gains.preset], **overrides)


@dataclass(frozen=True)
class PlantConfig:
    """Changes to the MuJoCo plant; the controller's nominal model does not see them."""

    mass_kg: float | None = field(
        default=None, metadata=spec("vehicle mass (null: the model's 0.073)", unit="kg", gt=0)
    )
    payload_kg: float = field(
        default=0.0, metadata=spec("extra mass at the centre of mass", unit="kg", ge=0)
    )
    inertia_scale: float = field(default=1.0, metadata=spec("factor on I_x, I_y, I_z", gt=0))
    motor_tau_s: float | None = field(
        default=None, metadata=spec("first-order rotor thrust lag (null: none)", unit="s", gt=0)
    )
    gravity_mps2: float | None = field(
        default=None, metadata=spec("plant gravity (null: the model's 9.81)", unit="m/s^2", ge=0)
    )
    # --- plant fidelity (docs/plant.md); the defaults keep the paper's eqs (5)-(10) literal
    inertia_kgm2: Vec3 | None = field(
        default=None,
        metadata=spec("plant I_x, I_y, I_z, body axes (null: the model's); inertia_scale "
                      "multiplies it", unit="kg m^2", gt=0),
    )  # fmt: skip
    arm_length_m: float | None = field(
        default=None,
        metadata=spec("plant centre-to-rotor distance (null: the model's 0.0624); the "
                      "controller's mixer keeps the model's", unit="m", gt=0),
    )  # fmt: skip
    h_F_scale: float = field(
        default=1.0,
        metadata=spec("plant h_F / the flight software's h_F: thrust made per thrust "
                      "commanded", gt=0),
    )  # fmt: skip
    h_M_scale: float = field(
        default=1.0, metadata=spec("plant h_M / the model's h_M (rotor drag torque)", gt=0)
    )
    gyroscopic: bool = field(
        default=False, metadata=spec("propeller gyroscopic torque: the J Omega terms, eqs (5)-(6)")
    )
    body_drag_Ns_per_m: Vec3 = field(
        default=(0.0, 0.0, 0.0),
        metadata=spec("linear body drag D per body axis (forward, side, vertical): "
                      "F = -D v_body", unit="N s/m", ge=0),
    )  # fmt: skip
    rotor_drag_kg_per_rad: Vec3 = field(
        default=(0.0, 0.0, 0.0),
        metadata=spec("rotor (induced / blade-flapping) drag k per body axis: "
                      "F = -k (w1 + w2 + w3 + w4) v_body", unit="N s^2/(m rad)", ge=0),
    )  # fmt: skip
    ground_effect: bool = field(
        default=False, metadata=spec("Cheeseman-Bennett ground effect on each rotor's thrust")
    )
    ground_effect_min_z_over_R: float = field(
        default=0.5,
        metadata=spec("rotor height / rotor radius below which the ground effect stops "
                      "growing (the formula diverges at 0.25)", gt=0.25),
    )  # fmt: skip


@dataclass(frozen=True)
class SensorsConfig:
    """What the controller measures in place of MuJoCo's true state (docs/plant.md)."""

    position_noise_m: float = field(
        default=0.0, metadata=spec("std of the position estimate, per axis", unit="m", ge=0)
    )
    velocity_noise_mps: float = field(
        default=0.0, metadata=spec("std of the velocity estimate, per axis", unit="m/s", ge=0)
    )
    attitude_noise_deg: float = field(
        default=0.0, metadata=spec("std of roll, pitch and yaw", unit="deg", ge=0)
    )
    rate_noise_degps: float = field(
        default=0.0, metadata=spec("std of the gyro's body rates p, q, r", unit="deg/s", ge=0)
    )
    delay_s: float = field(
        default=0.0,
        metadata=spec("delay of every channel, a multiple of the physics step "
                      "(the Mambo's: 0.005)", unit="s", ge=0),
    )  # fmt: skip
    pose_rate_hz: float | None = field(
        default=None,
        metadata=spec("rate of the position and velocity estimate, held between updates "
                      "(null: every physics step)", unit="Hz", ge=0.001),
    )  # fmt: skip
    pose_dropout: float = field(
        default=0.0,
        metadata=spec("probability that a pose update is lost (the last one is held)", ge=0, le=1),
    )
    seed: int | None = field(
        default=None, metadata=spec("own noise seed (null: from the scenario seed)", ge=0)
    )
    position: Literal["truth", "visual"] = field(
        default="truth",
        metadata=spec("x, y, vx, vy the position loop gets: the pose estimate above, or the "
                      "visual odometry of ``vision:`` (docs/vision.md)"),
    )  # fmt: skip


@dataclass(frozen=True)
class CameraConfig:
    """Offscreen images of a model camera, rendered after the run (docs/plant.md)."""

    name: str = field(default="down", metadata=spec("camera name in the model"))
    width_px: int = field(default=160, metadata=spec("image width", unit="px", gt=0))
    height_px: int = field(default=120, metadata=spec("image height", unit="px", gt=0))
    rate_hz: float = field(default=30.0, metadata=spec("frame rate", unit="Hz", gt=0))
    backend: Literal["auto", "egl", "osmesa"] = field(
        default="auto", metadata=spec("OpenGL backend; auto: EGL, then OSMesa")
    )


@dataclass(frozen=True)
class VisionConfig:
    """The down camera as the SLAM sensor, in the loop: images, floor, front end, odometry
    (docs/vision.md).  ``vision: {}`` switches it on with these defaults."""

    camera: str = field(default="down", metadata=spec("camera name in the model"))
    width_px: int = field(
        default=160, metadata=spec("image width (Simulink's Mambo image: 160)", unit="px", ge=32)
    )
    height_px: int = field(
        default=120, metadata=spec("image height (Simulink's Mambo image: 120)", unit="px", ge=32)
    )
    rate_hz: float = field(
        default=30.0, metadata=spec("frame rate (a choice, docs/vision.md)", unit="Hz", gt=0)
    )
    fovy_deg: float | None = field(
        default=None,
        metadata=spec("vertical field of view (null: the model's 60, a choice)", unit="deg",
                      gt=1, le=170),
    )  # fmt: skip
    exposure_s: float = field(
        default=0.02, metadata=spec("exposure time: motion blur over it", unit="s", ge=0, le=0.5)
    )
    max_subframes: int | None = field(
        default=None,
        metadata=spec("cap on blur sub-frames (null: one per physics row of the exposure)",
                      ge=1),
    )  # fmt: skip
    noise_std: float = field(
        default=0.0, metadata=spec("Gaussian sensor noise std, grey levels 0..255", ge=0)
    )
    seed: int | None = field(
        default=None, metadata=spec("own noise seed (null: from the scenario seed)", ge=0)
    )
    backend: Literal["auto", "egl", "osmesa"] = field(
        default="auto", metadata=spec("OpenGL backend; auto: EGL, then OSMesa")
    )
    floor: Literal["texture", "checker", "plain"] = field(
        default="texture",
        metadata=spec("texture: seeded multi-scale noise and marks; checker: the scene's; "
                      "plain: flat grey"),
    )  # fmt: skip
    floor_seed: int = field(default=0, metadata=spec("seed of the floor texture", ge=0))
    floor_size_m: float = field(
        default=60.0, metadata=spec("width of the textured floor square", unit="m", gt=0)
    )
    texture_size_m: float = field(
        default=8.0, metadata=spec("width one texture image covers (it repeats beyond)",
                                   unit="m", gt=0),
    )  # fmt: skip
    texture_px: int = field(
        default=2048, metadata=spec("texture image width", unit="px", ge=64, le=8192)
    )
    features: int = field(default=500, metadata=spec("ORB features per frame", ge=8))
    fast_threshold: int = field(default=10, metadata=spec("ORB FAST threshold", ge=1))
    match_ratio: float = field(
        default=0.8, metadata=spec("Lowe ratio test on Hamming distances", gt=0, le=1)
    )
    ransac_px: float = field(default=3.0, metadata=spec("RANSAC threshold", unit="px", gt=0))
    min_inliers: int = field(
        default=30, metadata=spec("a model needs this many inliers; fewer: lost", ge=4)
    )
    keyframe_inliers: int = field(
        default=100, metadata=spec("take a new keyframe below this many keyframe inliers", ge=4)
    )
    wrong_model_px: float = field(
        default=5.0,
        metadata=spec("an accepted model further than this from the true one (image corners) "
                      "counts as wrong", unit="px", gt=0),
    )  # fmt: skip
    lost_mode: Literal["hold", "dead_reckon"] = field(
        default="hold",
        metadata=spec("position estimate while lost: hold it (velocity 0) or carry on at the "
                      "last velocity"),
    )  # fmt: skip
    velocity_tau_s: float = field(
        default=0.0,
        metadata=spec("low-pass time constant of the visual velocity (0: frame-to-frame "
                      "differences; any lag destabilises the bounded loop, docs/vision.md)",
                      unit="s", ge=0),
    )  # fmt: skip


DisturbanceKind = Literal["force", "torque", "accel_xi", "accel_eta"]
DisturbanceShape = Literal["constant", "step", "ramp", "sine", "gust", "impulse", "random"]


@dataclass(frozen=True)
class Disturbance:
    """One disturbance: a vector times a shape s(t) (docs/scenarios.md gives each shape)."""

    kind: DisturbanceKind = field(
        metadata=spec("force (N), torque (N m), or the paper's d_xi (m/s^2) / d_eta (rad/s^2)")
    )
    vector: Vec3 = field(
        metadata=spec("peak value per axis (impulse: N s or N m s; random: std per axis)")
    )
    shape: DisturbanceShape = field(default="constant", metadata=spec("time shape"))
    frame: Literal["world", "body"] = field(
        default="world",
        metadata=spec("force/torque axes: the scenario's world or body frame; accel_* ignore it"),
    )
    start_s: float = field(default=0.0, metadata=spec("start time", unit="s", ge=0))
    end_s: float | None = field(default=None, metadata=spec("end time (null: never)", unit="s"))
    duration_s: float = field(
        default=1.0, metadata=spec("ramp rise / gust length / impulse width", unit="s", gt=0)
    )
    period_s: float = field(default=1.0, metadata=spec("sine period", unit="s", gt=0))
    phase_deg: float = field(default=0.0, metadata=spec("sine phase", unit="deg"))
    bandwidth_hz: float = field(default=1.0, metadata=spec("random: cut-off", unit="Hz", gt=0))
    seed: int | None = field(
        default=None, metadata=spec("random: own seed (null: scenario seed + index)")
    )

    def __post_init__(self) -> None:
        if self.end_s is not None and self.end_s <= self.start_s:
            raise ConfigError(
                "end_s", f"expected end_s > start_s = {self.start_s}, got {self.end_s}"
            )


@dataclass(frozen=True)
class JudgeConfig:
    """How a flight is judged: when it failed (``Summary.failed``), and the bound metrics'
    tolerance.  The rules are docs/scenarios.md's (Failure)."""

    position_tolerance_m: float = field(
        default=0.05,
        metadata=spec("failed: a waypoint (at the end of its leg) or the final position "
                      "missed by more than this", unit="m", gt=0),
    )  # fmt: skip
    divergence_m: float = field(
        default=5.0,
        metadata=spec("diverged: farther than this from the position reference", unit="m",
                      gt=0),
    )  # fmt: skip
    stop_at_divergence: bool = field(
        default=True, metadata=spec("end the flight at divergence (a runaway costs little)")
    )
    bound_tolerance_deg: float = field(
        default=0.01,
        metadata=spec("time_outside_bound_s counts only angles beyond the bound by more "
                      "than this", unit="deg", ge=0),
    )  # fmt: skip


@dataclass(frozen=True)
class Condition:
    """A limit on one summary metric; lists (waypoint errors) must meet it element-wise."""

    below: float | None = field(default=None, metadata=spec("value must be < this"))
    at_most: float | None = field(default=None, metadata=spec("value must be <= this"))
    above: float | None = field(default=None, metadata=spec("value must be > this"))
    at_least: float | None = field(default=None, metadata=spec("value must be >= this"))
    equals: bool | None = field(default=None, metadata=spec("value must equal this"))

    def __post_init__(self) -> None:
        if all(getattr(self, r) is None for r in RELATIONS):
            raise ValueError("expected at least one of " + ", ".join(RELATIONS))


#: Ensemble rates a scenario's ``ensemble.expect`` may put a condition on.
ENSEMBLE_RATES = ("crash_rate", "failure_rate")
#: The quantiles of a metric an ensemble condition may name (campaigns.ensemble.Quantiles).
QUANTILE_KEYS = ("median", "p05", "p95", "min", "max")


@dataclass(frozen=True)
class EnsembleCondition:
    """An ensemble expectation: on a rate (``crash_rate``, ``failure_rate``) one or more
    relations, decided through its 95 % Wilson interval; on a metric a ``Condition`` on one
    or more of its quantiles over the seeds (docs/scenarios.md, Ensembles)."""

    below: float | None = field(default=None, metadata=spec("rate < this", ge=0, le=1))
    at_most: float | None = field(default=None, metadata=spec("rate <= this", ge=0, le=1))
    above: float | None = field(default=None, metadata=spec("rate > this", ge=0, le=1))
    at_least: float | None = field(default=None, metadata=spec("rate >= this", ge=0, le=1))
    median: Condition | None = field(default=None, metadata=spec("on the median"))
    p05: Condition | None = field(default=None, metadata=spec("on the 5 % quantile"))
    p95: Condition | None = field(default=None, metadata=spec("on the 95 % quantile"))
    min: Condition | None = field(default=None, metadata=spec("on the smallest value"))
    max: Condition | None = field(default=None, metadata=spec("on the largest value"))

    def __post_init__(self) -> None:
        if all(getattr(self, k) is None for k in (*RELATIONS[:4], *QUANTILE_KEYS)):
            raise ValueError("expected a relation (rates) or a quantile: "
                             + ", ".join((*RELATIONS[:4], *QUANTILE_KEYS)))  # fmt: skip


@dataclass(frozen=True)
class JitterConfig:
    """Initial-state perturbations of each seed of an ensemble (standard deviations)."""

    position_m: float = field(default=0.0, metadata=spec("of each position axis", unit="m",
                                                         ge=0, le=10))  # fmt: skip
    velocity_mps: float = field(default=0.0, metadata=spec("of each velocity axis",
                                                           unit="m/s", ge=0, le=10))  # fmt: skip
    yaw_deg: float = field(default=0.0, metadata=spec("of the initial yaw", unit="deg", ge=0,
                                                      le=180))  # fmt: skip


@dataclass(frozen=True)
class EnsembleConfig:
    """The seeds ``check`` flies this scenario on (``run``/``compare``/``check --seeds``
    override them), what varies besides the seed, and what must hold over them."""

    seeds: int | str = field(
        default=10, metadata=spec("N (seeds 0..N-1) or 'A-B' (seeds A..B inclusive)")
    )
    jitter: JitterConfig = field(default_factory=JitterConfig,
                                 metadata=spec("initial-state jitter, per seed"))  # fmt: skip
    expect: dict[str, dict[str, EnsembleCondition]] = field(
        default_factory=dict, metadata=spec("per controller: rate or metric -> condition")
    )


@dataclass(frozen=True)
class Scenario:
    """A whole experiment: what flies, where, under what, and what must hold."""

    name: str = field(metadata=spec("short name; used in recording file names"))
    duration_s: float = field(metadata=spec("simulated time", unit="s", gt=0, le=86400))
    description: str = field(default="", metadata=spec("what the scenario tests"))
    frame: Literal["mujoco", "paper"] = field(
        default="mujoco",
        metadata=spec("frame of every position, velocity, yaw and world vector in the file: "
                      "mujoco (x forward, y left, z up) or paper (NED: x north, y east, z down)"),
    )  # fmt: skip
    physics: Physics = field(default_factory=Physics, metadata=spec("physics step"))
    control_rate_hz: float | None = field(
        default=None,
        metadata=spec(
            "controller rate (null: every physics step); must divide it", unit="Hz", gt=0
        ),
    )
    seed: int = field(default=0, metadata=spec("seed of every random thing", ge=0))
    initial: Initial = field(
        default_factory=lambda: Initial(position_m=(0.0, 0.0, 0.8)),
        metadata=spec("initial state"),
    )
    reference: ReferenceConfig = field(default_factory=ReferenceConfig, metadata=spec("reference"))
    controller: ControllerConfig = field(
        default_factory=ControllerConfig, metadata=spec("controller")
    )
    plant: PlantConfig = field(default_factory=PlantConfig, metadata=spec("plant changes"))
    disturbances: tuple[Disturbance, ...] = field(default=(), metadata=spec("disturbances"))
    sensors: SensorsConfig | None = field(
        default=None, metadata=spec("measured state for the controller (null: the true state)")
    )
    camera: CameraConfig | None = field(
        default=None, metadata=spec("camera images in the result (null: none)")
    )
    vision: VisionConfig | None = field(
        default=None,
        metadata=spec("camera, floor and visual front end in the loop (null: off; {}: defaults)"),
    )
    judge: JudgeConfig = field(
        default_factory=JudgeConfig, metadata=spec("failure rule and bound tolerance")
    )
    ensemble: EnsembleConfig | None = field(
        default=None, metadata=spec("seeds, jitter and expectations over an ensemble (null: "
                                    "one flight)"),
    )  # fmt: skip
    expect: dict[str, dict[str, Condition]] = field(
        default_factory=dict, metadata=spec("per controller: metric -> condition")
    )

    @property
    def control_decimation(self) -> int:
        """Physics steps per control step."""
        if self.control_rate_hz is None:
            return 1
        return round(1.0 / (self.physics.timestep_s * self.control_rate_hz))

    @property
    def n_steps(self) -> int:
        return math.floor(self.duration_s / self.physics.timestep_s + 1e-9)


#: What MuJoCo compiles (its mjMINVAL is 1e-15) and a 1 ms step can resolve, with margin.
MIN_PLANT_MASS_KG = 1e-6
MIN_PLANT_INERTIA_KGM2 = 1e-12
MAX_IMAGE_PX = 4096


def _validate_simulable(s: Scenario) -> None:
    """Values that pass their own field's bounds but not what the simulator can take:
    time scales below the physics step, rates above its rate, a plant MuJoCo refuses."""
    dt = s.physics.timestep_s
    rate = 1.0 / dt
    for i, d in enumerate(s.disturbances):
        here = f"disturbances.{i}"
        if d.shape == "sine" and d.period_s < 2 * dt:
            raise ConfigError(f"{here}.period_s",
                              f"expected at least two physics steps ({2 * dt:g} s), got "
                              f"{d.period_s:g}")  # fmt: skip
        if d.shape in ("ramp", "gust", "impulse") and d.duration_s < dt:
            raise ConfigError(f"{here}.duration_s",
                              f"expected at least one physics step ({dt:g} s), got "
                              f"{d.duration_s:g}")  # fmt: skip
        if d.shape == "random" and d.bandwidth_hz > rate / 2:
            raise ConfigError(f"{here}.bandwidth_hz",
                              f"expected at most half the physics rate ({rate / 2:g} Hz), got "
                              f"{d.bandwidth_hz:g}")  # fmt: skip
    if s.sensors is not None and s.sensors.delay_s > s.duration_s:
        raise ConfigError("sensors.delay_s", f"expected at most duration_s = {s.duration_s:g} s, "
                                             f"got {s.sensors.delay_s:g}")  # fmt: skip
    for name in ("camera", "vision"):  # a frame at most every physics step
        section = getattr(s, name)
        if section is not None and section.rate_hz > rate:
            raise ConfigError(f"{name}.rate_hz", f"expected at most the physics rate "
                                                 f"{rate:g} Hz, got {section.rate_hz:g}")
    if s.camera is not None:
        c = s.camera
        for name in ("width_px", "height_px"):
            if getattr(c, name) > MAX_IMAGE_PX:
                raise ConfigError(f"camera.{name}", f"expected at most {MAX_IMAGE_PX} px, "
                                                    f"got {getattr(c, name)}")  # fmt: skip
    p = s.plant
    mass = (p.mass_kg if p.mass_kg is not None else _NOMINAL.m_kg) + p.payload_kg
    if mass < MIN_PLANT_MASS_KG:
        raise ConfigError("plant.mass_kg", f"expected a plant mass of at least "
                                           f"{MIN_PLANT_MASS_KG:g} kg, got {mass:g}")  # fmt: skip
    given = p.inertia_kgm2 is not None
    base = p.inertia_kgm2 if given else (_NOMINAL.I_x_kgm2, _NOMINAL.I_y_kgm2, _NOMINAL.I_z_kgm2)
    inertia = [v * p.inertia_scale for v in base]
    where = "plant.inertia_kgm2" if given else "plant.inertia_scale"
    if min(inertia) < MIN_PLANT_INERTIA_KGM2:
        raise ConfigError(where, f"expected every principal inertia (times inertia_scale) to "
                                 f"be at least {MIN_PLANT_INERTIA_KGM2:g} kg m^2, got "
                                 f"{min(inertia):g}")  # fmt: skip
    a, b, c = sorted(inertia)
    if a + b < c * (1 - 1e-9):  # what MuJoCo's compiler refuses ("A + B >= C")
        raise ConfigError("plant.inertia_kgm2", f"expected principal inertias that satisfy "
                                                f"A + B >= C, got {list(base)}")  # fmt: skip


def _validate(s: Scenario) -> None:
    """Cross-field checks that no single field can make; raise ``ConfigError``."""
    times = [w.t_s for w in s.reference.waypoints]
    for i, t in enumerate(times):
        if i and t <= times[i - 1]:
            raise ConfigError(
                f"reference.waypoints.{i}.t_s",
                f"expected waypoint times to increase, got {t} after {times[i - 1]}",
            )
        if t >= s.duration_s:
            raise ConfigError(
                f"reference.waypoints.{i}.t_s",
                f"expected a time before the end (duration_s = {s.duration_s}), got {t}",
            )
    if s.control_rate_hz is not None:
        prod = s.physics.timestep_s * s.control_rate_hz  # 0.0 when it underflows (5e-324)
        ratio = 1.0 / prod if prod > 0.0 else math.inf
        if not math.isfinite(ratio) or ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            rate = 1.0 / s.physics.timestep_s
            raise ConfigError(
                "control_rate_hz",
                f"expected a rate that divides the physics rate {rate:g} Hz evenly, "
                f"got {s.control_rate_hz:g}",
            )
    if s.duration_s < s.physics.timestep_s:
        raise ConfigError("duration_s", "expected at least one physics step")
    if s.n_steps > MAX_STEPS:
        raise ConfigError(
            "duration_s",
            f"expected at most {MAX_STEPS} physics steps (duration_s / physics.timestep_s), "
            f"got {s.n_steps}",
        )
    for i, d in enumerate(s.disturbances):
        if d.kind.startswith("accel") and d.frame != "world":
            raise ConfigError(
                f"disturbances.{i}.frame",
                "expected 'world' (accel_xi and accel_eta are the paper's own d terms)",
            )
    _validate_simulable(s)
    try:
        check_sensors(s)
    except ScenarioError as exc:
        raise ConfigError(exc.path or "sensors", exc.message) from None
    if s.sensors is not None and s.sensors.position == "visual" and s.vision is None:
        raise ConfigError(
            "sensors.position",
            "expected 'truth' without a vision: section ('visual' needs the camera and front "
            "end; add vision: {})",
        )
    _check_plugin(s.controller.type, "controller.type", s.controller.params)
    for ctrl, conds in s.expect.items():
        problem = check_type(ctrl)
        if problem is not None:
            raise ConfigError(f"expect.{ctrl}", problem)
        _check_plugin(ctrl, f"expect.{ctrl}",
                      s.controller.params if ctrl == s.controller.type else {})  # fmt: skip
        for metric in conds:
            if metric not in EXPECTABLE_METRICS:
                raise ConfigError(
                    f"expect.{ctrl}.{metric}",
                    "unknown metric" + did_you_mean(metric, EXPECTABLE_METRICS),
                )
    if s.ensemble is not None:
        _validate_ensemble(s)


def _validate_ensemble(s: Scenario) -> None:
    """Seeds that parse; per controller, rates with relations only, metrics with quantiles."""
    from mambo_sim.campaigns.ensemble import parse_seeds
    from mambo_sim.errors import SweepError

    try:
        parse_seeds(s.ensemble.seeds, option="ensemble.seeds")
    except SweepError as exc:
        raise ConfigError("ensemble.seeds", str(exc).split(": ", 1)[-1]) from None
    for ctrl, conds in s.ensemble.expect.items():
        here = f"ensemble.expect.{ctrl}"
        problem = check_type(ctrl)
        if problem is not None:
            raise ConfigError(here, problem)
        _check_plugin(ctrl, here, s.controller.params if ctrl == s.controller.type else {})
        for metric, cond in conds.items():
            given = [k for k in (*RELATIONS[:4], *QUANTILE_KEYS) if getattr(cond, k) is not None]
            if metric in ENSEMBLE_RATES:
                wrong = [k for k in given if k in QUANTILE_KEYS]
                if wrong:
                    raise ConfigError(f"{here}.{metric}.{wrong[0]}",
                                      "a rate takes below, at_most, above or at_least")
            elif metric in EXPECTABLE_METRICS and metric not in ("crashed", "failed"):
                wrong = [k for k in given if k not in QUANTILE_KEYS]
                if wrong:
                    raise ConfigError(f"{here}.{metric}.{wrong[0]}",
                                      "a metric takes a quantile: " + ", ".join(QUANTILE_KEYS)
                                      + " (each a condition, e.g. p95: {below: 0.05})")
            else:
                known = {*ENSEMBLE_RATES, *EXPECTABLE_METRICS} - {"crashed", "failed"}
                raise ConfigError(f"{here}.{metric}", "unknown rate or metric (crashed and "
                                  "failed: crash_rate, failure_rate)" + did_you_mean(metric, known))


def _check_plugin(type_: str, path: str, params: dict) -> None:
    """A plug-in type must import, be a controller and take its params (built-ins: known)."""
    if type_ in BUILTIN_CONTROLLERS:
        return
    try:
        factory = load_factory(type_, where=path)
        if path == "controller.type":
            check_params(factory, type_, params, where="controller.params")
    except ControllerError as exc:
        where = exc.file if exc.file == "controller.params" else path
        raise ConfigError(where, exc.message) from None


# --- loading -------------------------------------------------------------------------------


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that refuses duplicate keys (PyYAML silently keeps the last one)."""


def _construct_mapping(loader: yaml.SafeLoader, node: yaml.MappingNode, deep: bool = False):
    seen: dict[Any, int] = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            hash(key)
        except TypeError:
            raise yaml.constructor.ConstructorError(
                None, None, "mapping keys must be plain scalars", key_node.start_mark
            ) from None
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r} (first on line {seen[key] + 1})",
                key_node.start_mark,
            )  # fmt: skip
        seen[key] = key_node.start_mark.line
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(
    yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping
)
# YAML 1.1 reads 1e6 (no dot) as a string; a number is meant (YAML 1.2 reads it so).
_UniqueKeyLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)

#: At most this many nodes once every alias is expanded, and this deep: a scenario has a
#: few hundred; an alias bomb (a few lines that expand a million-fold) or a nesting that
#: would exhaust the recursion limit is refused before anything walks it.
MAX_YAML_NODES = 100_000
MAX_YAML_DEPTH = 64


def _check_expansion(node: yaml.Node | None) -> None:
    """Refuse self-referencing aliases, nesting past MAX_YAML_DEPTH and more than
    MAX_YAML_NODES nodes after alias expansion (counted without expanding: shared nodes are
    counted once a use, each node's size computed once)."""
    sizes: dict[int, int] = {}
    on_path: set[int] = set()

    def size(n: yaml.Node, depth: int) -> int:
        key = id(n)
        if key in sizes:
            return sizes[key]
        if key in on_path:
            raise ScenarioError(f"an alias refers to its own anchor (line {n.start_mark.line + 1})")
        if depth > MAX_YAML_DEPTH:
            raise ScenarioError(f"expected at most {MAX_YAML_DEPTH} levels of nesting "
                                f"(line {n.start_mark.line + 1})")  # fmt: skip
        on_path.add(key)
        total = 1
        if isinstance(n, yaml.MappingNode):
            for k, v in n.value:
                total += size(k, depth + 1) + size(v, depth + 1)
        elif isinstance(n, yaml.SequenceNode):
            for v in n.value:
                total += size(v, depth + 1)
        on_path.discard(key)
        sizes[key] = total
        if total > MAX_YAML_NODES:
            raise ScenarioError(
                f"expected at most {MAX_YAML_NODES} values once aliases are expanded, got more "
                f"(an alias bomb?)"
            )
        return total

    if node is not None:
        size(node, 0)


def _load_yaml(text: str) -> tuple[yaml.Node | None, Any]:
    """The composed node tree (for line numbers) and the data, parsed once and checked by
    ``_check_expansion`` before anything is built from it.  Raises ``yaml.YAMLError``,
    ``ScenarioError`` (no file named), or ValueError (e.g. an integer of over 4300 digits)."""
    loader = _UniqueKeyLoader(text)
    try:
        node = loader.get_single_node()
        _check_expansion(node)
        data = loader.construct_document(node) if node is not None else None
    finally:
        loader.dispose()
    return node, data


@functools.lru_cache(maxsize=8)
def _parsed(text: str) -> tuple[Any, dict[str, int]]:
    """``_load_yaml(text)``'s data and its line map, kept for the next parse of the same text:
    a sweep parses one text with other overrides for every variant (YAML was 5 ms of the 6 a
    parse).  Callers get the data to read only; ``parse_scenario`` copies it before the
    overrides.  A text that raises is not kept."""
    node, data = _load_yaml(text)
    return data, _line_map(node)


def _line_map(node: yaml.Node | None, prefix: str = "", out: dict | None = None) -> dict[str, int]:
    """Dotted path -> 1-based line of every node in a composed YAML document."""
    out = {} if out is None else out
    if node is None:
        return out
    out.setdefault(prefix, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            path = f"{prefix}.{k.value}" if prefix else str(k.value)
            out[path] = k.start_mark.line + 1
            _line_map(v, path, out)
    elif isinstance(node, yaml.SequenceNode):
        for i, v in enumerate(node.value):
            _line_map(v, f"{prefix}.{i}" if prefix else str(i), out)
    return out


def _line_for(lines: dict[str, int], path: str) -> int | None:
    while True:
        if path in lines:
            return lines[path]
        if "." not in path:
            return lines.get("")
        path = path.rsplit(".", 1)[0]


#: Scenario fields only the UDE designs read (pid and plug-ins never see them).
UDE_ONLY_FIELDS = ("controller.gains", "controller.yaw_map", "controller.reference_rate")


def check_design_settings(paths: Sequence[str], designs: Sequence[str], *, where: str) -> None:
    """``ScenarioError`` for an override path that none of ``designs`` reads (it would be
    silently ignored): the UDE designs' gains, yaw map and reference rate when only pid or
    plug-ins fly.  A scenario *file* may hold them: it serves several designs (compare,
    check), so only what a command line sets is refused."""
    if any(d in UDE_NAMES for d in designs):
        return
    for path in paths:
        for name in UDE_ONLY_FIELDS:
            if path == name or path.startswith(name + "."):
                raise ScenarioError(
                    f"{', '.join(designs)} does not read {name} (only the UDE designs "
                    f"{', '.join(UDE_NAMES)} do), so this would change nothing; a plug-in's "
                    "own settings are controller.params", file=where, path=path)


def controller_overrides(text: str, overrides: Sequence[str], controller: str
                         ) -> tuple[str, ...]:  # fmt: skip
    """``overrides`` that also make ``controller`` the scenario's ``controller.type`` (the
    CLI's ``--controller``; sweep workers get the same list): unchanged when the text and
    overrides name it already, else ``controller.type`` set last and, unless an override
    sets ``controller.params``, the file's params (its own type's) emptied."""
    data, _ = _parsed(text)
    data = copy.deepcopy(data) if isinstance(data, dict) else {}
    try:
        touched = {_apply_override(data, a) for a in overrides}
    except ScenarioError:
        return tuple(overrides)  # parse_scenario reports it
    section = data.get("controller")
    default = ControllerConfig.__dataclass_fields__["type"].default
    if (isinstance(section, dict) and section.get("type", default) == controller) or (
            section is None and controller == default):  # fmt: skip
        return tuple(overrides)
    extra = () if any(_related(p, "controller.params") for p in touched) else (
        "controller.params={}",)  # fmt: skip
    return (*overrides, *extra, f"controller.type={controller}")


def _related(a: str, b: str) -> bool:
    """One dotted path is the other or inside it."""
    return a == b or a.startswith(b + ".") or b.startswith(a + ".")


def _index(part: str) -> bool:
    """A list index: ASCII digits only ('²' and '٣' are digits to str.isdigit)."""
    return part.isascii() and part.isdigit() and len(part) < 10


def _reason(exc: BaseException) -> str:
    if isinstance(exc, RecursionError):
        return "nested too deeply"
    return str(exc).split("\n", 1)[0]


def _apply_override(data: dict, assignment: str) -> str:
    """Apply one ``PATH=VALUE``; return the path. VALUE is YAML (a scalar or a [list])."""
    if "=" not in assignment:
        raise ScenarioError(
            f"expected PATH=VALUE (e.g. controller.bounds.roll_deg=8), got {assignment!r}",
            file="--set",
        )
    path, raw = assignment.split("=", 1)
    path = path.strip()
    if not path or any(not p for p in path.split(".")):
        raise ScenarioError(f"expected a dotted field path, got {path!r}", file="--set")
    try:
        _, value = _load_yaml(raw)
    except yaml.YAMLError as exc:
        problem = getattr(exc, "problem", None) or str(exc).split("\n", 1)[0]
        raise ScenarioError(f"value is not valid YAML: {problem}", file="--set",
                            path=path) from None  # fmt: skip
    except ScenarioError as exc:
        raise ScenarioError(exc.message, file="--set", path=path) from None
    except (ValueError, RecursionError) as exc:
        raise ScenarioError(f"value cannot be read: {_reason(exc)}", file="--set",
                            path=path) from None  # fmt: skip
    node: Any = data
    parts = path.split(".")
    for i, part in enumerate(parts[:-1]):
        here = ".".join(parts[: i + 1])
        if isinstance(node, list):
            if not _index(part) or int(part) >= len(node):
                raise ScenarioError(
                    f"expected a list index below {len(node)}, got {part!r}", file="--set",
                    path=here,
                )  # fmt: skip
            node = node[int(part)]
        elif isinstance(node, dict):
            if node.get(part) is None:
                node[part] = {}
            node = node[part]
        else:
            raise ScenarioError("cannot set a field inside a scalar", file="--set", path=here)
        if not isinstance(node, (dict, list)):
            raise ScenarioError("cannot set a field inside a scalar", file="--set", path=here)
    last = parts[-1]
    if isinstance(node, list):
        if not _index(last) or int(last) >= len(node):
            raise ScenarioError(
                f"expected a list index below {len(node)}, got {last!r}", file="--set", path=path
            )
        node[int(last)] = value
    else:
        node[last] = value
    return path


_SCENARIO_KEYS = frozenset(f.name for f in dataclasses.fields(Scenario))
_FIELD_HINT = "name, duration_s, reference, controller, ...: mambo-sim schema --markdown"


def parse_scenario(
    text: str, *, source: str = "<string>", overrides: Sequence[str] = (),
    controller: str | None = None,
) -> Scenario:
    """Parse and validate scenario YAML text; ``ScenarioError`` on any problem.

    ``controller`` (the CLI's ``--controller``): fly that one instead of ``controller.type``.
    It becomes ``controller.type`` after the overrides, so ``controller.params`` are checked
    against it; when it differs from the type the file and overrides give, the file's
    ``controller.params`` (which belong to that type) are dropped, unless an override set
    them."""
    try:
        data, lines = _parsed(text)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else None
        problem = exc.problem or str(exc)
        raise ScenarioError(f"YAML syntax error: {problem}", file=source, line=line) from None
    except yaml.YAMLError as exc:  # e.g. a NUL byte: the reason, without the position lines
        problem = str(exc).split("\n", 1)[0]
        raise ScenarioError(f"YAML error: {problem}", file=source) from None
    except ScenarioError as exc:
        raise ScenarioError(exc.message, file=source) from None
    except (ValueError, RecursionError) as exc:  # int("1" * 5000), nesting past the stack
        raise ScenarioError(f"cannot be read: {_reason(exc)}", file=source) from None
    if data is None:
        raise ScenarioError("the file is empty; expected a mapping of scenario fields", file=source)
    # A file that is not a scenario at all (a config, a key file, a document): say so and
    # quote nothing of it (its first line or keys may be a secret).
    if not isinstance(data, dict):
        raise ScenarioError(
            f"not a scenario YAML: its top level is a {type(data).__name__}, expected a "
            f"mapping of scenario fields ({_FIELD_HINT})", file=source,
        )  # fmt: skip
    if data and not any(isinstance(k, str) and k in _SCENARIO_KEYS for k in data):
        raise ScenarioError(f"not a scenario YAML: none of its {len(data)} top-level keys is "
                            f"a scenario field ({_FIELD_HINT})", file=source)  # fmt: skip
    if controller is not None:
        overrides = controller_overrides(text, overrides, controller)
    data = copy.deepcopy(data)  # the kept parse stays as it was read
    overridden = {_apply_override(data, a) for a in overrides}
    try:
        scenario = from_data(Scenario, data)
        _validate(scenario)
    except ConfigError as exc:
        if any(_related(exc.path, p) for p in overridden):
            raise ScenarioError(exc.message, file=f"{source} (--set)", path=exc.path) from None
        raise ScenarioError(
            exc.message, file=source, line=_line_for(lines, exc.path), path=exc.path
        ) from None
    return scenario


def load_scenario(path: Path | str, *, overrides: Sequence[str] = (),
                  controller: str | None = None) -> Scenario:  # fmt: skip
    """Read, parse and validate one scenario file (a path, or a shipped scenario's name);
    ``controller``: as ``parse_scenario``'s."""
    path = find_scenario(path)
    try:
        text = read_text_bounded(path, what="YAML scenario")
    except FileNotFoundError:
        raise ScenarioError("file not found", file=str(path)) from None
    except IsADirectoryError:
        raise ScenarioError("is a directory, expected a YAML file", file=str(path)) from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"not UTF-8 text ({exc.reason})", file=str(path)) from None
    except ValueError as exc:  # a FIFO, a device (/dev/zero), a huge file: never read on
        raise ScenarioError(str(exc), file=str(path)) from None
    except OSError as exc:
        raise ScenarioError(f"cannot read: {exc.strerror}", file=str(path)) from None
    return parse_scenario(text, source=str(path), overrides=overrides, controller=controller)


def scenario_schema() -> dict[str, Any]:
    """JSON Schema of the scenario format."""
    schema = json_schema(Scenario)
    schema["title"] = "mambo-sim scenario"
    names = {"anyOf": [{"enum": list(BUILTIN_CONTROLLERS)}, {"pattern": PLUGIN_TYPE_PATTERN}]}
    schema["properties"]["expect"]["propertyNames"] = names
    schema["$defs"]["ControllerConfig"]["properties"]["type"].update(names)
    schema["properties"]["expect"]["additionalProperties"] = {
        "type": "object",
        "propertyNames": {"enum": sorted(EXPECTABLE_METRICS)},
        "additionalProperties": {"$ref": "#/$defs/Condition"},
    }
    return schema


def scenario_field_table() -> str:
    """The Markdown field reference of docs/scenarios.md (``mambo-sim schema --markdown``)."""
    return markdown_fields(Scenario)
