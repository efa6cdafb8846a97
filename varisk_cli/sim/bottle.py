"""The detergent bottle of the heavy-lifting experiment (thesis 5.3): container, sloshing liquid, loose grasp.

The thesis lifts "a 1 kg, partially-filled laundry detergent bottle" held in "only a simple claw
gripper", so "the bottle moved freely in the hand", and "the heavy liquid sloshes as the bottle
moves". This module holds every number of that bottle (`BottleParams`, with its origin and range in
`SOURCES`, as `varisk_cli.sim.params` does for the robot), the closed-form equivalent mechanical
model of the slosh, and the MJCF that adds the bottle to the uBot-5's right hand (`add_bottle`).

**Container.** An upright circular cylinder of radius R and height H (a 1-1.5 L detergent bottle
is ~10 cm wide and ~24 cm tall) with a thin HDPE shell, filled to depth h = m_L / (ρ π R²).

**Slosh: the pendulum analogue of the first antisymmetric mode** (Abramson, *The Dynamic Behavior
of Liquids in Moving Containers*, NASA SP-106, 1966, ch. 6; Dodge, *The New "Dynamic Behavior of
Liquids in Moving Containers"*, SwRI 2000, sec. 3.2; Ibrahim, *Liquid Sloshing Dynamics*, 2005,
ch. 7). With ξ₁₁ = 1.8412 the first zero of J₁′::

    ω₁² = (g ξ₁₁ / R) · tanh(ξ₁₁ h / R)                                 (natural frequency)
    m₁ / m_L = 2 tanh(ξ₁₁ h / R) / (ξ₁₁ (ξ₁₁² − 1) h / R)              (sloshing mass)
    L₁ = g / ω₁²                                                        (pendulum length)
    h₁ = h/2 − (2R / ξ₁₁) · tanh(ξ₁₁ h / (2R))                          (m₁ above the liquid's centroid)
    m₀ = m_L − m₁,   h₀ = −m₁ h₁ / m₀                                   (rigid part, same centroid)

The sloshing mass hangs on a two-axis (spherical) pendulum whose pivot is L₁ above h₁, so it
swings in both horizontal directions; its hinges carry viscous damping d = 2 ζ m₁ L₁² ω₁, which
gives the mode the damping ratio ζ. Higher modes (m₂/m₁ ≈ 3 %) are left out.

**Damping** of the first mode in a smooth upright cylinder, the boundary-layer formula of
Mikishev & Dorozhkin (1961) / Stephens et al. (NASA TN D-1367, 1962), quoted in Abramson ch. 4 and
Ibrahim sec. 2.6::

    δ = 4.98 ν^½ R^(−3/4) g^(−1/4) · [1 + 0.318/sinh(1.84 h/R) · (1 + (1 − h/R)/cosh(1.84 h/R))],
    ζ = δ / (2π)

with ν the kinematic viscosity. Liquid laundry detergents are 200-800 mPa·s (ν ≈ 2-8·10⁻⁴ m²/s);
the formula is fitted to Galilei numbers of water-like liquids, so at these viscosities it is an
extrapolation (stated in `SOURCES`); water (10⁻⁶ m²/s) gives ζ ≈ 0.3 %.

**Grasp and claw.** The claw is a 1-DoF gripper whose one degree of freedom (closure) stays shut
for the whole episode: the thesis' task starts with the bottle in the hand. Its grip shows only
as the friction on the handle: the handle turns freely in the closed claw about the claw's pitch
axis (a hinge, ``grasp``, with no limit: the bottle hangs like a bucket whatever the arm's angle),
resisted by Coulomb friction ``grip_friction`` = μ·F·r (frictionloss) and a little viscous damping.
Nothing but the bottle's base collides (with the floor, where it starts).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from varisk_cli.sim.params import Source

G = 9.81
#: First zero of the derivative of the Bessel function J₁ (first antisymmetric slosh mode).
XI_11 = 1.8412


@dataclass(frozen=True)
class BottleParams:
    """The bottle, its liquid and the grasp (SI units). Frozen: change with ``dataclasses.replace``."""

    radius: float = 0.05
    """Container radius R (m); assumed: a 1-1.5 L detergent bottle is ~10 cm wide."""
    height: float = 0.24
    """Container height H (m); assumed."""
    shell_mass: float = 0.06
    """Empty HDPE bottle with cap and handle (kg); assumed (40-90 g for this size)."""
    liquid_mass: float = 0.94
    """Liquid (kg): with the shell, the thesis' 1 kg bottle."""
    liquid_density: float = 1030.0
    """Liquid density ρ (kg/m³); class: liquid detergents 1000-1100."""
    kinematic_viscosity: float = 2.0e-4
    """Kinematic viscosity ν (m²/s); class: liquid laundry detergent 200-800 mPa·s at ρ ≈ 1030."""
    handle_offset: float = 0.035
    """Claw pivot (hand centre) above the container's top (m); assumed: the handle's height."""
    grip_friction: float = 0.1
    """Coulomb friction torque of the closed claw on the handle (N·m); assumed: μ ≈ 0.5 (plastic on
    plastic) × ~20 N grip × ~1 cm handle radius."""
    grip_damping: float = 0.01
    """Viscous damping of the handle turning in the claw (N·m·s/rad); assumed."""

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"BottleParams.{f.name} must be finite and > 0, got {v!r}")
        if self.fill_depth >= self.height:
            raise ValueError(f"BottleParams: the liquid ({self.liquid_mass} kg) fills {self.fill_depth:.3f} m, "
                             f"more than the container height {self.height} m")

    # --- the slosh model (module docstring) ---
    @property
    def mass(self) -> float:
        """Total mass (kg)."""
        return self.shell_mass + self.liquid_mass

    @property
    def fill_depth(self) -> float:
        """Liquid depth h (m)."""
        return self.liquid_mass / (self.liquid_density * math.pi * self.radius**2)

    @property
    def fill_fraction(self) -> float:
        """h / H."""
        return self.fill_depth / self.height

    @property
    def slosh_omega(self) -> float:
        """First-mode natural frequency ω₁ (rad/s)."""
        r, h = self.radius, self.fill_depth
        return math.sqrt(G * XI_11 / r * math.tanh(XI_11 * h / r))

    @property
    def slosh_mass(self) -> float:
        """Sloshing mass m₁ (kg)."""
        r, h = self.radius, self.fill_depth
        return self.liquid_mass * 2.0 * math.tanh(XI_11 * h / r) / (XI_11 * (XI_11**2 - 1.0) * h / r)

    @property
    def pendulum_length(self) -> float:
        """L₁ = g / ω₁² (m)."""
        return G / self.slosh_omega**2

    @property
    def slosh_height(self) -> float:
        """h₁: height of m₁ above the liquid's centroid (m)."""
        r, h = self.radius, self.fill_depth
        return h / 2.0 - 2.0 * r / XI_11 * math.tanh(XI_11 * h / (2.0 * r))

    @property
    def rigid_mass(self) -> float:
        """m₀ = m_L − m₁ (kg)."""
        return self.liquid_mass - self.slosh_mass

    @property
    def rigid_height(self) -> float:
        """h₀ = −m₁ h₁ / m₀: the rigid part's height above the liquid's centroid (m)."""
        return -self.slosh_mass * self.slosh_height / self.rigid_mass

    @property
    def damping_ratio(self) -> float:
        """ζ of the first mode from the Stephens / Mikishev-Dorozhkin decrement (module docstring)."""
        r, h = self.radius, self.fill_depth
        x = 1.84 * h / r
        delta = (4.98 * math.sqrt(self.kinematic_viscosity) * r**-0.75 * G**-0.25
                 * (1.0 + 0.318 / math.sinh(x) * (1.0 + (1.0 - h / r) / math.cosh(x))))
        return delta / (2.0 * math.pi)

    @property
    def hinge_damping(self) -> float:
        """Viscous damping of each slosh-pendulum hinge, 2 ζ m₁ L₁² ω₁ (N·m·s/rad)."""
        return 2.0 * self.damping_ratio * self.slosh_mass * self.pendulum_length**2 * self.slosh_omega

    @property
    def centre_below_pivot(self) -> float:
        """Distance from the claw pivot down to the container's centre (m)."""
        return self.handle_offset + self.height / 2.0


#: Every `BottleParams` field, its origin and range; ``tests/sim/test_bottle.py`` checks both.
SOURCES: dict[str, Source] = {
    "radius": Source("assumed", "1-1.5 L detergent bottle, ~10 cm wide", (0.04, 0.07)),
    "height": Source("assumed", "1-1.5 L detergent bottle, 20-30 cm tall", (0.20, 0.30)),
    "shell_mass": Source("class", "empty HDPE bottle of this size with cap", (0.04, 0.09)),
    "liquid_mass": Source("thesis", "a 1 kg partially-filled bottle (5.3), less the shell", (0.9, 0.96)),
    "liquid_density": Source("class", "liquid laundry detergents", (1000.0, 1100.0)),
    "kinematic_viscosity": Source("class", "water 1e-6 to detergent 8e-4 m²/s; above ~1e-4 the Stephens "
                                  "damping formula is extrapolated", (1.0e-6, 8.0e-4)),
    "handle_offset": Source("assumed", "claw on the handle above the cap", (0.02, 0.06)),
    "grip_friction": Source("assumed", "μ 0.3-0.7 × 10-30 N grip × 0.8-1.5 cm handle radius", (0.02, 0.3)),
    "grip_damping": Source("assumed", "viscous part of the handle's turning in the claw", (0.001, 0.05)),
}


def bottle_xml(p: BottleParams, forearm_length: float, *, grasp: bool = True) -> str:
    """MJCF of the claw fingers and the ``bottle`` body, hung ``forearm_length`` below its parent's
    origin: hinge ``grasp`` at the claw pivot (``grasp=False``: the bottle is fixed to the parent),
    the shell, the rigid liquid m₀ and the ``slosh`` pendulum m₁ with hinges ``slosh_x``/``slosh_y``."""
    lf = forearm_length
    r, hc = p.radius, p.centre_below_pivot
    h = p.fill_depth
    liquid_c = -(p.handle_offset + p.height) + h / 2.0  # liquid centroid, pivot frame (z up when hanging)
    pivot_z = liquid_c + p.slosh_height + p.pendulum_length
    d = p.hinge_damping
    joint = (f'<joint name="grasp" axis="0 -1 0" damping="{p.grip_damping:.9g}" '
             f'frictionloss="{p.grip_friction:.9g}" armature="0"/>') if grasp else ""
    return f"""
            <geom name="claw_l" type="box" size="0.008 0.02 0.02" pos="0.02 0 {-lf - 0.02:.6g}" mass="0"
                  rgba="0.2 0.2 0.2 1"/>
            <geom name="claw_r" type="box" size="0.008 0.02 0.02" pos="-0.02 0 {-lf - 0.02:.6g}" mass="0"
                  rgba="0.2 0.2 0.2 1"/>
            <body name="bottle" pos="0 0 {-lf:.6g}">
              {joint}
              <geom name="handle" type="capsule" size="0.008" fromto="0 -0.02 0 0 0.02 0" mass="0"
                    rgba="0.95 0.95 0.95 1"/>
              <geom name="bottle" type="cylinder" size="{r:.9g} {p.height / 2:.9g}" pos="0 0 {-hc:.9g}"
                    mass="{p.shell_mass:.9g}" rgba="0.9 0.5 0.1 0.35"/>
              <geom name="liquid" type="cylinder" size="{0.97 * r:.9g} {h / 2:.9g}" pos="0 0 {liquid_c:.9g}"
                    mass="{p.rigid_mass:.9g}" rgba="0.1 0.3 0.9 0.6"/>
              <site name="bottle" pos="0 0 {-hc:.9g}"/>
              <body name="slosh" pos="0 0 {pivot_z:.9g}">
                <joint name="slosh_x" axis="1 0 0" damping="{d:.9g}" armature="0"/>
                <joint name="slosh_y" axis="0 1 0" damping="{d:.9g}" armature="0"/>
                <inertial pos="0 0 {-p.pendulum_length:.9g}" mass="{p.slosh_mass:.9g}" diaginertia="1e-9 1e-9 1e-9"/>
                <geom name="slosh" type="sphere" size="0.02" pos="0 0 {-p.pendulum_length:.9g}" mass="0"
                      rgba="0.1 0.3 0.9 0.9"/>
              </body>
            </body>"""


def add_bottle(xml: str, p: BottleParams, forearm_length: float) -> str:
    """The uBot-5 MJCF ``xml`` (`varisk_cli.sim.model.ubot_xml`) with the bottle in the right claw.

    Adds `bottle_xml` at the right hand, a floor contact for the bottle's base and the sensors
    ``bottle_pos``/``bottle_vel`` (the container's centre, world frame); removes the pendulum bob's
    strike contact (the lift has no impact; the bob hangs at rest out of the way). Raises if the
    markers it needs are missing (the robot model changed shape).
    """
    marker = f'<site name="r_hand" pos="0 0 {-forearm_length:.6g}"/>'
    strike = '<pair geom1="bob" geom2="torso"'
    for m in (marker, strike, "<contact>", "<sensor>"):
        if m not in xml:
            raise ValueError(f"add_bottle: the robot MJCF has no {m!r}; the model changed shape")
    xml = xml.replace(marker, marker + bottle_xml(p, forearm_length), 1)
    xml = "\n".join(line for line in xml.splitlines() if strike not in line)
    xml = xml.replace("<contact>", '<contact>\n    <pair geom1="floor" geom2="bottle"/>', 1)
    return xml.replace("<sensor>", '<sensor>\n    <framepos name="bottle_pos" objtype="site" objname="bottle"/>'
                       '\n    <framelinvel name="bottle_vel" objtype="site" objname="bottle"/>', 1)


def fixed_bottle_xml(p: BottleParams) -> str:
    """MJCF of the bottle alone, fixed upright to the world (checks of the slosh mode)."""
    return ('<mujoco><compiler angle="radian"/><option timestep="0.0005" integrator="implicitfast"/>'
            '<default><geom contype="0" conaffinity="0"/></default>'
            f'<worldbody>{bottle_xml(p, 0.0, grasp=False)}</worldbody></mujoco>')
