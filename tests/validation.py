"""Open-loop agreement of the MuJoCo plant with the reference integration of (12)-(30).

Used by the tests and by ``benchmarks/accuracy.py`` (docs/physics.md quotes its numbers).
"""

from __future__ import annotations

import numpy as np

import reference_ode
from quad_mj.sim.airframe import Airframe
from quad_mj.sim.physics import CONTROL_PERIOD, Simulator, rotation_matrix
from reference_ode import _rotation_ib


def small_sequence(af: Airframe, seconds: float = 2.0) -> np.ndarray:
    """+-5 % of hover RPM, a different sinusoid on each rotor: (K, 4) commands, one per Ts."""
    t = np.arange(int(round(seconds / CONTROL_PERIOD))) * CONTROL_PERIOD
    freqs = np.array([0.7, 1.3, 1.9, 2.3])
    phases = np.array([0.0, 1.0, 2.0, 3.0])
    return af.hover_rpm * (1.0 + 0.05 * np.sin(2 * np.pi * freqs * t[:, None] + phases))


def large_sequence(af: Airframe, seconds: float = 2.0) -> np.ndarray:
    """Bang-bang rpm_min <-> rpm_max steps every 0.25 s, with a small asymmetry that tilts."""
    k = int(round(seconds / CONTROL_PERIOD))
    block = int(round(0.25 / CONTROL_PERIOD))
    high = (np.arange(k) // block) % 2 == 0
    cmd = np.where(high[:, None], af.rpm_max, af.rpm_min) * np.ones((k, 4))
    cmd[:, 0] *= np.where(high, 0.99, 1.0)  # rotor 1 a little slower when high: roll, pitch, yaw
    return cmd


def run_mujoco(commands: np.ndarray, af: Airframe, **sim_kwargs) -> dict[str, np.ndarray]:
    sim = Simulator(af, **sim_kwargs)
    sim.reset(position=(0.0, 0.0, 1.0))
    rows = [sim.state()]
    for u in commands:
        sim.step_rpm(u)
        rows.append(sim.state())
    return {name: np.array([getattr(s, name) for s in rows])
            for name in ("position", "euler", "body_velocity", "body_rates", "rotor_rpm", "quaternion")}


def attitude_error(euler_a: np.ndarray, quat_b: np.ndarray) -> np.ndarray:
    """Angle of R_a^T R_b [rad], R_a from Z-Y-X Euler angles, R_b from quaternions."""
    ra = np.array([_rotation_ib(*e) for e in euler_a])
    rb = rotation_matrix(quat_b)
    cos = (np.einsum("nij,nij->n", ra, rb) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


def compare(commands: np.ndarray, af: Airframe | None = None, motor: str = "thrust",
            **sim_kwargs) -> dict[str, float]:
    """Max errors of MuJoCo against the reference ODE over an open-loop command sequence."""
    af = af or Airframe()
    ref = reference_ode.simulate(commands, af, motor=motor)
    mj = run_mujoco(commands, af, **sim_kwargs)
    return {
        "position_m": float(np.abs(mj["position"] - ref["position"]).max()),
        "attitude_rad": float(attitude_error(ref["euler"], mj["quaternion"]).max()),
        "body_rates_rad_s": float(np.abs(mj["body_rates"] - ref["body_rates"]).max()),
        "rotor_rpm": float(np.abs(mj["rotor_rpm"] - ref["rotor_rpm"]).max()),
        "final_position_m": float(np.linalg.norm(mj["position"][-1] - ref["position"][-1])),
        "travel_m": float(np.linalg.norm(ref["position"][-1] - ref["position"][0])),
    }
