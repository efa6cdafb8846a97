"""Every physical number of the simulated uBot-5 and its impact pendulum, in one place.

The thesis (sec. 3.3.1-3.3.3, 4.4.3, 6.3) gives only a few numbers: 11 DoF, ~19 kg, ~60 cm, 13.1 V
system voltage, 5π/4 rad/s maximum joint speed, DC motors with planetary gearheads, a 3.3 kg
pendulum bob, impact momenta of 5.6, 6.7, 9.9 and (bracing) 14 ± 2 Ns, contact lasting 1/25-2/25 s,
arm response ~50 ms after the IMU detects the impact, 100 Hz sampling and T = 3.5 s.

`SOURCES` at the end of this module is the parameter table: for every field its origin — "thesis",
"class" (the datasheet class of the component, e.g. a 12 V 35-40 mm brushed motor behind a planetary
gearhead), "assumed" (geometry or a design choice the thesis does not give), "identified" or
"numerics" — and the physical range its value must lie in (tested). The few "identified" values were
chosen together by one calibration run against every thesis fact at once
(`varisk_cli.sim.calibration`, ``configs/ubot_calibration.yaml``, ``experiments/ubot_calibration``);
none is tuned for one target alone.

The motor models are consistent DC motors (MuJoCo ``dcmotor``): k_t = k_e = K, no-load speed V/K at
13.1 V, terminal resistance R, gear ratio G (ideal gear; losses as joint damping), rotor inertia
reflected as the joint armature J·G², and a driver current limit. The arm joints' no-load speed is
the thesis' 5π/4 rad/s; the wheel drive's follows from the motor class and the identified gear. The
tyres slip at μ·N (`tyre_friction`); at speed the wheel torque falls with the back-EMF, so the
robot's top speed, not its traction, limits how large an impact the fixed-arm LQR can absorb.

Tasks expose overrides with ``dataclasses.replace`` (``task.params.sim``).

Conventions: SI units; the robot faces +x, +z is up; pitch is the torso's rotation about +y, positive
when leaning forward (the pendulum strikes the back and pitches the robot forward).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

_MAY_BE_ZERO = frozenset({
    "yaw_damping", "joint_damping", "sway_amplitude", "bob_gap", "momentum_spread", "momentum_sd",
    "pitch_noise", "gyro_noise", "accel_noise", "response_delay", "elbow_cable_stiffness",
})


@dataclass(frozen=True)
class UbotParams:
    """Parameters of the uBot-5 simulation (SI units). Frozen: change with ``dataclasses.replace``."""

    # --- integration and control rates ---
    timestep: float = 0.001
    """Physics step (s); assumed. 1 kHz resolves the 40-80 ms pendulum contact."""
    control_substeps: int = 5
    """Physics steps per control tick; assumed: 200 Hz balance and arm control (the real robot streams
    commands at ~500 Hz to 2 kHz joint PIDs, sec. 3.3.1; the joint PD here runs inside MuJoCo at 1 kHz)."""

    # --- geometry and mass (thesis: ~19 kg, ~60 cm) ---
    wheel_radius: float = 0.09
    """Wheel radius (m); assumed."""
    wheel_mass: float = 1.2
    """Mass of one wheel (kg); assumed."""
    wheel_track: float = 0.36
    """Distance between the wheels (m); assumed."""
    base_mass: float = 3.5
    """Lower body (hip, wheel motors, batteries) around the axle (kg); assumed."""
    torso_mass: float = 7.18
    """Upper torso above the trunk-yaw joint (kg); what the 19 kg (sec. 3.3.1) leaves after the other
    bodies, so it follows the identified arm mass."""
    trunk_height: float = 0.06
    """Height of the trunk-yaw joint above the wheel axle (m); assumed."""
    torso_size: tuple[float, float, float] = (0.16, 0.30, 0.36)
    """Torso box depth (x), width (y), height (z) (m), uniform density; assumed."""
    head_mass: float = 1.1
    """Head (kg); assumed."""
    head_radius: float = 0.06
    """Head sphere radius (m), centred 3 cm above the torso top: the robot is ~0.60 m tall; assumed."""
    upper_arm_mass: float = 1.0604
    """One upper arm incl. the shoulder roll/yaw motors (kg): 0.44 × the identified arm mass 2.41 kg
    (range 1.5-2.5 kg for a 4-DoF arm with four motors and gearheads)."""
    forearm_mass: float = 0.8676
    """One forearm incl. the elbow motor and gearhead (kg): 0.36 × the arm mass."""
    hand_mass: float = 0.482
    """One spherical endpoint contact with its mount (kg): 0.20 × the arm mass."""
    upper_arm_length: float = 0.21
    """Shoulder to elbow (m); assumed (the hanging hand clears the floor by ~3 cm)."""
    forearm_length: float = 0.21
    """Elbow to hand centre (m); assumed."""
    arm_initial: tuple[float, ...] = (0.0,) * 8
    """Initial (and held) arm joint angles in `ARM_JOINTS` order (rad); assumed: arms hanging."""
    hand_radius: float = 0.03
    """Spherical endpoint radius (m); assumed."""
    hand_contact_timeconst: float = 0.02
    """MuJoCo solref time constant of the hand-floor contacts (s; damping ratio 1); assumed: MuJoCo's
    default (`MUJOCO_DEFAULT_TIMECONST`)."""

    # --- DC motors (thesis: 13.1 V, 5π/4 rad/s) ---
    supply_voltage: float = 13.1
    """System voltage V (V); thesis sec. 3.3.3."""
    arm_gear: float = 160.0
    """Arm and trunk planetary gear ratio; assumed within the 25-30 mm gearhead class (100-250). Only
    K·G enters the joint dynamics, and K follows from the 5π/4 rad/s no-load speed."""
    arm_motor_resistance: float = 0.502
    """Arm motor terminal resistance (Ω); identified within 0.5-2.0 (12 V 25-35 mm brushed motors);
    stall torque K·G·V/R at the joint, peak mechanical power V²/4R."""
    arm_current_limit: float = 8.0
    """Arm motor driver current limit (A); assumed within 4-10 A (peak current of a driver for this
    motor class): 26.7 N·m at the joint."""
    arm_rotor_inertia: float = 1.0e-6
    """Arm/trunk motor rotor inertia (kg·m²); assumed (a 25 mm brushed motor). Reflected through the
    gear as joint armature J·G²; without it the arm joints are unphysically stiff."""
    wheel_gear: float = 91.7
    """Wheel planetary gear ratio; identified within 50-100 (ratios of 32-42 mm planetary gearheads).
    With the motor's no-load speed it sets the top speed: 690/91.7 = 7.5 rad/s, 0.68 m/s at the rim."""
    wheel_motor_resistance: float = 0.866
    """Wheel motor terminal resistance (Ω); identified within 0.3-2.0 (12 V brushed motors of the 35-40 mm
    class)."""
    wheel_motor_no_load_speed: float = 690.0
    """Wheel motor no-load speed at 13.1 V, motor side (rad/s; 6600 rpm); assumed from the 35-40 mm 12 V
    brushed-motor class (6000-7500 rpm). Sets the motor constant K = V/ω₀ (k_t = k_e)."""
    wheel_rotor_inertia: float = 1.0e-5
    """Wheel motor rotor inertia (kg·m²); assumed from the class (0.7-1.4·10⁻⁵); joint armature J·G²."""
    tyre_friction: float = 0.8
    """Coulomb friction coefficient of the tyre-floor contact; assumed within 0.6-1.0 (rubber on a lab
    floor). Traction is bounded by μ·N as well as by the drive torque."""
    wheel_current_limit: float = 12.0
    """Wheel motor driver current limit (A); assumed: the peak current of a driver for this motor class
    (continuous ratings 3-6 A, peak limits 2-3× that). At low speed the tyres slip before it binds."""
    joint_speed_limit: float = 5.0 * math.pi / 4.0
    """Arm joint no-load speed at 13.1 V (rad/s); thesis sec. 3.3.3. Sets the arm motor constant."""
    arm_kp: float = 60.0
    """Arm joint PD stiffness, joint side (N·m/rad); assumed ("fixed PD controllers", sec. 3.3.3)."""
    arm_kd: float = 2.0
    """Arm joint PD damping, joint side (N·m·s/rad); assumed."""
    retract_kp: float = 8.0
    """Low-gain retraction controller stiffness in power mode (N·m/rad); assumed (sec. 4.4.3)."""
    retract_kd: float = 0.8
    """Low-gain retraction controller damping in power mode (N·m·s/rad); assumed."""
    joint_damping: float = 0.05
    """Passive viscous friction of every arm/trunk joint (N·m·s/rad); assumed."""
    elbow_cable_stiffness: float = 0.0
    """Torsional stiffness of each elbow's steel drive cable, at the joint (N·m/rad). 0, the default of
    every task, models the cable as rigid; `ELBOW_CABLE_STIFFNESS` is the sourced elastic value, which
    `experiments/ubot_bracing/load_paths.py` compares with the rigid cable (the brace's loads differ by
    1-3 N·m). Above 0 the model gets a stretch joint between the drive's pulley and the forearm."""
    elbow_cable_damping: float = 0.1
    """Viscous damping of the elastic elbow cable, at the joint (N·m·s/rad); assumed: structural damping
    of the cable-forearm mode, 2ζ·√(k·I) with ζ ≈ 0.015 at k = 324 N·m/rad, I ≈ 0.034 kg·m²."""

    # --- balance LQR on (pitch, pitch rate, wheel position, wheel velocity) ---
    lqr_q: tuple[float, float, float, float] = (200.0, 5.0, 20.0, 10.0)
    """Diagonal LQR state weights for (pitch, pitch rate, wheel x, wheel ẋ): (200, 5, 20 s, 10 s) with the
    wheel scale s = 1.0 identified within 0.05-1. The impact facts hardly depend on s (fixed-arm falls
    are forward falls at every s in the range); the heavy lift does: with a loose s the no-load LQR
    drives the loaded robot towards a balance point metres away and tips it over on the way (s = 0.104,
    the first calibration's value, stood in 3 of the lift's 11 slow-held poses; s = 1 in all 11).
    `experiments/ubot_calibration/lqr_scale.py` measures both."""
    lqr_r: float = 40.0
    """LQR weight on the per-wheel motor torque (motor side, N·m); assumed."""
    yaw_damping: float = 0.002
    """Differential wheel torque per unit yaw rate (motor N·m per rad/s); assumed (keeps heading)."""

    # --- sensors and the balancing sway (sec. 3.4.2's source of policy-dependent variance) ---
    pitch_noise: float = 0.002
    """IMU pitch noise s.d. (rad); assumed."""
    gyro_noise: float = 0.01
    """IMU pitch-rate noise s.d. (rad/s); assumed."""
    accel_noise: float = 0.05
    """Accelerometer noise s.d. (m/s²); assumed."""
    encoder_resolution: float = 2.0 * math.pi / (2048.0 * 91.7)
    """Wheel angle quantisation (rad): a 2048-count motor encoder behind the wheel gear."""
    sway_amplitude: float = 0.012
    """Amplitude of a slow oscillating IMU pitch bias (rad); assumed. The LQR balances about the biased
    estimate, so the robot sways persistently; its phase at impact is random."""
    sway_frequency: float = 0.7
    """Frequency of the sway (Hz); assumed."""

    # --- impact pendulum (thesis: 3.3 kg, 1/25-2/25 s contact) ---
    bob_mass: float = 3.3
    """Pendulum bob (kg); thesis sec. 3.3.2."""
    bob_radius: float = 0.07
    """Bob sphere radius (m); assumed."""
    pendulum_length: float = 1.2
    """Pivot to bob centre (m); assumed."""
    impact_height: float = 0.407
    """Height of the bob centre at the bottom of its swing (m above the floor); identified within
    0.40-0.50 m (a strike on the 'upper torso', sec. 3.3.2; the torso spans 0.15-0.51 m)."""
    bob_gap: float = 0.01
    """Gap between the hanging bob and the upright torso's back (m); assumed."""
    bob_timeconst: float = 0.02
    """MuJoCo solref time constant of the bob-torso contact (s); calibrated for a 40-80 ms contact."""
    bob_dampratio: float = 0.7
    """MuJoCo solref damping ratio of the bob-torso contact; calibrated."""
    momentum_sd: float = 0.1
    """S.d. of the normal trial-to-trial variation of the bob momentum around its target (Ns); assumed
    small: the thesis' pendulum "varied very little between trials" (sec. 3.4.2)."""
    momentum_spread: float = 0.0
    """Half-width of an additional uniform draw of the momentum (Ns); 0 by default. The thesis' ±0.8 /
    ±1.0 Ns (sec. 3.3.2) is the measurement error of the video estimate, not a trial-to-trial spread;
    the bracing experiment's drop height did vary randomly, 14 ± 2 Ns (sec. 6.3)."""
    catch_delay: float = 0.25
    """After the detected impact the bob is caught (heavily damped) (s); assumed: stands in for the
    operator stopping the pendulum so it does not strike again."""
    catch_damping: float = 30.0
    """Damping of the caught bob's hinge (N·m·s/rad); assumed."""

    # --- impact detection, response, failure (sec. 3.3.2, 3.3.3) ---
    impact_accel_threshold: float = 3.0
    """Forward torso acceleration that signals an impact (m/s²); assumed."""
    response_delay: float = 0.05
    """Arm response starts this long after detection (s); thesis: ~50 ms."""
    fail_pitch: float = 0.45
    """|pitch| beyond which the safety rig would catch the robot: latched failure (rad); assumed. Not
    sensitive: a robot the LQR does not recover falls to the floor (~1.6 rad)."""

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            vals = v if isinstance(v, tuple) else (v,)
            if any(not math.isfinite(x) for x in vals):
                raise ValueError(f"UbotParams.{f.name} must be finite, got {v!r}")
            floor_ok = f.name in _MAY_BE_ZERO
            if f.name != "arm_initial" and any(x < 0 or (x == 0 and not floor_ok) for x in vals):
                raise ValueError(f"UbotParams.{f.name} must be {'>= 0' if floor_ok else '> 0'}, got {v!r}")
        if len(self.arm_initial) != 8:
            raise ValueError(f"UbotParams.arm_initial needs 8 joint angles, got {len(self.arm_initial)}")
        if not isinstance(self.control_substeps, int):
            raise ValueError(f"UbotParams.control_substeps must be an int, got {self.control_substeps!r}")

    @property
    def control_dt(self) -> float:
        """Control period (s)."""
        return self.timestep * self.control_substeps

    @property
    def arm_motorconst(self) -> float:
        """Arm motor constant K (N·m/A = V·s/rad) giving the 5π/4 rad/s joint no-load speed at 13.1 V."""
        return self.supply_voltage / (self.joint_speed_limit * self.arm_gear)

    @property
    def wheel_motorconst(self) -> float:
        """Wheel motor constant K (N·m/A = V·s/rad) from the motor's no-load speed at the supply voltage."""
        return self.supply_voltage / self.wheel_motor_no_load_speed

    @property
    def wheel_no_load_speed(self) -> float:
        """Wheel no-load speed at the supply voltage (rad/s at the wheel): the robot's top speed / r."""
        return self.wheel_motor_no_load_speed / self.wheel_gear


MUJOCO_DEFAULT_TIMECONST = 0.02
"""MuJoCo's default contact solref time constant (s)."""
CABLE_METALLIC_AREA = 2.41e-6
"""Metallic area of the 3/32" 7x19 stainless elbow cable (m²): 133 wires of 0.152 mm (catalog)."""
CABLE_MODULUS = 70e9
"""Effective Young's modulus of 7x19 stainless wire rope on its metallic area (Pa); class range 50-100 GPa
(a stranded rope stretches more than its wire: 9-11 Mpsi quoted for 7x19)."""
CABLE_FREE_LENGTH = 0.15
"""Free length of each cable strand between the drive's pulley and the elbow pulley (m); assumed within
0.10-0.20 (the motor sits in a 0.21 m upper arm)."""
CABLE_PULLEY_RADIUS = 0.012
"""Elbow pulley radius (m): the default of `varisk_cli.sim.damage.DamageParams.pulley_radius` (the cable's
strength as a joint torque) and of the elastic cable's stiffness below."""
ELBOW_CABLE_STIFFNESS = 2.0 * CABLE_MODULUS * CABLE_METALLIC_AREA * CABLE_PULLEY_RADIUS**2 / CABLE_FREE_LENGTH
"""Torsional stiffness of a pre-tensioned closed cable loop at the elbow, k = 2·E·A·r²/L (N·m/rad): both
strands carry the load while neither goes slack. 324 N·m/rad; over the ranges above 170-700."""


@dataclass(frozen=True)
class Source:
    """Where a physical value comes from (the `SOURCES` tables of `UbotParams`, and of `BottleParams`,
    `BraceParams` and `DamageParams` in their modules).

    ``origin``: "thesis" (stated there), "class" (the datasheet class of the component, the range
    being what that class spans), "assumed" (a geometric or design choice the thesis does not give,
    inside a stated physical range where one matters), "identified" (chosen by the joint calibration,
    `varisk_cli.sim.calibration`, inside ``range``) or "numerics" (a solver setting).
    """

    origin: str
    note: str
    range: tuple[float, float] | None = None


#: The parameter table: every `UbotParams` field, its origin, and the range its value must lie in.
#: ``tests/sim/test_params.py`` checks that every field is listed and every value is inside its range.
SOURCES: dict[str, Source] = {
    "timestep": Source("numerics", "1 kHz physics resolves the 40-80 ms bob contact"),
    "control_substeps": Source("numerics", "200 Hz control; the robot streams commands at ~500 Hz (3.3.1)"),
    "wheel_radius": Source("assumed", "wheel of a ~60 cm robot", (0.07, 0.11)),
    "wheel_mass": Source("assumed", "tyre, hub and gearhead output", (0.8, 1.6)),
    "wheel_track": Source("assumed", "torso width", (0.30, 0.42)),
    "base_mass": Source("assumed", "hip, batteries and the two wheel motors", (2.5, 4.5)),
    "torso_mass": Source("identified", "19 kg total (3.3.1) minus the other bodies: follows arm_mass", (6.0, 10.0)),
    "trunk_height": Source("assumed", "trunk-yaw joint above the axle", (0.03, 0.10)),
    "torso_size": Source("assumed", "torso 'roughly similar to an adult human' at ~60 cm total height (3.3.1)"),
    "head_mass": Source("assumed", "pan-tilt camera head", (0.6, 1.6)),
    "head_radius": Source("assumed", "head sphere; total height ~0.60 m (3.3.1)", (0.04, 0.08)),
    "upper_arm_mass": Source("identified", "0.44 × arm_mass (shoulder roll/yaw motors)", (0.6, 1.4)),
    "forearm_mass": Source("identified", "0.36 × arm_mass (elbow motor and gearhead)", (0.4, 1.0)),
    "hand_mass": Source("identified", "0.20 × arm_mass (spherical endpoint and its mount)", (0.2, 0.6)),
    "upper_arm_length": Source("assumed", "hand hangs ~3 cm above the floor", (0.18, 0.24)),
    "forearm_length": Source("assumed", "hand hangs ~3 cm above the floor", (0.18, 0.24)),
    "arm_initial": Source("assumed", "arms hanging; the thesis fixes the initial pose across trials (3.3.2); the "
                          "real robot holds them forward (6.5), which measured no gain in arm authority here "
                          "(experiments/ubot_calibration/arm_pose.py); any pose stands in its rest pose"),
    "hand_radius": Source("assumed", "spherical endpoint contact", (0.02, 0.04)),
    "hand_contact_timeconst": Source("assumed", "hand-floor contact softness", (0.002, 0.02)),
    "supply_voltage": Source("thesis", "13.1 V system voltage (3.3.3)", (13.1, 13.1)),
    "arm_gear": Source("class", "planetary gearhead ratio of a 25-30 mm arm drive", (100.0, 250.0)),
    "arm_motor_resistance": Source("identified", "12 V 25-35 mm brushed motor", (0.5, 2.0)),
    "arm_current_limit": Source("class", "peak current of the arm motor driver", (4.0, 10.0)),
    "arm_rotor_inertia": Source("class", "25 mm brushed motor rotor", (0.5e-6, 2.0e-6)),
    "wheel_gear": Source("identified", "standard 32-42 mm planetary ratios", (50.0, 100.0)),
    "wheel_motor_resistance": Source("identified", "12 V 35-40 mm brushed motor", (0.3, 2.0)),
    "wheel_motor_no_load_speed": Source("class", "12 V 35-40 mm brushed motor, 6000-7500 rpm", (628.0, 785.0)),
    "wheel_rotor_inertia": Source("class", "35-40 mm brushed motor rotor", (0.7e-5, 1.4e-5)),
    "tyre_friction": Source("assumed", "rubber on a lab floor", (0.6, 1.0)),
    "wheel_current_limit": Source("class", "peak current of the wheel motor driver", (8.0, 15.0)),
    "joint_speed_limit": Source("thesis", "5π/4 rad/s maximum joint velocity (3.3.3)", (5 * math.pi / 4, 5 * math.pi / 4)),
    "arm_kp": Source("assumed", "fixed joint PD stiffness (3.3.3)", (20.0, 150.0)),
    "arm_kd": Source("assumed", "fixed joint PD damping (3.3.3)", (0.5, 6.0)),
    "retract_kp": Source("assumed", "'low-gain' retraction controller (4.4.3)", (2.0, 20.0)),
    "retract_kd": Source("assumed", "'low-gain' retraction controller (4.4.3)", (0.2, 2.0)),
    "joint_damping": Source("assumed", "gear and bearing viscous losses", (0.0, 0.2)),
    "elbow_cable_stiffness": Source("class", "0 (rigid) or the elastic cable of ELBOW_CABLE_STIFFNESS", (0.0, 1000.0)),
    "elbow_cable_damping": Source("assumed", "1-7 % of critical damping of the cable-forearm mode", (0.02, 0.5)),
    "lqr_q": Source("identified", "LQR state weights; the wheel x/ẋ weights scale by lqr_wheel_scale ∈ [0.05, 1], "
                    "identified by the impact facts together with the heavy lift's held poses (5.3)"),
    "lqr_r": Source("assumed", "LQR input weight (only Q/R matters)", (1.0, 100.0)),
    "yaw_damping": Source("assumed", "keeps the heading", (0.0, 0.01)),
    "pitch_noise": Source("class", "MEMS IMU attitude noise", (0.0, 0.005)),
    "gyro_noise": Source("class", "MEMS gyro rate noise", (0.0, 0.03)),
    "accel_noise": Source("class", "MEMS accelerometer noise", (0.0, 0.2)),
    "encoder_resolution": Source("class", "2048-count motor encoder behind the wheel gear"),
    "sway_amplitude": Source("assumed", "the 'slight back-and-forth balancing motion' (3.4.2)", (0.0, 0.03)),
    "sway_frequency": Source("assumed", "slow balancing sway", (0.3, 1.5)),
    "bob_mass": Source("thesis", "3.3 kg pendulum mass (3.3.2)", (3.3, 3.3)),
    "bob_radius": Source("assumed", "bob sphere", (0.05, 0.10)),
    "pendulum_length": Source("assumed", "ceiling-mounted pendulum", (1.0, 2.0)),
    "impact_height": Source("identified", "strike on the 'upper torso' (3.3.2)", (0.40, 0.50)),
    "bob_gap": Source("assumed", "bob hangs just behind the torso", (0.0, 0.03)),
    "bob_timeconst": Source("assumed", "contact softness giving a 1/25-2/25 s contact (3.3.2)", (0.005, 0.05)),
    "bob_dampratio": Source("assumed", "contact damping", (0.3, 1.0)),
    "momentum_sd": Source("assumed", "the pendulum 'varied very little between trials' (3.4.2)", (0.0, 0.3)),
    "momentum_spread": Source("assumed", "0 here; bracing varied its drop height: 14 ± 2 Ns (6.3)", (0.0, 2.0)),
    "catch_delay": Source("assumed", "operator stops the bob after the strike", (0.1, 0.5)),
    "catch_damping": Source("assumed", "operator stops the bob after the strike", (5.0, 100.0)),
    "impact_accel_threshold": Source("assumed", "IMU impact detection (3.3.2)", (1.0, 10.0)),
    "response_delay": Source("thesis", "arm responses initiated within ~50 ms (3.3.2)", (0.0, 0.08)),
    "fail_pitch": Source("assumed", "safety-rig catch; a robot the LQR does not recover falls to the floor", (0.3, 0.8)),
}
