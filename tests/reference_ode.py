"""An independent integration of the paper's 12-state model (12)-(30), for validation only.

Nothing in the simulator uses this module; it exists so that the MuJoCo plant can be held
against the paper's equations as written: Euler-angle kinematics (15), body-frame translational
dynamics (22), rotor forces (16), the moment matrix (19) written out by hand from the geometry,
the gyroscopic torque (18) and a first-order motor lag (30), integrated by scipy's DOP853 to
tight tolerances. Two motor models:

* ``motor="rpm"``: (30) as the paper states it, on the rotor speed: Tm w' = w_cmd - w.
* ``motor="thrust"``: the same lag on each rotor's thrust, Tm f' = ct w_cmd^2 - f, which is what
  the MuJoCo actuator filter holds.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from quad_mj.sim.airframe import Airframe
from quad_mj.sim.model import CONTROL_PERIOD


def _rotation_ib(phi: float, theta: float, psi: float) -> np.ndarray:
    """R_ib of (12), written out."""
    cf, sf, ct, st, cp, sp = (math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta),
                              math.cos(psi), math.sin(psi))
    return np.array([
        [cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
        [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
        [-st, ct * sf, ct * cf],
    ])


def _moment_matrix_by_hand(af: Airframe) -> np.ndarray:
    """D of (19) written per layout, rotor by rotor (independent of Airframe.moment_matrix)."""
    d, ct, cq = af.arm_length, af.ct, af.cq
    if af.layout == "x":
        l = d / math.sqrt(2.0)
        # rotors: 1 (+l, +l), 2 (-l, +l), 3 (-l, -l), 4 (+l, -l); Mx = y F, My = -x F
        roll = [l, l, -l, -l]
        pitch = [-l, l, l, -l]
    else:
        # rotors: 1 (+d, 0), 2 (0, +d), 3 (-d, 0), 4 (0, -d)
        roll = [0.0, d, 0.0, -d]
        pitch = [-d, 0.0, d, 0.0]
    yaw = [-cq, cq, -cq, cq]  # rotors 1, 3 spin CCW: their drag reaction on the body is -z
    return np.array([[ct * r for r in roll], [ct * p for p in pitch], yaw])


def derivative(t: float, x: np.ndarray, rpm_cmd: np.ndarray, af: Airframe, motor: str,
               force_world: np.ndarray, torque_body: np.ndarray, D: np.ndarray) -> np.ndarray:
    """x = (P, Q, R, phi, theta, psi, U, V, W, X, Y, Z, m1..m4); m = rotor RPM or thrust [N]."""
    P, Q, R, phi, theta, psi = x[0:6]
    v_b = x[6:9]
    m = x[12:16]
    if motor == "rpm":
        w = m
        dm = (rpm_cmd - m) / af.motor_time_constant
    else:
        w = np.sqrt(np.maximum(m, 0.0) / af.ct)
        dm = (af.ct * rpm_cmd**2 - m) / af.motor_time_constant
    w2 = w * w
    R_ib = _rotation_ib(phi, theta, psi)
    R_bi = R_ib.T
    k = af.rotor_inertia * 2.0 * math.pi / 60.0
    tau_gyro = np.array([Q * k * (-w[0] - w[2] + w[1] + w[3]),
                         P * k * (w[0] + w[2] - w[1] - w[3]), 0.0])          # (18)
    M_b = D @ w2 + tau_gyro + torque_body                                      # (19)
    J = np.array(af.inertia)
    omega = np.array([P, Q, R])
    domega = (M_b - np.cross(omega, J * omega)) / J                            # (20)-(21)
    sf, cf, tt, ctheta = math.sin(phi), math.cos(phi), math.tan(theta), math.cos(theta)
    H = np.array([[1.0, sf * tt, cf * tt], [0.0, cf, -sf], [0.0, sf / ctheta, cf / ctheta]])  # (15)
    F_b = np.array([0.0, 0.0, af.ct * w2.sum()])                               # (16)
    g_b = R_bi @ np.array([0.0, 0.0, -af.g])                                   # (13)
    dv = (F_b + R_bi @ force_world) / af.mass + g_b - np.cross(omega, v_b)     # (17), (22)
    dp = R_ib @ v_b                                                            # (23)
    return np.concatenate([domega, H @ omega, dv, dp, dm])                    # (24)


def simulate(rpm_commands: np.ndarray, af: Airframe | None = None, *, motor: str = "thrust",
             dt: float = CONTROL_PERIOD, position=(0.0, 0.0, 1.0), euler=(0.0, 0.0, 0.0),
             body_velocity=(0.0, 0.0, 0.0), body_rates=(0.0, 0.0, 0.0), rotor_rpm=None,
             force_world=(0.0, 0.0, 0.0), torque_body=(0.0, 0.0, 0.0),
             rtol: float = 1e-10, atol: float = 1e-12) -> dict[str, np.ndarray]:
    """Integrate (12)-(30) with each row of ``rpm_commands`` (K, 4) held for ``dt`` seconds.

    Returns arrays sampled at the K + 1 step boundaries: ``time``, ``position``, ``euler``,
    ``body_velocity``, ``body_rates``, ``rotor_rpm`` (realized), ``thrust`` (per rotor).
    """
    af = af or Airframe()
    if motor not in ("rpm", "thrust"):
        raise ValueError(f"motor must be 'rpm' or 'thrust', got {motor!r}")
    D = _moment_matrix_by_hand(af)
    w0 = np.full(4, af.hover_rpm) if rotor_rpm is None else np.asarray(rotor_rpm, float)
    m0 = w0 if motor == "rpm" else af.ct * w0**2
    x = np.concatenate([body_rates, euler, body_velocity, position, m0]).astype(float)
    fw, tb = np.asarray(force_world, float), np.asarray(torque_body, float)
    out = [x.copy()]
    for u in np.asarray(rpm_commands, float):
        sol = solve_ivp(derivative, (0.0, dt), x, method="DOP853", rtol=rtol, atol=atol,
                        args=(u, af, motor, fw, tb, D))
        x = sol.y[:, -1]
        out.append(x.copy())
    xs = np.array(out)
    m = xs[:, 12:16]
    rpm = m if motor == "rpm" else np.sqrt(np.maximum(m, 0) / af.ct)
    return {
        "time": np.arange(len(xs)) * dt, "body_rates": xs[:, 0:3], "euler": xs[:, 3:6],
        "body_velocity": xs[:, 6:9], "position": xs[:, 9:12], "rotor_rpm": rpm,
        "thrust": af.ct * rpm**2,
    }
