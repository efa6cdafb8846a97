"""Every physical number of the simulated uBot-5 and its impact pendulum, in one place.

The thesis (sec. 3.3.1-3.3.2, 4.4.3) gives only a few numbers: 11 DoF, ~19 kg, ~60 cm, 13.1 V
system voltage, 5π/4 rad/s maximum joint speed, a 3.3 kg pendulum bob, impact momenta of
5.6 ± 0.8, 6.7 ± 1.0, 9.9 ± 0.8 Ns (and 14 Ns in this project's brief), contact lasting 1/25-2/25 s,
arm response ~50 ms after the IMU detects the impact, 100 Hz sampling and T = 3.5 s.
Every other field is an assumption: its comment says so ("assumed"), or that it was tuned by the
calibration study (``experiments/ubot_calibration``, "calibrated") so that a fixed-arm robot
recovers as the thesis reports. Tasks expose overrides with ``dataclasses.replace``.

Conventions: SI units; the robot faces +x, +z is up; pitch is the torso's rotation about +y, positive
when leaning forward (the pendulum strikes the back and pitches the robot forward).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

_MAY_BE_ZERO = frozenset({
    "yaw_damping", "joint_damping", "sway_amplitude", "bob_gap", "momentum_spread",
    "pitch_noise", "gyro_noise", "accel_noise", "response_delay",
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
    torso_mass: float = 8.8
    """Upper torso above the trunk-yaw joint (kg); assumed."""
    trunk_height: float = 0.06
    """Height of the trunk-yaw joint above the wheel axle (m); assumed."""
    torso_size: tuple[float, float, float] = (0.16, 0.30, 0.36)
    """Torso box depth (x), width (y), height (z) (m), uniform density; assumed."""
    head_mass: float = 1.1
    """Head (kg); assumed."""
    head_radius: float = 0.06
    """Head sphere radius (m), centred 3 cm above the torso top: the robot is ~0.60 m tall; assumed."""
    upper_arm_mass: float = 0.9
    """One upper arm incl. shoulder motors (kg); assumed."""
    forearm_mass: float = 0.55
    """One forearm incl. elbow motor (kg); assumed."""
    hand_mass: float = 0.15
    """One spherical hand endpoint (kg); assumed."""
    upper_arm_length: float = 0.20
    """Shoulder to elbow (m); assumed (the hanging hand clears the floor by ~5 cm)."""
    forearm_length: float = 0.20
    """Elbow to hand centre (m); assumed."""
    arm_initial: tuple[float, ...] = (0.0,) * 8
    """Initial (and held) arm joint angles in `ARM_JOINTS` order (rad); assumed: arms hanging."""
    hand_radius: float = 0.03
    """Spherical endpoint radius (m); assumed."""

    # --- DC motors (thesis: 13.1 V, 5π/4 rad/s) ---
    supply_voltage: float = 13.1
    """System voltage V (V); thesis sec. 3.3.3."""
    arm_gear: float = 160.0
    """Arm and trunk gear ratio; assumed."""
    arm_motor_resistance: float = 1.6
    """Arm motor terminal resistance (Ω); assumed."""
    arm_current_limit: float = 4.0
    """Arm motor driver current limit (A); assumed: ~14 N·m at the joint."""
    arm_rotor_inertia: float = 1.0e-6
    """Arm/trunk motor rotor inertia (kg·m²); assumed (a 25 mm brushed motor). Reflected through the
    gear as joint armature J·G²; without it the arm joints are unphysically stiff."""
    wheel_gear: float = 20.0
    """Wheel gear ratio; assumed."""
    wheel_motor_resistance: float = 0.5
    """Wheel motor terminal resistance (Ω); assumed."""
    wheel_no_load_speed: float = 25.0
    """Wheel speed at 13.1 V with no load (rad/s, 2.25 m/s at the rim); assumed."""
    wheel_rotor_inertia: float = 1.0e-5
    """Wheel motor rotor inertia (kg·m²); assumed (a 40 mm brushed motor); joint armature J·G²."""
    wheel_current_limit: float = 3.6
    """Wheel motor driver current limit (A); calibrated: bounds the LQR's wheel torque (3.6 A: 1.9 N·m,
    ~21 N of traction per wheel) so that a fixed-arm robot fails about half the time at 6.7 Ns."""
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

    # --- balance LQR on (pitch, pitch rate, wheel position, wheel velocity) ---
    lqr_q: tuple[float, float, float, float] = (200.0, 5.0, 20.0, 10.0)
    """Diagonal LQR state weights for (pitch, pitch rate, wheel x, wheel ẋ); assumed."""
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
    encoder_resolution: float = 2.0 * math.pi / 40960.0
    """Wheel angle quantisation (rad); assumed: a 2048-count motor encoder behind the 20:1 gear."""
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
    impact_height: float = 0.45
    """Height of the bob centre at the bottom of its swing (m above the floor); assumed."""
    bob_gap: float = 0.01
    """Gap between the hanging bob and the upright torso's back (m); assumed."""
    bob_timeconst: float = 0.02
    """MuJoCo solref time constant of the bob-torso contact (s); calibrated for a 40-80 ms contact."""
    bob_dampratio: float = 0.7
    """MuJoCo solref damping ratio of the bob-torso contact; calibrated."""
    momentum_spread: float = 0.8
    """Half-width of the uniform draw of the momentum around its target (Ns); thesis: ±0.8 Ns."""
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
        """Wheel motor constant K (N·m/A) from the no-load speed at the supply voltage."""
        return self.supply_voltage / (self.wheel_no_load_speed * self.wheel_gear)
