"""The airframe: Table I of the paper as one frozen dataclass, and what follows from it.

Every number of the plant lives here once. The MJCF model, the mixer, the gyroscopic term and
the reference ODE all read it from an :class:`Airframe`, so ``dataclasses.replace(Airframe(),
mass=1.5)`` is a different quadcopter everywhere at once.

Frames and numbering (docs/physics.md has the picture): body x forward, y left, z up. Rotor i
sits at azimuth ``phi_i`` in the body xy plane, counted counter-clockwise from +x:

* ``layout='x'``: phi_i = 45 deg + (i - 1) * 90 deg (1 front-left, 2 rear-left, 3 rear-right,
  4 front-right);
* ``layout='+'``: phi_i = (i - 1) * 90 deg (1 front, 2 left, 3 rear, 4 right).

Spin: ``Airframe.spin`` gives s_i, +1 for a rotor turning counter-clockwise seen from above
(+z), -1 clockwise. Table I's rotors 1 and 3 turn counter-clockwise, ``s = (+1, -1, +1, -1)``;
a Crazyflie's propellers are the mirror image, ``(-1, +1, -1, +1)`` (its motor M1, front right,
turns counter-clockwise). This is the convention under which the paper's gyroscopic torque (18)
is exactly ``-omega_b x h`` of the rotors' angular momentum ``h = Jm (2 pi / 60) sum s_i w_i``.
"""

from __future__ import annotations

import dataclasses
import math
import numpy as np

RPM_TO_RAD_S = 2.0 * math.pi / 60.0
SPIN_DIRECTIONS = (1.0, -1.0, 1.0, -1.0)


@dataclasses.dataclass(frozen=True)
class ThrustCurve:
    """An identified motor's thrust T(u) = c0 + c1 u + c2 u^2 [N] of its normalized command
    u in [0, 1] (L2F's model of a Crazyflie motor, ``operations_generic/60_dynamics.h``), and its
    inverse. The motor model ``command`` (:data:`quad_mj.sim.physics.MOTOR_MODELS`) lags u and
    makes this thrust; the crosscheck maps quad_mj's rotor thrusts to L2F's commands through it."""

    c0: float
    c1: float
    c2: float

    def __post_init__(self) -> None:
        values = (self.c0, self.c1, self.c2)
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in values):
            raise ValueError(f"ThrustCurve: c0, c1, c2 must be finite numbers [N], got {values!r}")
        if not (self.c0 >= 0 and self.c2 > 0 and self.c1 >= 0):
            raise ValueError(f"ThrustCurve: needs c0 >= 0, c1 >= 0 and c2 > 0 (a thrust that grows with the "
                             f"command on [0, 1]), got (c0, c1, c2) = {values!r}")

    def thrust(self, u) -> np.ndarray:
        """T(u) [N] of commands ``u`` (any shape)."""
        u = np.asarray(u, dtype=np.float64)
        return self.c0 + (self.c1 + self.c2 * u) * u

    def command(self, thrust) -> np.ndarray:
        """The u in [0, 1] whose thrust is ``thrust``: the positive root of the quadratic, clipped
        (a thrust below T(0) gives 0, above T(1) gives 1)."""
        f = np.asarray(thrust, dtype=np.float64)
        disc = np.maximum(self.c1 * self.c1 - 4.0 * self.c2 * (self.c0 - f), 0.0)
        return np.clip((np.sqrt(disc) - self.c1) / (2.0 * self.c2), 0.0, 1.0)

    def as_tuple(self) -> tuple[float, float, float]:
        return (float(self.c0), float(self.c1), float(self.c2))


@dataclasses.dataclass(frozen=True)
class Airframe:
    """Quadcopter parameters; the defaults are the paper's Table I.

    Units: SI, except rotor speeds in RPM and ``ct`` in N/RPM^2, ``cq`` in N m/RPM^2, as in
    the paper.
    """

    mass: float = 1.0230
    """Total mass m [kg]."""
    arm_length: float = 0.2223
    """Distance d from the centre of mass to each rotor axis [m]."""
    inertia: tuple[float, float, float] = (0.0095, 0.0095, 0.0186)
    """Principal moments (Jx, Jy, Jz) about the body axes [kg m^2]."""
    rotor_inertia: float = 3.7882e-6
    """Rotor (motor + propeller) inertia Jm about its spin axis [kg m^2]."""
    motor_time_constant: float = 0.0760
    """First-order motor lag Tm of (30) [s] (of speeding up, when ``motor_time_constant_down``
    is set)."""
    motor_time_constant_down: float | None = None
    """The lag of slowing down [s] (an asymmetric motor: a propeller brakes on drag alone);
    None: the same as ``motor_time_constant``, as in the paper."""
    ct: float = 1.4865e-7
    """Thrust coefficient per rotor, F = ct w^2 [N/RPM^2]."""
    cq: float = 2.9250e-9
    """Drag-torque coefficient per rotor, Q = cq w^2 [N m/RPM^2]."""
    rpm_min: float = 1500.0
    """Lowest rotor speed the mixer may command (29) [RPM]."""
    rpm_max: float = 9000.0
    """Highest rotor speed the mixer may command (29) [RPM]."""
    layout: str = "x"
    """'x' (rotors at 45 deg to the body axes) or '+' (rotors on the body axes)."""
    g: float = 9.810
    """Gravitational acceleration [m/s^2]."""
    rotor_radius: float = 0.12
    """Propeller radius, for the visual geoms only [m]."""
    spin: tuple[float, float, float, float] = SPIN_DIRECTIONS
    """s_i of each rotor: +1 counter-clockwise seen from above, -1 clockwise; two of each, the
    turning pairs diagonal."""
    thrust_curve: ThrustCurve | None = None
    """The identified thrust of the normalized motor command, where the airframe's
    identification has one (L2F's Crazyflie): what the motor model ``command`` lags and makes.
    None: the airframe is ct w^2 only, and flies the ``rpm`` and ``thrust`` motor models."""

    def __post_init__(self) -> None:
        for name in ("mass", "arm_length", "rotor_inertia", "motor_time_constant", "ct", "cq",
                     "g", "rotor_radius"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"Airframe.{name} must be a positive finite number, got {value!r}")
        try:
            inertia = tuple(float(v) for v in self.inertia)
        except TypeError:
            raise ValueError(f"Airframe.inertia must be a 3-tuple (Jx, Jy, Jz), got {self.inertia!r}")
        if len(inertia) != 3 or not all(math.isfinite(v) and v > 0 for v in inertia):
            raise ValueError(f"Airframe.inertia must be three positive numbers (Jx, Jy, Jz), "
                             f"got {self.inertia!r}")
        jx, jy, jz = inertia
        if jx + jy < jz or jy + jz < jx or jz + jx < jy:
            raise ValueError(f"Airframe.inertia {inertia} violates the triangle inequality "
                             "(no rigid body has these principal moments)")
        object.__setattr__(self, "inertia", inertia)
        down = self.motor_time_constant_down
        if down is not None and not (isinstance(down, (int, float)) and math.isfinite(down) and down > 0):
            raise ValueError(f"Airframe.motor_time_constant_down must be a positive time [s] or None "
                             f"(the same as motor_time_constant), got {down!r}")
        try:
            spin = tuple(float(v) for v in self.spin)
        except TypeError:
            raise ValueError(f"Airframe.spin must be four of +1 / -1, got {self.spin!r}") from None
        if len(spin) != 4 or set(spin) != {1.0, -1.0} or spin[0] != spin[2] or spin[1] != spin[3]:
            raise ValueError(f"Airframe.spin must be four of +1 (counter-clockwise) / -1 (clockwise) with the "
                             f"diagonal rotors turning alike, e.g. (1, -1, 1, -1); got {self.spin!r}")
        object.__setattr__(self, "spin", spin)
        curve = self.thrust_curve
        if curve is not None and not isinstance(curve, ThrustCurve):
            try:
                curve = ThrustCurve(*(float(v) for v in curve))
            except (TypeError, ValueError) as err:
                raise ValueError(f"Airframe.thrust_curve must be (c0, c1, c2) [N] or a ThrustCurve, "
                                 f"got {self.thrust_curve!r}: {err}") from None
            object.__setattr__(self, "thrust_curve", curve)
        if self.layout not in ("x", "+"):
            raise ValueError(f"Airframe.layout must be 'x' or '+', got {self.layout!r}")
        if not (math.isfinite(self.rpm_min) and self.rpm_min >= 0):
            raise ValueError(f"Airframe.rpm_min must be >= 0, got {self.rpm_min!r}")
        if not (math.isfinite(self.rpm_max) and self.rpm_min < self.rpm_max):
            raise ValueError(f"Airframe.rpm_min ({self.rpm_min}) must be below "
                             f"Airframe.rpm_max ({self.rpm_max})")
        if not (self.rpm_min <= self.hover_rpm <= self.rpm_max):
            raise ValueError(
                f"Airframe: hover speed sqrt(m g / (4 ct)) = {self.hover_rpm:.1f} RPM lies outside "
                f"[rpm_min, rpm_max] = [{self.rpm_min}, {self.rpm_max}]; change mass, ct, "
                "rpm_min or rpm_max so that the airframe can hover")

    # ---- derived quantities -----------------------------------------------------------------

    @property
    def hover_thrust(self) -> float:
        """T_hover = m g of (25) [N]."""
        return self.mass * self.g

    @property
    def hover_rpm(self) -> float:
        """Rotor speed at which four equal rotors carry the weight [RPM]."""
        return math.sqrt(self.hover_thrust / (4.0 * self.ct))

    @property
    def thrust_min(self) -> float:
        """Thrust of one rotor at rpm_min [N]."""
        return self.ct * self.rpm_min**2

    @property
    def thrust_max(self) -> float:
        """Thrust of one rotor at rpm_max [N]."""
        return self.ct * self.rpm_max**2

    @property
    def spin_directions(self) -> np.ndarray:
        """s_i of :attr:`spin` as an array: +1 counter-clockwise seen from +z, -1 clockwise."""
        return np.array(self.spin)

    @property
    def rotor_azimuths(self) -> np.ndarray:
        """Angle of each rotor arm from body +x, counter-clockwise [rad]."""
        offset = math.pi / 4 if self.layout == "x" else 0.0
        return offset + np.arange(4) * math.pi / 2

    @property
    def rotor_positions(self) -> np.ndarray:
        """(4, 3) rotor hub positions in the body frame [m]."""
        a = self.rotor_azimuths
        return np.stack([self.arm_length * np.cos(a), self.arm_length * np.sin(a), np.zeros(4)], -1)

    @property
    def moment_matrix(self) -> np.ndarray:
        """D of (19): body moments (Mx, My, Mz) = D w^2, (3, 4) [N m/RPM^2].

        Thrust ct w_i^2 along +z at r_i gives r_i x F = (y_i, -x_i, 0) ct w_i^2; the drag
        reaction on the body is -s_i cq w_i^2 about z.
        """
        return self.allocation_matrix[1:]

    @property
    def allocation_matrix(self) -> np.ndarray:
        """M of (27): (T, tau_x, tau_y, tau_z) = M w^2, (4, 4)."""
        return allocation_matrix(np.full(4, self.ct), np.full(4, self.cq), self.rotor_positions, self.spin_directions)

    @property
    def allocation_pinv(self) -> np.ndarray:
        """M^+ of (28), the Moore-Penrose pseudo-inverse of the allocation matrix."""
        return _pinv(self.allocation_matrix)

    @property
    def yaw_gear(self) -> np.ndarray:
        """Yaw reaction per newton of rotor thrust, -s_i cq / ct [m]: the actuator gear[5]."""
        return -self.spin_directions * self.cq / self.ct

    def max_body_torques(self) -> np.ndarray:
        """Largest |tau_x|, |tau_y|, |tau_z| the rotors can produce about hover thrust [N m].

        Each axis on its own, total thrust held at m g, rotor speeds in [rpm_min, rpm_max]. Used
        to check a task's tau_scale against the airframe's authority.
        """
        w2_hover = self.hover_rpm**2
        headroom = min(self.rpm_max**2 - w2_hover, w2_hover - self.rpm_min**2)
        r = self.rotor_positions
        # Differential w^2 of +-headroom on the rotor pairs that make each torque.
        tx = self.ct * headroom * np.abs(r[:, 1]).sum()
        ty = self.ct * headroom * np.abs(r[:, 0]).sum()
        tz = self.cq * headroom * 4
        return np.array([tx, ty, tz])


def allocation_matrix(ct: np.ndarray, cq: np.ndarray, lever: np.ndarray, spin: np.ndarray) -> np.ndarray:
    """M of (27) from each rotor's own c_t, c_q, lever arm r_i from the centre of mass (4, 3) and
    spin s_i: (T, tau_x, tau_y, tau_z) = M w^2. Thrust c_t,i w_i^2 along +z at r_i gives
    r_i x F = (y_i, -x_i, 0) c_t,i w_i^2 (19); the drag reaction is -s_i c_q,i w_i^2 about z."""
    return np.stack([ct, ct * lever[:, 1], -ct * lever[:, 0], -spin * cq])


def _pinv(matrix: np.ndarray) -> np.ndarray:
    return np.linalg.pinv(matrix)


CRAZYFLIE_L2F = Airframe(
    mass=0.0306, arm_length=0.028 * math.sqrt(2.0), inertia=(9.4166e-6, 9.6441e-6, 1.7460e-5),
    rotor_inertia=5.0e-8, motor_time_constant=0.05545, motor_time_constant_down=0.24939,
    ct=3.31386e-10, cq=3.31386e-10 * 4.665e-3, rpm_min=0.0, rpm_max=18668.0, rotor_radius=0.0231,
    spin=(-1.0, 1.0, -1.0, 1.0), thrust_curve=ThrustCurve(0.00352526, 0.01437313, 0.09223048))
"""A Crazyflie 2.x as L2F identifies it (the ``crazyflie`` dynamics of rl-tools' L2F, whose
policies fly real Crazyflies; :mod:`quad_mj.sim.crazyflie` has every value beside the other
identifications, with its source):

* mass 30.6 g (27 g take-off weight with an SD-card and a flow deck), rotors at (+-28, +-28) mm
  (arm 39.6 mm), inertia (9.42, 9.64, 17.46) x 1e-6 kg m^2;
* the thrust curve T(u) = 0.003525 + 0.014373 u + 0.092230 u^2 [N] of the normalized motor
  command u in [0, 1] (``thrust_curve``, which the motor model ``command`` lags and flies as L2F
  does); under the ``rpm`` model, T = ct w^2 with w = u rpm_max: ct matches it at hover (u = 0.806;
  4 % low at u = 0.7, 5 % high at full command, 15 % low at u = 0.5); rpm_max = 18,668 RPM is the speed at which
  the Foerster thrust coefficient 3.16e-10 N/RPM^2 gives L2F's full thrust (0.110 N), so the
  rotor speeds, and the gyroscopic term, stay on a measured scale. Thrust to weight 1.47;
* yaw torque 4.665e-3 m x thrust (cq / ct), the motor lag 55.5 ms speeding up and 249 ms
  slowing down;
* rotor inertia 5e-8 kg m^2 (an estimate: L2F has no gyroscopic term), and the Crazyflie's
  propeller spin (M1, front right, counter-clockwise).
"""

CRAZYFLIE_FOERSTER = Airframe(
    mass=0.027, arm_length=0.0397, inertia=(1.4e-5, 1.4e-5, 2.17e-5), rotor_inertia=5.0e-8,
    motor_time_constant=0.05, ct=3.16e-10, cq=7.94e-12, rpm_min=0.0, rpm_max=21714.0, rotor_radius=0.0231,
    spin=(-1.0, 1.0, -1.0, 1.0))
"""A Crazyflie 2.0 as gym-pybullet-drones' ``cf2x.urdf`` gives it (Panerati et al., 2021, after
Foerster's system identification, ETH Zurich 2015): 27 g, arm 39.7 mm, inertia (1.4, 1.4, 2.17)
x 1e-5 kg m^2, ct 3.16e-10 N/RPM^2 and cq 7.94e-12 N m/RPM^2, thrust to weight 2.25 (rpm_max =
1.5 x the hover speed, 21,714 RPM), a symmetric 50 ms motor lag (cf2x has none; 50 ms is the low
end of the measured 0.05-0.09 s), rotor inertia 5e-8 kg m^2 (an estimate)."""

CRAZYFLIE = CRAZYFLIE_L2F
"""The default Crazyflie (``crazyflie``): L2F's identification (docs/crazyflie.md says why)."""

AIRFRAMES = {"table1": Airframe(), "crazyflie": CRAZYFLIE_L2F, "crazyflie_foerster": CRAZYFLIE_FOERSTER}
"""Named airframes: the paper's Table I and two identifications of the Crazyflie 2.x."""

CRAZYFLIE_AIRFRAMES = ("crazyflie", "crazyflie_foerster")
"""The names of :data:`AIRFRAMES` that are a Crazyflie (what ``quad-mj export format=crazyflie``
and ``quad-mj crosscheck sim=l2f`` accept)."""


def get_airframe(airframe: str | Airframe | None) -> Airframe:
    """An :class:`Airframe`, or one of :data:`AIRFRAMES` by name (None: Table I)."""
    if airframe is None:
        return Airframe()
    if isinstance(airframe, Airframe):
        return airframe
    if airframe not in AIRFRAMES:
        raise ValueError(f"unknown airframe {airframe!r}; known: {', '.join(AIRFRAMES)} "
                         "(or an Airframe(...) of your own)")
    return AIRFRAMES[airframe]
