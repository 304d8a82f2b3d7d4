"""The airframe: Table I of the paper as one frozen dataclass, and what follows from it.

Every number of the plant lives here once. The MJCF model, the mixer, the gyroscopic term and
the reference ODE all read it from an :class:`Airframe`, so ``dataclasses.replace(Airframe(),
mass=1.5)`` is a different quadcopter everywhere at once.

Frames and numbering (docs/physics.md has the picture): body x forward, y left, z up. Rotor i
sits at azimuth ``phi_i`` in the body xy plane, counted counter-clockwise from +x:

* ``layout='x'``: phi_i = 45 deg + (i - 1) * 90 deg (1 front-left, 2 rear-left, 3 rear-right,
  4 front-right);
* ``layout='+'``: phi_i = (i - 1) * 90 deg (1 front, 2 left, 3 rear, 4 right).

Spin: rotors 1 and 3 turn counter-clockwise seen from above (+z), rotors 2 and 4 clockwise,
``s = (+1, -1, +1, -1)``. This is the convention under which the paper's gyroscopic torque (18)
is exactly ``-omega_b x h`` of the rotors' angular momentum ``h = Jm (2 pi / 60) sum s_i w_i``.
"""

from __future__ import annotations

import dataclasses
import math
import numpy as np

RPM_TO_RAD_S = 2.0 * math.pi / 60.0
SPIN_DIRECTIONS = (1.0, -1.0, 1.0, -1.0)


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
    """First-order motor lag Tm of (30) [s]."""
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
        """s_i: +1 counter-clockwise seen from +z (rotors 1, 3), -1 clockwise (rotors 2, 4)."""
        return np.array(SPIN_DIRECTIONS)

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


CRAZYFLIE = Airframe(
    mass=0.027, arm_length=0.0397, inertia=(1.4e-5, 1.4e-5, 2.17e-5), rotor_inertia=5.0e-8,
    motor_time_constant=0.05, ct=3.16e-10, cq=7.94e-12, rpm_min=0.0, rpm_max=21714.0, rotor_radius=0.0231)
"""A Crazyflie 2.x-class nano quadcopter (docs/sim2real.md has the sources):

* mass 27 g, arm 39.7 mm (centre to rotor axis), inertia (1.4, 1.4, 2.17) x 1e-5 kg m^2,
  thrust and drag coefficients 3.16e-10 N/RPM^2 and 7.94e-12 N m/RPM^2, thrust-to-weight 2.25
  (hence rpm_max = 1.5 hover speed = 21,714 RPM): gym-pybullet-drones' ``cf2x.urdf`` (Panerati et
  al., 2021), from Foerster's system identification of the Crazyflie 2.0 (ETH Zurich, 2015);
* motor time constant 50 ms, speeding up: within the 0.05-0.09 s measured for Crazyflie motors
  (L2F, Crazyflow); slowing down is slower still (the sim2real randomization's asymmetric lag);
* rotor inertia 5e-8 kg m^2: an estimate (a 0.4 g, 46 mm propeller and its motor bell), small
  enough that its gyroscopic torque hardly matters.
"""

AIRFRAMES = {"table1": Airframe(), "crazyflie": CRAZYFLIE}
"""Named airframes: the paper's Table I and a Crazyflie-class one."""


def get_airframe(airframe: str | Airframe | None) -> Airframe:
    """An :class:`Airframe`, or one of :data:`AIRFRAMES` by name (None: Table I)."""
    if airframe is None:
        return Airframe()
    if isinstance(airframe, Airframe):
        return airframe
    if airframe not in AIRFRAMES:
        raise ValueError(f"unknown airframe {airframe!r}; known: {', '.join(AIRFRAMES)}")
    return AIRFRAMES[airframe]
