"""The numpy rotor path: the test oracle the C rotor plugin is held against.

This is how quad_mj stepped the rotors before the plugin, kept independent of it: a model whose
four actuators are MuJoCo's built-in ``filterexact`` filters on the rotor *thrust* (no plugin),
and, before every physics step, the actuator ctrl that makes the filtered thrust equal ct w^2 of
the RPM lag (30) exactly (:func:`rpm_lag_control`), and the gyroscopic torque (18) from the
realized rotor speeds written to ``xfrc_applied`` (:func:`gyroscopic_torque`). With
``motor_model='thrust'`` the ctrl is ct w_cmd^2 and the thrust itself lags.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from quad_mj.sim.airframe import RPM_TO_RAD_S, Airframe
from quad_mj.sim.model import CONTROL_PERIOD, DEFAULT_TIMESTEP
from quad_mj.sim.physics import initial_state_arrays, rotation_matrix


def gyroscopic_torque(body_rates: np.ndarray, rotor_rpm: np.ndarray, rotor_inertia: float) -> np.ndarray:
    """Rotor gyroscopic torque (18) in the body frame, (..., 3) [N m].

    tau_gyro = (Q k, -P k, 0), k = Jm (2 pi / 60)(-w1 - w3 + w2 + w4), w in RPM.
    """
    k = rotor_inertia * RPM_TO_RAD_S * (rotor_rpm[..., 1] + rotor_rpm[..., 3]
                                        - rotor_rpm[..., 0] - rotor_rpm[..., 2])
    torque = np.zeros(np.shape(body_rates))
    torque[..., 0] = body_rates[..., 1] * k
    torque[..., 1] = -body_rates[..., 0] * k
    return torque


def rpm_lag_control(thrust: np.ndarray, rpm_command: np.ndarray, decay: float, ct: float) -> np.ndarray:
    """The ctrl of a thrust filter that realizes the RPM lag (30) over one step of decay e^(-h/Tm):
    w1 = w_cmd + (w0 - w_cmd) decay, and act1 = act0 decay + ctrl (1 - decay) = ct w1^2."""
    w0 = np.sqrt(np.maximum(thrust, 0.0) / ct)
    w1 = rpm_command + (w0 - rpm_command) * decay
    return (ct * w1 * w1 - thrust * decay) / (1.0 - decay)


def oracle_model(af: Airframe, timestep: float = DEFAULT_TIMESTEP) -> mujoco.MjModel:
    """The airframe with built-in thrust-filter actuators (no plugin)."""
    spec = mujoco.MjSpec()
    spec.option.timestep = timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    spec.option.gravity = [0.0, 0.0, -af.g]
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    body = spec.worldbody.add_body(name="quad", pos=[0, 0, 1], ipos=[0, 0, 0], mass=af.mass,
                                   inertia=list(af.inertia), explicitinertial=True)
    body.add_freejoint()
    for i, pos in enumerate(af.rotor_positions):
        body.add_site(name=f"rotor{i + 1}", pos=pos.tolist())
        act = spec.add_actuator(name=f"rotor{i + 1}", target=f"rotor{i + 1}", trntype=mujoco.mjtTrn.mjTRN_SITE)
        act.dyntype = mujoco.mjtDyn.mjDYN_FILTEREXACT
        act.dynprm[0] = af.motor_time_constant
        act.gainprm[0] = 1.0
        act.gear = [0.0, 0.0, 1.0, 0.0, 0.0, float(af.yaw_gear[i])]
        act.actearly = True
    return spec.compile()


class NumpyRotorSimulator:
    """One drone stepped through the numpy rotor path (one control period per :meth:`step_rpm`)."""

    def __init__(self, af: Airframe | None = None, timestep: float = DEFAULT_TIMESTEP, motor_model: str = "rpm"):
        self.af = af or Airframe()
        self.model = oracle_model(self.af, timestep)
        self.data = mujoco.MjData(self.model)
        self.n_substeps = int(round(CONTROL_PERIOD / timestep))
        self.decay = math.exp(-timestep / self.af.motor_time_constant)
        self.motor_model = motor_model
        self.command = np.full(4, self.af.hover_rpm)
        self.force_world = np.zeros(3)
        self.torque_body = np.zeros(3)

    def reset(self, position=(0.0, 0.0, 1.0), euler=None, velocity=None, body_rates=None, rotor_rpm=None):
        qpos, qvel, rpm = initial_state_arrays(self.af, 1, position, euler, velocity, body_rates, rotor_rpm)
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:], self.data.qvel[:] = qpos[0], qvel[0]
        self.data.act[:] = self.data.ctrl[:] = self.af.ct * rpm[0] ** 2
        self.command = rpm[0].copy()

    def step_rpm(self, rpm_command) -> None:
        self.command = np.clip(np.asarray(rpm_command, float), self.af.rpm_min, self.af.rpm_max)
        d, ct = self.data, self.af.ct
        for _ in range(self.n_substeps):
            if self.motor_model == "rpm":
                d.ctrl[:] = rpm_lag_control(d.act, self.command, self.decay, ct)
            else:
                d.ctrl[:] = ct * self.command ** 2
            torque_b = gyroscopic_torque(d.qvel[3:6], self.rotor_rpm(), self.af.rotor_inertia) + self.torque_body
            d.xfrc_applied[1, :3] = self.force_world
            d.xfrc_applied[1, 3:] = rotation_matrix(d.qpos[3:7]) @ torque_b
            mujoco.mj_step(self.model, d)

    def rotor_rpm(self) -> np.ndarray:
        return np.sqrt(np.maximum(self.data.act, 0.0) / self.af.ct)

    def trajectory_row(self) -> np.ndarray:
        """(qpos, qvel, rotor rpm) as one vector."""
        return np.concatenate([self.data.qpos, self.data.qvel, self.rotor_rpm()])
