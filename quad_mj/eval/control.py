"""A classical baseline: a cascaded controller (position -> velocity -> attitude -> rate).

It is a policy like any other: ``action = controller(observation)`` on the environment's
observation vector (:func:`quad_mj.tasks.observation`), for one drone ``(obs_dim,)`` or a batch
``(N, obs_dim)``, returning the action of the task's unlocked channels in [-1, 1]. It is
memoryless (no internal state; :meth:`CascadedController.reset` exists for the policy
interface), so a batched call is exactly the row-wise calls.

Design: pole placement on the linearized chains, motor lag included
--------------------------------------------------------------------
Linearized about hover, each axis is a chain of integrators behind the first-order motor lag
(30) (for small deviations the lag on RPM is the same lag on thrust and torque):

* horizontal (x with tau_y, y with tau_x), 5 states:
  ``x' = v, v' = g theta, theta' = q, q' = tau / J, Tm tau' = -tau + tau_cmd``;
* vertical (z with the thrust) and yaw (psi with tau_z), 3 states:
  ``z' = w, w' = a, Tm a' = -a + a_cmd``.

A cascade of proportional loops, each one's output the reference of the next,
``tau_cmd = J k3 (k2 (k1 (k0 (-x) - v)/g ... ))``, is the state feedback
``tau_cmd / J = -(c3 q + c2 theta + c1 v / g + c0 x / g)`` with ``c_j = k_j k_{j+1} ... k_3``,
and the closed loop's characteristic polynomial is

    Tm s^5 + s^4 + c3 s^3 + c2 s^2 + c1 s + c0.

The lag state (the torque already on its way) is not observed, so there are four gains for
five poles; but the coefficient of s^4 is fixed, so the sum of the poles is -1/Tm and **any
four poles can be placed exactly**, the fifth landing at ``-1/Tm - sum(others)``
(:func:`place_chain`). The motor lag is thereby part of the design, not an afterthought: with
Tm = 76 ms, -1/Tm = -13.2 rad/s, and a rate loop of gain k tuned as if the torque were
instant has the closed loop ``Tm s^2 + s + k``, damping ``1 / (2 sqrt(k Tm))``: 0.57 at
k = 10 rad/s, 0.41 at 20 rad/s, so it rings. The same holds for the 3-state chains
(two poles placed, the third at ``-1/Tm - p1 - p2``). Why not PID: an integrator would add a
pole for an offset the plant does not have (the mixer inverts the allocation exactly, hover
thrust is fed forward), and the derivative terms are already the measured rates and
velocities. Why not LQR: with one state unmeasured, a static LQR gain is not available without
an observer (memory), and pole placement states the speed/damping choice directly.

Saturation: the pitch task's torque is at most 0.001 N m (0.105 rad/s^2 of angular
acceleration), so any linear law saturates for errors beyond about a metre, and a saturated
linear feedback of a chain of more than two integrators is not globally stable. The cascade
therefore clips every intermediate reference (nested saturations in the manner of Teel):
speed (``v_max``), horizontal acceleration, i.e. tilt (``tilt_max``), and tilt rate
(``tilt_rate_max``); each limit is chosen so that the loop inside it can still follow it with
the authority it has (a tilt rate the torque can reverse in a fraction of the tilt loop's time
constant, a tilt the rate loop can reach). Inside those limits the controller is the linear
pole-placement design; outside them it cruises at the limits. The default poles and limits
come from the task's authority (:func:`default_gains` says how they were chosen), and every
inner sub-cascade (e.g. speed -> tilt -> rate with the position loop saturated) is checked
stable at construction (:func:`nested_poles`).

Nonlinear parts: the horizontal acceleration and the vertical one are turned into a thrust
vector, so tilt is ``atan(a_forward / (g + a_z))`` and the thrust is
``m (g + a_z) / (cos(phi) cos(theta))`` (altitude held while tilted); Euler-rate references
are mapped to body rates with the exact Z-Y-X kinematics, and ``omega x J omega`` is fed
forward. The actuator limits are known: the thrust is kept within
``m g (1 +- alpha_T)`` and within the rotor-speed range, torques within ``tau_scale`` (and the
airframe's own torque authority); the action is the clipped, normalized wrench of the unlocked
channels. Locked channels are respected: with only (T, tau_y) (pitch) the controller flies in
the x-z plane through theta and never needs roll or yaw; with thrust only (hover) it controls
altitude.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from quad_mj.sim.airframe import Airframe
from quad_mj.sim.physics import quat_from_euler_zyx, rotation_matrix
from quad_mj.tasks.task import OBSERVATION_LAYOUT, Task, get_task, observation_layout_for

_BASE_OBS_DIM = OBSERVATION_LAYOUT.size
_ROTOR_OBS_DIM = observation_layout_for(rotor_speed=True).size
_KINEMATICS = ("position_error", "euler", "body_velocity", "body_rates")
"""What the controller reads of the observation, by field (:data:`OBSERVATION_LAYOUT`, which
every task's observation starts with)."""


# ---- pole placement on a lagged chain of integrators ------------------------------------------

def place_chain(poles: Sequence[complex], lag: float) -> tuple[np.ndarray, complex]:
    """Cascade gains that place ``poles`` on a chain of m integrators behind a lag ``lag`` [s].

    The plant is ``x^(m) = u_lagged``, ``lag u_lagged' = -u_lagged + u``; the control law is the
    cascade ``u = k_{m-1}(k_{m-2}( ... k_0 (0 - x) - x' ...) - x^(m-1))``. Returns
    ``(k_0, ..., k_{m-1})`` and the (m+1)-th closed-loop pole, which lands at
    ``-1/lag - sum(poles)``. Complex poles must come in conjugate pairs.

    Raises ValueError when the placed poles would push the last one into the right half plane
    (the poles are too fast for the lag) or when a gain would not be positive.
    """
    poles = np.asarray(poles, dtype=complex)
    extra = -1.0 / lag - poles.sum()
    if extra.real >= 0:
        raise ValueError(f"poles {poles} are too fast for a {lag} s lag: their sum must exceed "
                         f"-1/lag = {-1 / lag:.3f} rad/s")
    coeffs = np.real_if_close(np.poly(np.append(poles, extra)) * lag)  # lag s^(m+1) + s^m + ...
    if np.iscomplexobj(coeffs):
        raise ValueError("complex poles must come in conjugate pairs")
    c = coeffs[1:][::-1]          # c_0 .. c_m, c_m == 1
    if not np.all(c > 0):
        raise ValueError(f"poles {poles} give non-positive cascade gains {c}")
    gains = c[:-1] / c[1:]
    return gains, complex(extra)


def chain_poles(gains: Sequence[float], lag: float) -> np.ndarray:
    """Closed-loop poles of the cascade ``gains`` (k_0..k_{m-1}) on the lagged m-chain.

    The roots of ``lag s^(m+1) + s^m + c_{m-1} s^(m-1) + ... + c_0``, c_j = k_j ... k_{m-1}.
    """
    k = np.asarray(gains, dtype=float)
    c = np.cumprod(k[::-1])[::-1]   # c[j] = k_j ... k_{m-1}
    return np.roots(np.concatenate([[lag, 1.0], c[::-1]]))


def nested_poles(gains: Sequence[float], lag: float) -> list[np.ndarray]:
    """Poles of every inner sub-cascade: outer loops saturated (their reference constant).

    Entry j is the closed loop of ``gains[j:]`` (the loops from level j inwards), so entry 0 is
    the full loop and the last one the innermost loop alone.
    """
    return [chain_poles(gains[j:], lag) for j in range(len(gains))]


# ---- gains ------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Gains:
    """Design parameters of :class:`CascadedController`: poles [rad/s] and reference limits.

    ``*_poles`` are the placed closed-loop poles (negative reals or conjugate pairs); the
    remaining pole of each chain follows from the motor lag (see :func:`place_chain`).
    """

    xy_poles: tuple = (-0.8, -0.8, -0.8, -0.8)
    """Horizontal chain (position, speed, tilt, tilt rate): four poles."""
    z_poles: tuple = (-3.0 + 2.0j, -3.0 - 2.0j)
    """Vertical chain (altitude, climb rate): two poles."""
    yaw_poles: tuple = (-2.0, -2.0)
    """Yaw chain (heading, yaw rate): two poles."""
    v_max_xy: float = 0.6
    """Horizontal speed reference limit [m/s]."""
    v_max_z: float = 1.5
    """Climb/sink rate reference limit [m/s]."""
    tilt_max: float = 0.1
    """Tilt reference limit [rad] (sets the horizontal acceleration limit g tan(tilt_max))."""
    tilt_rate_max: float = 0.1
    """Roll/pitch Euler-rate reference limit [rad/s]."""
    yaw_rate_max: float = 0.5
    """Yaw-rate reference limit [rad/s]."""
    thrust_margin: float = 0.8
    """Fraction of the thrust headroom the vertical acceleration reference may use."""
    integral: float = 0.0
    """Integral action on the position error [1/s]: the position loops act on
    ``e + integral * int(e dt)``; 0 (the default) is the memoryless design. It removes the
    steady offset a constant disturbance (wind, a mass or thrust-coefficient error) leaves."""
    integral_limit: float = 0.5
    """Anti-windup: ``integral * int(e dt)`` is clipped to this [m] per axis, and stops
    integrating while the position loop's reference is saturated ..."""
    rate_integral: float = 0.0
    """Integral action in the rate loop [1/s]: the torque adds ``J k_rate rate_integral
    int(omega_ref - omega dt)``, which removes the steady attitude error a constant torque
    (a thrust mismatch between rotors, an offset centre of mass) leaves; 0 is off. Anti-windup:
    each axis' integral is clipped to ``rate_integral_limit`` [rad]."""
    rate_integral_limit: float = 0.5
    integral_speed: float = 0.3
    """... or while the drone moves faster than this [m/s] (integral separation: the integral is
    for the steady offset a disturbance holds the drone at, not for the approach)."""

    def __post_init__(self) -> None:
        for name, m in (("xy_poles", 4), ("z_poles", 2), ("yaw_poles", 2)):
            poles = tuple(complex(p) if np.iscomplexobj(p) else float(p) for p in getattr(self, name))
            if len(poles) != m or not all(np.isfinite(p) and np.real(p) < 0 for p in poles):
                raise ValueError(f"Gains.{name} must be {m} poles with negative real parts, "
                                 f"got {getattr(self, name)!r}")
            object.__setattr__(self, name, poles)
        if not (math.isfinite(self.rate_integral) and self.rate_integral >= 0 and self.rate_integral_limit > 0):
            raise ValueError(f"Gains.rate_integral must be >= 0 [1/s] and rate_integral_limit > 0 [rad], got "
                             f"{self.rate_integral!r}, {self.rate_integral_limit!r}")
        if not (math.isfinite(self.integral) and self.integral >= 0 and self.integral_limit > 0
                and self.integral_speed > 0):
            raise ValueError(f"Gains.integral must be >= 0 [1/s], integral_limit [m] and integral_speed [m/s] > 0, "
                             f"got {self.integral!r}, {self.integral_limit!r}, {self.integral_speed!r}")
        for name in ("v_max_xy", "v_max_z", "tilt_max", "tilt_rate_max", "yaw_rate_max",
                     "thrust_margin"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"Gains.{name} must be a positive number, got {v!r}")
        if self.tilt_max >= 1.0:
            raise ValueError("Gains.tilt_max must be below 1 rad")
        if self.thrust_margin > 1.0:
            raise ValueError("Gains.thrust_margin must be in (0, 1]")


def default_gains(task: Task, airframe: Airframe | None = None) -> Gains:
    """Gains sized to the task's actuator authority ``alpha = tau_max / J`` [rad/s^2].

    Weak tilt authority (the paper's pitch stage, alpha = 0.001 / 0.0095 = 0.105 rad/s^2):
    ``tilt_rate_max = 0.8 alpha`` (0.084 rad/s), a tilt rate that full torque builds up or
    removes in 0.8 s, kept below alpha so the rate loop inside the limit is never asked for
    more than it can do (at 1.0 alpha one start in 40 limit-cycles when the plant's inertia is
    50 % above the model's; at 1.5 alpha starts fail on the nominal plant); ``tilt_max = 0.1``
    rad (1 m/s^2 of forward acceleration); ``v_max_xy = 1`` m/s; four poles at -1.2 rad/s,
    the fifth (lag) pole at -8.36 rad/s. A 1 m error then asks 1.3 times the full torque for a
    moment, so the nested limits are active at the start of the nominal flight. The poles were
    picked by simulation over the task's start distribution (``benchmarks/baseline_table.py
    --sweep``): faster poles fail from some starts (-1.6 on the nominal plant, -1.3 with +50 %
    inertia), -1.2 is the fastest with no failure over 40 starts on both plants; slower poles
    only lose time.

    Strong authority (the full-3D task, 5.3 rad/s^2): saturation is not the limit, the motor
    lag is. The four placed poles must sum to more than -1/Tm = -13.2 rad/s, and the fifth pole
    lands at -1/Tm - sum; the default (-2 +- 1.5j, -2.5, -2.5) (sum -9, damping 0.8 on the
    pair, fifth pole at -4.16 rad/s) with tilt <= 0.35 rad, tilt rate <= 1.5 rad/s and speed
    <= 1.5 m/s. Thrust only (hover): the horizontal loops are unused.

    Vertical (every task): poles -3 +- 2j (damping 0.83), third pole at -7.16 rad/s, climb
    rate <= 1.5 m/s, vertical acceleration within 80 % of the thrust headroom (alpha_T g
    = 1.96 m/s^2) so the tilt compensation keeps some. Yaw: -2, -2 (third at -9.16), yaw rate
    <= 0.5 rad/s.
    """
    airframe = airframe or Airframe()
    limits = _ActuatorLimits(task, airframe)
    horizontal = [limits.alpha[i] for i in (0, 1) if limits.torque_unlocked[i]]
    alpha = min(horizontal) if horizontal else 0.0
    if not horizontal:  # thrust only (hover): the horizontal loops are not used
        return Gains()
    if alpha < 1.0:  # weak tilt authority (the paper's pitch stage)
        return Gains(xy_poles=(-1.2, -1.2, -1.2, -1.2), v_max_xy=1.0,
                     tilt_max=float(min(0.1, 0.95 * alpha)),
                     tilt_rate_max=float(0.8 * alpha))
    return Gains(xy_poles=(-2.0 + 1.5j, -2.0 - 1.5j, -2.5, -2.5), v_max_xy=1.5, tilt_max=0.35,
                 tilt_rate_max=1.5)


# ---- the controller ---------------------------------------------------------------------------

class _ActuatorLimits:
    """What the controller knows of the actuators: thrust and torque boxes of the task."""

    def __init__(self, task: Task, airframe: Airframe):
        mg = airframe.hover_thrust
        rpm_thrust_min = 4 * airframe.ct * airframe.rpm_min ** 2
        rpm_thrust_max = 4 * airframe.ct * airframe.rpm_max ** 2
        thrust_unlocked = 0 in task.channels
        a = task.alpha_thrust if thrust_unlocked else 0.0
        self.thrust_min = max(mg * (1 - a), rpm_thrust_min)
        self.thrust_max = min(mg * (1 + a), rpm_thrust_max)
        scale = np.asarray(task.tau_scale, dtype=float)
        self.torque_unlocked = np.array([(i + 1) in task.channels and scale[i] > 0 for i in range(3)])
        self.torque_max = np.where(self.torque_unlocked,
                                   np.minimum(scale, airframe.max_body_torques()), 0.0)
        self.alpha = self.torque_max / np.asarray(airframe.inertia)


class CascadedController:
    """Cascaded position/velocity/attitude/rate controller for a task's unlocked channels.

    ``CascadedController(task, airframe=None, **gains)``: ``task`` is a name or a
    :class:`~quad_mj.tasks.Task`; keyword arguments override fields of :class:`Gains` (the
    defaults come from :func:`default_gains`). Call it on observations:
    ``(obs_dim,) -> (k,)`` or ``(N, obs_dim) -> (N, k)``, k = ``task.action_dim``. With
    ``integral > 0`` it keeps one position-error integral per row, over calls made once per
    decision (``task.action_repeat`` control periods); :meth:`reset` clears it.
    """

    def __init__(self, task: str | Task, airframe: Airframe | None = None, **gains):
        self.task = get_task(task)
        self.airframe = airframe or Airframe()
        base = default_gains(self.task, self.airframe)
        try:
            self.gains = dataclasses.replace(base, **gains)
        except TypeError as exc:
            names = [f.name for f in dataclasses.fields(Gains)]
            raise TypeError(f"CascadedController: unknown gain in {sorted(gains)}; "
                            f"known: {names}") from exc
        self.limits = _ActuatorLimits(self.task, self.airframe)
        lag = self.airframe.motor_time_constant
        g = self.gains
        self.k_xy, self.extra_pole_xy = place_chain(g.xy_poles, lag)
        self.k_z, self.extra_pole_z = place_chain(g.z_poles, lag)
        self.k_yaw, self.extra_pole_yaw = place_chain(g.yaw_poles, lag)
        for name, k in (("xy", self.k_xy), ("z", self.k_z), ("yaw", self.k_yaw)):
            for j, poles in enumerate(nested_poles(k, lag)):
                if np.max(poles.real) >= 0:
                    raise ValueError(f"CascadedController: the {name} cascade from loop {j} "
                                     f"inwards is unstable (poles {poles}); choose other poles")
        m, grav = self.airframe.mass, self.airframe.g
        lim = self.limits
        self._az_up = g.thrust_margin * (lim.thrust_max / m - grav)
        self._az_down = g.thrust_margin * (grav - lim.thrust_min / m)
        self._a_max_xy = grav * math.tan(g.tilt_max)
        self._inertia = np.asarray(self.airframe.inertia, dtype=float)
        # Which horizontal directions (in the heading frame) are actuated.
        self._fwd = bool(lim.torque_unlocked[1])   # tau_y tilts the thrust forward/back
        self._left = bool(lim.torque_unlocked[0])  # tau_x tilts it sideways
        self._yaw = bool(lim.torque_unlocked[2])
        self._scale = np.where(lim.torque_unlocked, np.asarray(self.task.tau_scale, float), 1.0)
        self._channels = list(self.task.channels)
        self._dt = self.task.action_repeat * self.task.control_period
        self._integral: np.ndarray | None = None
        self._rate_integral: np.ndarray | None = None

    # policy interface
    def reset(self) -> None:
        """Clear the integrals (a memoryless controller has nothing else)."""
        self._integral = self._rate_integral = None

    @property
    def action_dim(self) -> int:
        return self.task.action_dim

    def __call__(self, observation) -> np.ndarray:
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        if single:
            obs = obs[None]
        if obs.ndim != 2 or obs.shape[-1] not in (_BASE_OBS_DIM, _ROTOR_OBS_DIM, self.task.observation_dim):
            raise ValueError(f"observation must have shape (obs_dim,) or (N, obs_dim) with obs_dim "
                             f"{_BASE_OBS_DIM}, {_ROTOR_OBS_DIM} or the task's {self.task.observation_dim} "
                             f"(quad_mj.tasks.observation), got {np.shape(observation)}")
        fields = OBSERVATION_LAYOUT.split(obs[:, :_BASE_OBS_DIM])
        kinematics = [fields[name] for name in _KINEMATICS]
        if not all(np.all(np.isfinite(part)) for part in kinematics):
            raise ValueError("observation contains NaN or inf")
        full = self.full_action(*kinematics)
        action = full[:, self._channels]
        return action[0] if single else action

    def full_action(self, position_error, euler, body_velocity, body_rates) -> np.ndarray:
        """(N, 4) normalized full action; the locked channels are 0."""
        g, lim, grav, m = self.gains, self.limits, self.airframe.g, self.airframe.mass
        e = np.asarray(position_error, float)
        eta = np.asarray(euler, float)
        w = np.asarray(body_rates, float)
        n = e.shape[0]
        rot = rotation_matrix(quat_from_euler_zyx(eta))
        v = np.einsum("nij,nj->ni", rot, np.asarray(body_velocity, float))
        phi, theta, psi = eta[:, 0], eta[:, 1], eta[:, 2]
        kx, kv, ka, kq = self.k_xy
        kz, kw = self.k_z
        e = self._integrate(e, v, kx, kz)

        # vertical: altitude -> climb rate -> vertical acceleration
        vz_ref = np.clip(-kz * e[:, 2], -g.v_max_z, g.v_max_z)
        az = np.clip(kw * (vz_ref - v[:, 2]), -self._az_down, self._az_up)

        # horizontal: position -> velocity -> acceleration, in the world frame, then turned
        # into the heading frame; only the actuated directions are kept.
        c, s = np.cos(psi), np.sin(psi)
        heading = np.stack([np.stack([c, s], -1), np.stack([-s, c], -1)], -2)  # world -> heading
        mask = np.array([self._fwd, self._left], float)
        e_h = np.einsum("nij,nj->ni", heading, e[:, :2]) * mask
        v_h = np.einsum("nij,nj->ni", heading, v[:, :2]) * mask
        v_ref = _clip_norm(-kx * e_h, g.v_max_xy)
        a_lim = np.minimum(self._a_max_xy, np.sqrt(np.maximum(
            (lim.thrust_max / m) ** 2 - (grav + az) ** 2, 0.0)))
        a_h = _clip_norm(kv * (v_ref - v_h), a_lim)
        lift = grav + az
        theta_ref = np.arctan2(a_h[:, 0], lift)
        phi_ref = np.arctan2(-a_h[:, 1], np.hypot(a_h[:, 0], lift))

        # thrust: vertical acceleration held under the current tilt
        tilt_cos = np.clip(np.cos(phi) * np.cos(theta), 0.5, 1.0)
        thrust = np.clip(m * lift / tilt_cos, lim.thrust_min, lim.thrust_max)

        # attitude -> Euler-rate references -> body-rate references
        rate_ref = np.zeros((n, 3))
        if self._left:
            rate_ref[:, 0] = np.clip(ka * (phi_ref - phi), -g.tilt_rate_max, g.tilt_rate_max)
        if self._fwd:
            rate_ref[:, 1] = np.clip(ka * (theta_ref - theta), -g.tilt_rate_max, g.tilt_rate_max)
        if self._yaw:
            kpsi, kr = self.k_yaw
            psi_err = np.angle(np.exp(-1j * psi))  # heading reference 0, wrapped
            rate_ref[:, 2] = np.clip(kpsi * psi_err, -g.yaw_rate_max, g.yaw_rate_max)
        sphi, cphi, sth, cth = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
        body_ref = np.stack([
            rate_ref[:, 0] - sth * rate_ref[:, 2],
            cphi * rate_ref[:, 1] + sphi * cth * rate_ref[:, 2],
            -sphi * rate_ref[:, 1] + cphi * cth * rate_ref[:, 2]], -1)

        # rate loop: torque = J k (omega_ref - omega) + omega x J omega
        k_rate = np.array([kq, kq, self.k_yaw[1]])
        rate_error = body_ref - w
        if g.rate_integral > 0:
            if self._rate_integral is None or self._rate_integral.shape != rate_error.shape:
                self._rate_integral = np.zeros_like(rate_error)
            self._rate_integral = np.clip(self._rate_integral + rate_error * self._dt,
                                          -g.rate_integral_limit, g.rate_integral_limit)
            rate_error = rate_error + g.rate_integral * self._rate_integral
        torque = self._inertia * k_rate * rate_error + np.cross(w, w * self._inertia)
        torque = np.where(lim.torque_unlocked, torque, 0.0)

        full = np.zeros((n, 4))
        a_t = self.task.alpha_thrust
        full[:, 0] = (thrust / self.airframe.hover_thrust - 1.0) / a_t if a_t > 0 else 0.0
        full[:, 1:] = torque / self._scale
        locked = np.ones(4, bool)
        locked[self._channels] = False
        full[:, locked] = 0.0
        return np.clip(full, -1.0, 1.0)


    def _integrate(self, e: np.ndarray, v: np.ndarray, kx: float, kz: float) -> np.ndarray:
        """The position error the loops act on: ``e + ki int(e dt)``, the integral advanced by
        this call's decision (conditional integration: not while the position loop saturates)."""
        g = self.gains
        if g.integral <= 0:
            return e
        if self._integral is None or self._integral.shape != e.shape:
            self._integral = np.zeros_like(e)
        corrected = e + g.integral * self._integral
        saturated = np.stack([np.abs(kx * corrected[:, 0]) > g.v_max_xy, np.abs(kx * corrected[:, 1]) > g.v_max_xy,
                              np.abs(kz * corrected[:, 2]) > g.v_max_z], -1)
        moving = np.linalg.norm(v, axis=-1, keepdims=True) > g.integral_speed
        grow = np.where((saturated & (np.sign(e) == np.sign(self._integral))) | moving, 0.0, e * self._dt)
        bound = g.integral_limit / g.integral
        self._integral = np.clip(self._integral + grow, -bound, bound)
        return corrected


def _clip_norm(vec: np.ndarray, limit) -> np.ndarray:
    """Scale each row of ``vec`` down to norm at most ``limit`` (broadcast over rows)."""
    norm = np.linalg.norm(vec, axis=-1, keepdims=True)
    limit = np.asarray(limit, float).reshape(-1, 1) if np.ndim(limit) else limit
    scale = np.minimum(1.0, limit / np.maximum(norm, 1e-12))
    return vec * scale
