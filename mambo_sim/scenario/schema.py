"""The scenario format: its frozen dataclasses, each field's unit and bounds, the JSON Schema.

Every field is documented in docs/scenarios.md and in the JSON Schema that
``mambo-sim schema`` prints (both come from the dataclasses below).  Each dataclass checks
its own fields (``__post_init__``); what spans fields is ``scenario.validation``'s.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Literal

from controllers import BUILTIN_CONTROLLERS, PRESETS, UDE_NAMES
from controllers.base import NominalModel
from controllers.gains import Gains
from mambo_sim.run.controllers import PLUGIN_TYPE_PATTERN, check_type
from mambo_sim.scenario.config import (
    ConfigError,
    did_you_mean,
    json_schema,
    markdown_fields,
    spec,
)
from mambo_sim.scenario.expectable import EXPECTABLE_METRICS, RELATIONS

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
    fields: list[tuple[str, Any, Any]] = [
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
        metadata=spec(
            "w_max: bound on |d phi_r/dt| and |d theta_r/dt| (rate_bounded_ude "
            "only; the others ignore it; null: no rate bound)",
            unit="deg/s",
            gt=0,
        ),
    )
    k_b_min: float = field(
        default=0.05,
        metadata=spec(
            "anti-latch remedy of rate_bounded_ude (only): k_b >= k_b_min, by "
            "clipping u_xi to u_max sqrt(1 - k_b_min^2) (0: none)",
            ge=0,
            le=0.99,
        ),
    )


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
        metadata=spec(
            "a built-in controller (bounded_ude, ude, saturated_ude, "
            "rate_bounded_ude, pid) or a "
            "plug-in, package.module:ClassName (docs/api.md)"
        ),
    )
    params: dict[str, Any] = field(
        default_factory=dict,
        metadata=spec(
            "keyword arguments of the controller's constructor (pid and plug-ins; "
            "the UDE designs take gains, bounds, reference_rate, yaw_map instead)"
        ),
    )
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
            raise ConfigError(
                "params",
                f"expected no params for {self.type} (its settings are "
                "controller.gains, bounds, reference_rate and yaw_map), got "
                f"{sorted(self.params)}",
            )
        gains: Any = self.gains  # a GainsConfig: its class is made at import (mypy sees a type)
        if gains.preset not in PRESETS:
            raise ConfigError(
                "gains.preset",
                f"expected one of {', '.join(map(repr, PRESETS))}, got {gains.preset!r}"
                + did_you_mean(gains.preset, PRESETS),
            )
        try:
            self.gains_values()
        except ValueError as exc:  # Gains.check names the field first: "T_xi1 must be > 0"
            name = str(exc).split(" ", 1)[0]
            raise ConfigError(f"gains.{name}", f"expected {str(exc).split(' ', 1)[1]}") from None

    def gains_values(self) -> Gains:
        gains: Any = self.gains  # a GainsConfig (made at import)
        overrides = {
            f.name: getattr(gains, f.name)
            for f in dataclasses.fields(Gains)
            if getattr(gains, f.name) is not None
        }
        return dataclasses.replace(PRESETS[gains.preset], **overrides)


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
        metadata=spec(
            "plant I_x, I_y, I_z, body axes (null: the model's); inertia_scale multiplies it",
            unit="kg m^2",
            gt=0,
        ),
    )
    arm_length_m: float | None = field(
        default=None,
        metadata=spec(
            "plant centre-to-rotor distance (null: the model's 0.0624); the "
            "controller's mixer keeps the model's",
            unit="m",
            gt=0,
        ),
    )
    h_F_scale: float = field(
        default=1.0,
        metadata=spec(
            "plant h_F / the flight software's h_F: thrust made per thrust commanded", gt=0
        ),
    )
    h_M_scale: float = field(
        default=1.0, metadata=spec("plant h_M / the model's h_M (rotor drag torque)", gt=0)
    )
    gyroscopic: bool = field(
        default=False, metadata=spec("propeller gyroscopic torque: the J Omega terms, eqs (5)-(6)")
    )
    body_drag_Ns_per_m: Vec3 = field(
        default=(0.0, 0.0, 0.0),
        metadata=spec(
            "linear body drag D per body axis (forward, side, vertical): F = -D v_body",
            unit="N s/m",
            ge=0,
        ),
    )
    rotor_drag_kg_per_rad: Vec3 = field(
        default=(0.0, 0.0, 0.0),
        metadata=spec(
            "rotor (induced / blade-flapping) drag k per body axis: "
            "F = -k (w1 + w2 + w3 + w4) v_body",
            unit="N s^2/(m rad)",
            ge=0,
        ),
    )
    ground_effect: bool = field(
        default=False, metadata=spec("Cheeseman-Bennett ground effect on each rotor's thrust")
    )
    ground_effect_min_z_over_R: float = field(
        default=0.5,
        metadata=spec(
            "rotor height / rotor radius below which the ground effect stops "
            "growing (the formula diverges at 0.25)",
            gt=0.25,
        ),
    )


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
        metadata=spec(
            "delay of every channel, a multiple of the physics step (the Mambo's: 0.005)",
            unit="s",
            ge=0,
        ),
    )
    pose_rate_hz: float | None = field(
        default=None,
        metadata=spec(
            "rate of the position and velocity estimate, held between updates "
            "(null: every physics step)",
            unit="Hz",
            ge=0.001,
        ),
    )
    pose_dropout: float = field(
        default=0.0,
        metadata=spec("probability that a pose update is lost (the last one is held)", ge=0, le=1),
    )
    seed: int | None = field(
        default=None, metadata=spec("own noise seed (null: from the scenario seed)", ge=0)
    )
    position: Literal["truth", "visual"] = field(
        default="truth",
        metadata=spec(
            "x, y, vx, vy the position loop gets: the pose estimate above, or the "
            "visual odometry of ``vision:`` (docs/vision.md)"
        ),
    )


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
        metadata=spec(
            "vertical field of view (null: the model's 60, a choice)", unit="deg", gt=1, le=170
        ),
    )
    exposure_s: float = field(
        default=0.02, metadata=spec("exposure time: motion blur over it", unit="s", ge=0, le=0.5)
    )
    max_subframes: int | None = field(
        default=None,
        metadata=spec("cap on blur sub-frames (null: one per physics row of the exposure)", ge=1),
    )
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
        metadata=spec(
            "texture: seeded multi-scale noise and marks; checker: the scene's; plain: flat grey"
        ),
    )
    floor_seed: int = field(default=0, metadata=spec("seed of the floor texture", ge=0))
    floor_size_m: float = field(
        default=60.0, metadata=spec("width of the textured floor square", unit="m", gt=0)
    )
    texture_size_m: float = field(
        default=8.0,
        metadata=spec("width one texture image covers (it repeats beyond)", unit="m", gt=0),
    )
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
        metadata=spec(
            "an accepted model further than this from the true one (image corners) counts as wrong",
            unit="px",
            gt=0,
        ),
    )
    lost_mode: Literal["hold", "dead_reckon"] = field(
        default="hold",
        metadata=spec(
            "position estimate while lost: hold it (velocity 0) or carry on at the last velocity"
        ),
    )
    velocity_tau_s: float = field(
        default=0.0,
        metadata=spec(
            "low-pass time constant of the visual velocity (0: frame-to-frame "
            "differences; any lag destabilises the bounded loop, docs/vision.md)",
            unit="s",
            ge=0,
        ),
    )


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
        metadata=spec(
            "failed: a waypoint (at the end of its leg) or the final position "
            "missed by more than this",
            unit="m",
            gt=0,
        ),
    )
    divergence_m: float = field(
        default=5.0,
        metadata=spec("diverged: farther than this from the position reference", unit="m", gt=0),
    )
    stop_at_divergence: bool = field(
        default=True, metadata=spec("end the flight at divergence (a runaway costs little)")
    )
    bound_tolerance_deg: float = field(
        default=0.01,
        metadata=spec(
            "time_outside_bound_s counts only angles beyond the bound by more than this",
            unit="deg",
            ge=0,
        ),
    )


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
            raise ValueError(
                "expected a relation (rates) or a quantile: "
                + ", ".join((*RELATIONS[:4], *QUANTILE_KEYS))
            )


@dataclass(frozen=True)
class JitterConfig:
    """Initial-state perturbations of each seed of an ensemble (standard deviations)."""

    position_m: float = field(
        default=0.0, metadata=spec("of each position axis", unit="m", ge=0, le=10)
    )
    velocity_mps: float = field(
        default=0.0, metadata=spec("of each velocity axis", unit="m/s", ge=0, le=10)
    )
    yaw_deg: float = field(
        default=0.0, metadata=spec("of the initial yaw", unit="deg", ge=0, le=180)
    )


@dataclass(frozen=True)
class EnsembleConfig:
    """The seeds ``check`` flies this scenario on (``run``/``compare``/``check --seeds``
    override them), what varies besides the seed, and what must hold over them."""

    seeds: int | str = field(
        default=10, metadata=spec("N (seeds 0..N-1) or 'A-B' (seeds A..B inclusive)")
    )
    jitter: JitterConfig = field(
        default_factory=JitterConfig, metadata=spec("initial-state jitter, per seed")
    )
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
        metadata=spec(
            "frame of every position, velocity, yaw and world vector in the file: "
            "mujoco (x forward, y left, z up) or paper (NED: x north, y east, z down)"
        ),
    )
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
        default=None,
        metadata=spec("seeds, jitter and expectations over an ensemble (null: one flight)"),
    )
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
