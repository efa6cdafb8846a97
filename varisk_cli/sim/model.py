"""The uBot-5 and its impact pendulum as an MJCF model generated from `UbotParams`.

Bodies: a free-floating ``base`` (hip, wheel axle at its origin) with two sphere ``wheel_l/r``
(differential drive; a sphere on a hinge rolls like a wheel and is the cheapest smooth contact), the
``torso`` on a trunk-yaw hinge, a ``head``, two 4-DoF arms (shoulder pitch, roll, yaw; elbow) ending in
unactuated spherical hands, and the pendulum ``bob`` on a world hinge behind the torso.

Contacts are explicit pairs only: wheels-floor, hands-floor, torso/head-floor (bracing and falls), and
bob-torso (the impact, soft: `UbotParams.bob_timeconst`). Warm-starting of the constraint solver is
disabled so a step depends on the physics state alone: the chunked batch engine and the per-step
reference loop then produce bit-identical trajectories.

Joint sign conventions: positive shoulder pitch / elbow raise the arm forward, positive shoulder roll
moves the arm outward, for both arms (mirrored axes). All eleven joints are driven by MuJoCo
``dcmotor`` actuators (quasi-static DC motor: i = (v − K·ω_m)/R, τ_m = K·i, τ_joint = G·τ_m,
|i| ≤ current limit), see `varisk_cli.sim.motors`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Literal

import mujoco
import numpy as np

from varisk_cli.sim.params import MUJOCO_DEFAULT_TIMECONST, UbotParams

ArmMode = Literal["pd", "power"]

ARM_JOINTS: tuple[str, ...] = (
    "l_shoulder_pitch", "l_shoulder_roll", "l_shoulder_yaw", "l_elbow",
    "r_shoulder_pitch", "r_shoulder_roll", "r_shoulder_yaw", "r_elbow",
)
"""The 8 arm joints, in the column order of every ``(…, 8)`` arm array."""
MOTORS: tuple[str, ...] = ("wheel_l", "wheel_r", "trunk_yaw", *ARM_JOINTS)
"""The 11 DC motors, in the column order of every ``(…, 11)`` motor array (currents, voltages)."""
CABLE_JOINTS: tuple[str, ...] = ("l_elbow_cable", "r_elbow_cable")
"""The elbows' cable-stretch joints (present when `UbotParams.elbow_cable_stiffness` > 0)."""
PULLEY_MASS = 1e-3
"""Mass of the elbow pulley body between the drive and an elastic cable (kg): a numerical placeholder,
negligible against the arm (its rotor inertia is the drive joint's armature)."""
PULLEY_INERTIA = 1e-7


def _arm_xml(side: str, y: float, p: UbotParams) -> str:
    s = 1.0 if side == "l" else -1.0
    la, lf = p.upper_arm_length, p.forearm_length
    cable_open = cable_close = ""
    if p.elbow_cable_stiffness > 0.0:
        # the elbow drive's pulley (the motor side, where the drive's encoder and PD act) and, behind
        # the elastic cable, the forearm link: the cable's stretch is the link's angle past the pulley's
        cable_open = f"""
            <inertial pos="0 0 0" mass="{PULLEY_MASS:.6g}" diaginertia="{PULLEY_INERTIA:.3g} {PULLEY_INERTIA:.3g} {PULLEY_INERTIA:.3g}"/>
            <body name="{side}_forearm_link">
            <joint name="{side}_elbow_cable" axis="0 -1 0" stiffness="{p.elbow_cable_stiffness:.9g}"
                   damping="{p.elbow_cable_damping:.9g}" armature="0"/>"""
        cable_close = """
            </body>"""
    return f"""
        <body name="{side}_upper_arm" pos="0 {y:.6g} {p.torso_size[2] - 0.03:.6g}">
          <joint name="{side}_shoulder_pitch" axis="0 -1 0" range="-3.0 3.0"/>
          <joint name="{side}_shoulder_roll" axis="{s:g} 0 0" range="-0.3 2.8"/>
          <joint name="{side}_shoulder_yaw" axis="0 0 {s:g}" range="-1.6 1.6"/>
          <geom type="capsule" size="0.03" fromto="0 0 0 0 0 {-la:.6g}" mass="{p.upper_arm_mass:.6g}"/>
          <body name="{side}_forearm" pos="0 0 {-la:.6g}">
            <joint name="{side}_elbow" axis="0 -1 0" range="-2.4 2.4"/>{cable_open}
            <geom type="capsule" size="0.025" fromto="0 0 0 0 0 {-lf:.6g}" mass="{p.forearm_mass:.6g}"/>
            <geom name="{side}_hand" type="sphere" size="{p.hand_radius:.6g}" pos="0 0 {-lf:.6g}"
                  mass="{p.hand_mass:.6g}"/>
            <site name="{side}_hand" pos="0 0 {-lf:.6g}"/>{cable_close}
          </body>
        </body>"""


def _motor_xml(joint: str, gear: float, k: float, r: float, i_max: float, inputs: str, controller: str) -> str:
    return (f'<dcmotor name="{joint}" joint="{joint}" gear="{gear:.9g}" motorconst="{k:.9g}" '
            f'resistance="{r:.9g}" saturation="0 {i_max:.9g} 0" input="{inputs}" controller="{controller}"/>')


def bob_pivot(p: UbotParams, pitch0: float = 0.0) -> np.ndarray:
    """World position of the pendulum hinge, shape (3,) (m): the hanging bob rests `bob_gap` (along
    the torso's normal) behind the torso's back at `impact_height`, the robot standing in its balance
    posture, pitched by ``pitch0`` (rad, positive forward) about the wheel axle (see `balance_pitch`)."""
    u = -p.torso_size[0] / 2.0  # the back face, torso frame x
    if pitch0 == 0.0:
        x = u - (p.bob_radius + p.bob_gap)
    else:
        s, c = math.sin(pitch0), math.cos(pitch0)
        w = (p.impact_height - p.wheel_radius + u * s) / c  # torso-frame height of the strike point
        x = u * c + w * s - (p.bob_radius + p.bob_gap) / c
    return np.array([x, 0.0, p.impact_height + p.pendulum_length])


@dataclass(frozen=True)
class RestPose:
    """The robot standing still at t = 0 (`rest_pose`).

    Attributes:
        pitch: θ₀, the balance pitch (rad, positive forward): the centre of mass is over the axle.
        arm_q: (8,) arm joint angles at rest, `ARM_JOINTS` order: `UbotParams.arm_initial` less the
            sag under gravity against the joint PD drivers.
        qpos: (nq,) the whole configuration (bob hanging, base at the height where the wheel
            contacts carry the weight).
    """

    pitch: float
    arm_q: tuple[float, ...]
    qpos: tuple[float, ...]


def _pitch_quat(pitch: float) -> tuple[float, float, float, float]:
    return (math.cos(pitch / 2.0), 0.0, math.sin(pitch / 2.0), 0.0)


@functools.lru_cache(maxsize=16)
def rest_pose(p: UbotParams) -> RestPose:
    """The static equilibrium the robot starts each episode in, with its joint PD drivers holding
    `UbotParams.arm_initial` and the LQR at rest.

    Two conditions, solved together by fixed-point iteration (each converges in a few steps):
    (1) every arm joint's driver torque balances gravity, τ_j(q) = g_j(q, θ) (MuJoCo's actuator
    force against the bias force at zero velocity), so the arms sag below their PD set-points;
    (2) the centre of mass is over the wheel axle: the robot above the axle is rigid for this
    purpose (trunk yaw 0, arms held), so turning it by Δθ about the axle moves its centre of mass
    c = (c_x, c_z) (relative to the axle) to c_x cos Δθ + c_z sin Δθ = 0, Δθ = atan2(−c_x, c_z).
    Arms hanging give no sag and θ₀ = 0; arms held forward lean the robot back.
    """
    m = mujoco.MjModel.from_xml_string(ubot_xml(p, "pd", pitch0=0.0))
    ix = model_index(m)
    d = mujoco.MjData(m)
    ref = np.asarray(p.arm_initial, dtype=float)
    root = int(m.joint("root").qposadr[0])
    # the unknowns: the arm joints and, with an elastic elbow cable, its stretch (whose spring carries
    # the forearm's gravity torque at rest)
    dofs = np.concatenate([ix.arm_v, ix.cable_v]) - ix.qvel  # dof addresses
    adr = np.concatenate([ix.arm_q, ix.cable_q]) - 1  # and qpos addresses (the state vector starts with the time)
    n = adr.size
    base = m.body("base").id
    qpos = m.qpos0.copy()
    qpos[root + 2] += 1.0  # clear of the floor: only gravity, the drivers and the cables act on the arms
    d.ctrl[ix.arm_ctrl[:, 0]] = ref * p.arm_gear

    def residual(q: np.ndarray, pitch: float) -> tuple[np.ndarray, float]:
        qpos[adr] = q
        qpos[root + 3:root + 7] = _pitch_quat(pitch)
        d.qpos[:] = qpos
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        cx, _, cz = d.subtree_com[base] - d.xpos[base]
        return d.qfrc_actuator[dofs] + d.qfrc_passive[dofs] - d.qfrc_bias[dofs], math.atan2(-cx, cz)

    q, pitch = np.concatenate([ref, np.zeros(n - 8)]), 0.0
    torque, turn = residual(q, pitch)
    if np.abs(torque).max() > 1e-12 or abs(turn) > 1e-12:
        eps = 1e-6  # each joint's driver (or cable) stiffness, by a central difference
        stiff = np.empty(n)
        for k in range(n):
            e = np.zeros(n)
            e[k] = eps
            stiff[k] = (residual(q - e, 0.0)[0][k] - residual(q + e, 0.0)[0][k]) / (2.0 * eps)
        for _ in range(200):
            q = q + torque / stiff
            pitch += turn
            torque, turn = residual(q, pitch)
            if np.abs(torque).max() < 1e-10 and abs(turn) < 1e-13:
                break
        else:
            raise ValueError("no rest pose: the arm drivers cannot hold UbotParams.arm_initial against gravity")
    # the bob hangs behind the tilted torso only in the model built for this pitch
    standing = m if pitch == 0.0 else mujoco.MjModel.from_xml_string(ubot_xml(p, "pd", pitch0=pitch))
    return RestPose(pitch, tuple(float(x) for x in q[:8]),
                    tuple(float(x) for x in _standing_qpos(standing, p, q[:8], pitch, q[8:])))


def _standing_qpos(m: mujoco.MjModel, p: UbotParams, arm_q: np.ndarray, pitch: float,
                   stretch: np.ndarray | None = None) -> np.ndarray:
    """qpos with the arms at ``arm_q`` (and the elastic elbow cables at ``stretch``), the base pitched
    by ``pitch`` about the axle and at the height where the soft wheel contacts carry the weight
    (bisection on the vertical acceleration, arm drivers holding `UbotParams.arm_initial`), so an
    episode starts without a drop."""
    d = mujoco.MjData(m)
    ix = model_index(m)
    d.ctrl[ix.arm_ctrl[:, 0]] = np.asarray(p.arm_initial, dtype=float) * p.arm_gear
    qpos = m.qpos0.copy()
    qpos[ix.arm_q - 1] = arm_q  # the state vector's addresses start after the time
    if ix.cable_q.size and stretch is not None and stretch.size:
        qpos[ix.cable_q - 1] = stretch
    root = int(m.joint("root").qposadr[0])
    if pitch != 0.0:
        qpos[root + 3:root + 7] = _pitch_quat(pitch)
    z_adr = root + 2
    return _seat_on_wheels(m, d, qpos, z_adr)


def _seat_on_wheels(m: mujoco.MjModel, d: mujoco.MjData, qpos: np.ndarray, z_adr: int) -> np.ndarray:
    """``qpos`` with the base lowered (up to 1 cm) to where the soft wheel contacts carry the weight:
    bisection on the vertical acceleration, with whatever controls ``d`` holds."""
    lo, hi = qpos[z_adr] - 0.01, qpos[z_adr]
    for _ in range(50):
        qpos[z_adr] = 0.5 * (lo + hi)
        d.qpos[:] = qpos
        mujoco.mj_forward(m, d)
        lo, hi = (qpos[z_adr], hi) if d.qacc[2] > 0.0 else (lo, qpos[z_adr])
    qpos[z_adr] = 0.5 * (lo + hi)
    return qpos


def balance_pitch(p: UbotParams) -> float:
    """θ₀ of `rest_pose`: the pitch the robot stands at and the LQR regulates to (rad)."""
    return rest_pose(p).pitch


def ubot_xml(p: UbotParams, arm_mode: ArmMode = "pd", pitch0: float | None = None) -> str:
    """MJCF text of the robot + pendulum.

    ``arm_mode="pd"``: the arm motors take (position, velocity) set-points, tracked by a PD law in
    torque space inside the motor driver (`arm_kp`, `arm_kd`), with back-EMF and the 13.1 V limit.
    ``arm_mode="power"``: the arm motors take a raw terminal voltage (sec. 4.4.3).
    The trunk always holds its set-point; the wheels take a torque command (LQR, current-controlled
    driver limited by the supply voltage and `wheel_current_limit`). The bob hangs for the balance
    posture ``pitch0`` (default: `balance_pitch`).
    """
    r = p.wheel_radius
    dx, wy, hz = p.torso_size
    v = p.supply_voltage
    g_a, k_a, g_w, k_w = p.arm_gear, p.arm_motorconst, p.wheel_gear, p.wheel_motorconst
    kp_m, kd_m = p.arm_kp / g_a**2, p.arm_kd / g_a**2
    pd_ctrl = f"{kp_m:.9g} 0 {kd_m:.9g} 0 0 {v:.9g}"
    arm_inputs, arm_ctrl = ("pos vel", pd_ctrl) if arm_mode == "pd" else ("voltage", "0 0 0 0 0 0")
    motors = [
        _motor_xml(w, g_w, k_w, p.wheel_motor_resistance, p.wheel_current_limit, "ff", f"0 0 0 0 0 {v:.9g}")
        for w in ("wheel_l", "wheel_r")
    ]
    motors.append(_motor_xml("trunk_yaw", g_a, k_a, p.arm_motor_resistance, p.arm_current_limit, "pos vel",
                             pd_ctrl))
    motors += [_motor_xml(j, g_a, k_a, p.arm_motor_resistance, p.arm_current_limit, arm_inputs, arm_ctrl)
               for j in ARM_JOINTS]
    sensors = "\n    ".join(
        [f'<actuatorfrc name="frc_{m}" actuator="{m}"/>' for m in MOTORS]
        + [f'<actuatorvel name="vel_{m}" actuator="{m}"/>' for m in MOTORS]
    )
    pivot = bob_pivot(p, balance_pitch(p) if pitch0 is None else pitch0)
    wheel_armature = p.wheel_rotor_inertia * p.wheel_gear**2
    shoulder_y = wy / 2.0 + 0.04
    ts, td = p.bob_timeconst, p.bob_dampratio
    mu = p.tyre_friction
    # MuJoCo's default contact solref is (0.02 s, 1): written out only when it differs, so the default
    # model's MJCF (and its hash in the runs' provenance) stays what it was
    hand_solref = ("" if p.hand_contact_timeconst == MUJOCO_DEFAULT_TIMECONST
                   else f' solref="{p.hand_contact_timeconst:.9g} 1"')
    return f"""<mujoco model="ubot5">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{p.timestep:.9g}" integrator="implicitfast">
    <flag warmstart="disable"/>
  </option>
  <default>
    <joint damping="{p.joint_damping:.9g}" armature="{p.arm_rotor_inertia * p.arm_gear**2:.9g}"/>
    <geom contype="0" conaffinity="0" friction="1 0.01 0.001"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05"/>
    <body name="base" pos="0 0 {r:.9g}">
      <freejoint name="root"/>
      <geom name="base" type="box" size="0.07 0.13 0.05" pos="0 0 0.02" mass="{p.base_mass:.9g}"/>
      <body name="wheel_l" pos="0 {p.wheel_track / 2:.9g} 0">
        <joint name="wheel_l" axis="0 1 0" damping="0" armature="{wheel_armature:.9g}"/>
        <geom name="wheel_l" type="sphere" size="{r:.9g}" mass="{p.wheel_mass:.9g}" friction="{mu:.9g} 0.01 0.001"/>
      </body>
      <body name="wheel_r" pos="0 {-p.wheel_track / 2:.9g} 0">
        <joint name="wheel_r" axis="0 1 0" damping="0" armature="{wheel_armature:.9g}"/>
        <geom name="wheel_r" type="sphere" size="{r:.9g}" mass="{p.wheel_mass:.9g}" friction="{mu:.9g} 0.01 0.001"/>
      </body>
      <body name="torso" pos="0 0 {p.trunk_height:.9g}">
        <joint name="trunk_yaw" axis="0 0 1" range="-1.5 1.5"/>
        <geom name="torso" type="box" size="{dx / 2:.9g} {wy / 2:.9g} {hz / 2:.9g}" pos="0 0 {hz / 2:.9g}"
              mass="{p.torso_mass:.9g}"/>
        <geom name="head" type="sphere" size="{p.head_radius:.9g}" pos="0 0 {hz + 0.03:.9g}"
              mass="{p.head_mass:.9g}"/>
        <site name="imu" pos="0 0 {hz / 2:.9g}"/>
        {_arm_xml("l", shoulder_y, p)}
        {_arm_xml("r", -shoulder_y, p)}
      </body>
    </body>
    <body name="bob" pos="{pivot[0]:.9g} 0 {pivot[2]:.9g}">
      <joint name="bob_hinge" axis="0 1 0" damping="0" armature="0"/>
      <geom name="bob" type="sphere" size="{p.bob_radius:.9g}" pos="0 0 {-p.pendulum_length:.9g}"
            mass="{p.bob_mass:.9g}"/>
    </body>
  </worldbody>
  <contact>
    <pair geom1="floor" geom2="wheel_l"/>
    <pair geom1="floor" geom2="wheel_r"/>
    <pair geom1="floor" geom2="l_hand"{hand_solref}/>
    <pair geom1="floor" geom2="r_hand"{hand_solref}/>
    <pair geom1="floor" geom2="torso"/>
    <pair geom1="floor" geom2="head"/>
    <pair geom1="bob" geom2="torso" condim="1" solref="{ts:.9g} {td:.9g}"/>
  </contact>
  <actuator>
    {chr(10).join("    " + m for m in motors).strip()}
    <motor name="bob_catch" joint="bob_hinge"/>
  </actuator>
  <sensor>
    <framequat name="imu_quat" objtype="site" objname="imu"/>
    <gyro name="imu_gyro" site="imu"/>
    <accelerometer name="imu_acc" site="imu"/>
    {sensors}
  </sensor>
</mujoco>
"""


@dataclass(frozen=True)
class UbotIndex:
    """Addresses into the FULLPHYSICS state vector, ``ctrl`` and ``sensordata`` of a compiled model.

    State layout (``mj_stateSize(m, mjSTATE_FULLPHYSICS)``): [time, qpos (nq), qvel (nv), ...].
    """

    nstate: int
    nu: int
    qpos: int
    qvel: int
    base_quat: int
    wheel_q: np.ndarray
    wheel_v: np.ndarray
    arm_q: np.ndarray
    arm_v: np.ndarray
    trunk_q: int
    bob_q: int
    bob_v: int
    wheel_ctrl: np.ndarray
    trunk_ctrl: np.ndarray
    arm_ctrl: np.ndarray
    bob_ctrl: int
    quat_sensor: int
    gyro_sensor: int
    acc_sensor: int
    frc_sensor: np.ndarray
    vel_sensor: np.ndarray
    motorconst: np.ndarray
    resistance: np.ndarray
    cable_q: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    """State addresses of the elbow cables' stretch (l, r); empty for a rigid cable."""
    cable_v: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))


def model_index(m: mujoco.MjModel) -> UbotIndex:
    """Named addresses for a model built by `build_model`."""
    nq = m.nq
    q0, v0 = 1, 1 + nq

    def jq(name: str) -> int:
        return q0 + int(m.joint(name).qposadr[0])

    def jv(name: str) -> int:
        return v0 + int(m.joint(name).dofadr[0])

    def ca(name: str) -> np.ndarray:
        i = m.actuator(name).id
        return np.arange(int(m.actuator_ctrladr[i]), int(m.actuator_ctrladr[i] + m.actuator_ctrlnum[i]))

    def sa(name: str) -> int:
        return int(m.sensor(name).adr[0])

    motor_ids = [m.actuator(n).id for n in MOTORS]
    elastic = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, CABLE_JOINTS[0]) >= 0
    return UbotIndex(
        nstate=mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS),
        nu=mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_CTRL),
        qpos=q0,
        qvel=v0,
        base_quat=jq("root") + 3,
        wheel_q=np.array([jq("wheel_l"), jq("wheel_r")]),
        wheel_v=np.array([jv("wheel_l"), jv("wheel_r")]),
        arm_q=np.array([jq(j) for j in ARM_JOINTS]),
        arm_v=np.array([jv(j) for j in ARM_JOINTS]),
        trunk_q=jq("trunk_yaw"),
        bob_q=jq("bob_hinge"),
        bob_v=jv("bob_hinge"),
        wheel_ctrl=np.array([ca("wheel_l")[0], ca("wheel_r")[0]]),
        trunk_ctrl=ca("trunk_yaw"),
        arm_ctrl=np.stack([ca(j) for j in ARM_JOINTS]),
        bob_ctrl=int(ca("bob_catch")[0]),
        quat_sensor=sa("imu_quat"),
        gyro_sensor=sa("imu_gyro"),
        acc_sensor=sa("imu_acc"),
        frc_sensor=np.array([sa(f"frc_{n}") for n in MOTORS]),
        vel_sensor=np.array([sa(f"vel_{n}") for n in MOTORS]),
        motorconst=np.array([m.actuator_gainprm[i, 1] for i in motor_ids]),
        resistance=np.array([m.actuator_gainprm[i, 0] for i in motor_ids]),
        cable_q=np.array([jq(j) for j in CABLE_JOINTS] if elastic else [], dtype=int),
        cable_v=np.array([jv(j) for j in CABLE_JOINTS] if elastic else [], dtype=int),
    )


def release_angle(p: UbotParams, momentum: float) -> float:
    """Bob hinge angle (rad, positive = behind the robot) from which a release at rest reaches the torso
    with linear momentum ``momentum`` (Ns): energy conservation, v² = 2gL(cos θ_c − cos θ_0), where
    θ_c ≈ 0 is the angle at first contact. Raises if the momentum needs more than a horizontal release."""
    if momentum <= 0.0:
        return 0.0
    v = momentum / p.bob_mass
    c = 1.0 - v * v / (2.0 * 9.81 * p.pendulum_length)
    if c <= 0.0:
        raise ValueError(f"impact momentum {momentum} Ns needs a release beyond horizontal; "
                         f"increase UbotParams.pendulum_length")
    return math.acos(c)


@functools.lru_cache(maxsize=16)
def build_model(p: UbotParams, arm_mode: ArmMode = "pd") -> mujoco.MjModel:
    """Compile the model (cached per parameter set and arm mode; treat the result as read-only)."""
    if arm_mode not in ("pd", "power"):
        raise ValueError(f"arm_mode must be 'pd' or 'power', got {arm_mode!r}")
    return mujoco.MjModel.from_xml_string(ubot_xml(p, arm_mode))


def upright_qpos(m: mujoco.MjModel, p: UbotParams) -> np.ndarray:
    """qpos (nq,) of the robot at rest (`rest_pose`): balance pitch, arms sagged from
    `UbotParams.arm_initial`, bob hanging, wheels carrying the weight. ``m`` may be either arm mode
    (both have the same bodies and joints)."""
    qpos = np.array(rest_pose(p).qpos)
    if qpos.shape != (m.nq,):
        raise ValueError(f"model has nq={m.nq}, the rest pose {qpos.size}: build the model from the same UbotParams")
    return qpos


def upright_unpowered_qpos(m: mujoco.MjModel, p: UbotParams) -> np.ndarray:
    """qpos (nq,) with the base upright (pitch 0), the arms exactly at `UbotParams.arm_initial` and the
    base at the height where the wheel contacts carry the weight with every motor unpowered. Unless
    the arms hang this is not an equilibrium; the heavy lift (`varisk_cli.sim.lift`) settles from it
    and designs its LQR about it. ``m`` may hold more joints than the robot's (e.g. a bottle)."""
    d = mujoco.MjData(m)
    qpos = m.qpos0.copy()
    for name, angle in zip(ARM_JOINTS, p.arm_initial, strict=True):
        qpos[m.joint(name).qposadr[0]] = angle
    z_adr = int(m.joint("root").qposadr[0]) + 2
    return _seat_on_wheels(m, d, qpos, z_adr)


def initial_state(m: mujoco.MjModel, p: UbotParams, bob_angle: float | np.ndarray) -> np.ndarray:
    """FULLPHYSICS state at t = 0: `upright_qpos` at rest with the bob held at ``bob_angle`` (rad,
    positive behind the robot). A scalar angle gives shape (nstate,), an array (B,) gives (B, nstate)."""
    angles = np.atleast_1d(np.asarray(bob_angle, dtype=float))
    d = mujoco.MjData(m)
    qpos = upright_qpos(m, p)
    bob = int(m.joint("bob_hinge").qposadr[0])
    out = np.empty((angles.size, mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS)))
    for i, angle in enumerate(angles):
        d.qpos[:] = qpos
        d.qpos[bob] = angle
        mujoco.mj_forward(m, d)
        mujoco.mj_getState(m, d, out[i], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    return out if np.ndim(bob_angle) else out[0]
