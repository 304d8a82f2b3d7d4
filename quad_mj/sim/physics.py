"""The physics core: kinematics, state readers and the batched simulator every front end steps.

The rotor model (motor lag (30), thrust (16), drag reaction, gyroscopic torque (18)) is MuJoCo's
own: the ``quad_mj.sim.rotor`` plugin (:mod:`quad_mj.sim.rotor`) runs it inside ``mj_step``. Every front
end (Simulator, dm_control task, gymnasium env, batched TorchRL env) commands rotor speeds
through :meth:`BatchSimulator.apply_rotor_command` and flies k control periods with one
:meth:`BatchSimulator.advance`, which returns the k states. All functions are batched over
leading axes and vectorized.

MuJoCo state layout of the free body: ``qpos = (x, y, z, qw, qx, qy, qz)``, ``qvel[0:3]`` the
inertial linear velocity, ``qvel[3:6]`` the body rate (P, Q, R); ``act`` the four rotor speeds
[RPM] (with ``motor_model='thrust'``, the four thrusts [N]) held by the actuators' filters.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Sequence

import mujoco
import numpy as np
from mujoco import batch as mj_batch

from quad_mj.sim.airframe import Airframe
from quad_mj.sim.mixer import Mixer, check_action
from quad_mj.sim.model import (BODY_NAME, CONTROL_PERIOD, DEFAULT_INTEGRATOR, DEFAULT_TIMESTEP, MOTOR_MODELS,  # noqa: F401
                               act_from_rpm, build_model, check_motor_model, rotor_rpm_from_act, thrust_from_rpm)

PLANT_FIELDS = ("body_mass", "body_inertia", "body_ipos", "site_pos", "actuator_gainprm", "actuator_gear",
                "actuator_dynprm", "actuator_ctrlrange")
"""The model fields a plant draw writes (:meth:`BatchSimulator.set_plant`; made per-simulation by
``Batch.expand``)."""


_RECORD = ("qpos", "qvel", "act", mujoco.mjtState.mjSTATE_TIME)
"""What :meth:`BatchSimulator.advance` records of each step (the keys of its record arrays)."""

_BAD_STATE_WARNINGS = [int(mujoco.mjtWarning.mjWARN_BADQPOS), int(mujoco.mjtWarning.mjWARN_BADQVEL),
                       int(mujoco.mjtWarning.mjWARN_BADQACC)]



# ---- kinematics -------------------------------------------------------------------------------

def rotation_matrix(quat: np.ndarray) -> np.ndarray:
    """R_ib of (12) from unit quaternions (..., 4) in MuJoCo's (w, x, y, z) order."""
    quat = np.asarray(quat)
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    xx, yy, zz, xy, xz, yz, wx, wy, wz = x * x, y * y, z * z, x * y, x * z, y * z, w * x, w * y, w * z
    r = np.empty(quat.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (yy + zz)
    r[..., 0, 1] = 2 * (xy - wz)
    r[..., 0, 2] = 2 * (xz + wy)
    r[..., 1, 0] = 2 * (xy + wz)
    r[..., 1, 1] = 1 - 2 * (xx + zz)
    r[..., 1, 2] = 2 * (yz - wx)
    r[..., 2, 0] = 2 * (xz - wy)
    r[..., 2, 1] = 2 * (yz + wx)
    r[..., 2, 2] = 1 - 2 * (xx + yy)
    return r


def euler_zyx(quat: np.ndarray) -> np.ndarray:
    """Z-Y-X Euler angles (phi, theta, psi) of (12) from (w, x, y, z) quaternions, (..., 3)."""
    quat = np.asarray(quat)
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    phi = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    theta = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    psi = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([phi, theta, psi], -1)


def quat_from_euler_zyx(euler: np.ndarray) -> np.ndarray:
    """(w, x, y, z) quaternion of R_ib = Rz(psi) Ry(theta) Rx(phi), the inverse of euler_zyx."""
    half = np.asarray(euler, dtype=np.float64) * 0.5
    phi, theta, psi = half[..., 0], half[..., 1], half[..., 2]
    cr, sr, cp, sp, cy, sy = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    return np.stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy], -1)


def body_velocity(quat: np.ndarray, world_velocity: np.ndarray) -> np.ndarray:
    """v_b = R_bi v_i = R_ib^T v_i: (U, V, W), the body-frame velocity of (22)-(23)."""
    r = rotation_matrix(quat)
    v = world_velocity
    return r[..., 0, :] * v[..., 0:1] + r[..., 1, :] * v[..., 1:2] + r[..., 2, :] * v[..., 2:3]


# ---- rotors -----------------------------------------------------------------------------------
# The rotor model itself (lag (30), thrust (16), drag reaction, gyroscopic torque (18)) runs in
# C inside MuJoCo's step: quad_mj/sim/rotor/rotor.c. Python only converts commands and reads state.

def world_wrench(quat: np.ndarray, force_world: np.ndarray, torque_body: np.ndarray) -> np.ndarray:
    """(..., 6) xfrc_applied (force, torque at the CoM, world frame) of the disturbances: the force
    F_dist of (17), given in the inertial frame, and the torque of (19)'s "+ [tau_x, tau_y, tau_z]",
    given in the body frame."""
    r = rotation_matrix(quat)
    wrench = np.empty(quat.shape[:-1] + (6,))
    wrench[..., :3] = force_world
    wrench[..., 3:] = (r[..., 0] * torque_body[..., 0:1] + r[..., 1] * torque_body[..., 1:2]
                       + r[..., 2] * torque_body[..., 2:3])
    return wrench


# ---- state ------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class QuadState:
    """The paper's 12 states (14) plus the realized rotor speeds; arrays, batched or not."""

    position: np.ndarray        # (X, Y, Z) inertial [m]
    euler: np.ndarray           # (phi, theta, psi) Z-Y-X [rad]
    body_velocity: np.ndarray   # (U, V, W) [m/s]
    body_rates: np.ndarray      # (P, Q, R) [rad/s]
    rotor_rpm: np.ndarray       # realized w_1..w_4 [RPM]
    quaternion: np.ndarray      # (w, x, y, z)
    velocity: np.ndarray        # inertial linear velocity [m/s]

    def as_vector(self) -> np.ndarray:
        """The paper's ordering of (14): (P, Q, R, phi, theta, psi, U, V, W, X, Y, Z)."""
        return np.concatenate([self.body_rates, self.euler, self.body_velocity, self.position], -1)


def read_state(qpos: np.ndarray, qvel: np.ndarray, rotor_rpm: np.ndarray) -> QuadState:
    """QuadState from (..., 7) qpos, (..., 6) qvel and (..., 4) realized rotor speeds [RPM]."""
    quat = qpos[..., 3:7]
    return QuadState(
        position=qpos[..., 0:3].copy(), euler=euler_zyx(quat),
        body_velocity=body_velocity(quat, qvel[..., 0:3]), body_rates=qvel[..., 3:6].copy(),
        rotor_rpm=np.array(rotor_rpm, dtype=np.float64), quaternion=quat.copy(),
        velocity=qvel[..., 0:3].copy())


def initial_state_arrays(airframe: Airframe, n: int, position=None, euler=None, velocity=None,
                         body_rates=None, rotor_rpm=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(qpos, qvel, rotor_rpm) of n drones; each argument broadcasts to (n, 3) or (n, 4).

    Defaults: at (0, 0, 1) m, level, at rest, rotors at hover speed. ``velocity`` is inertial.
    """
    fields = (("position", position, (0.0, 0.0, 1.0), 3), ("euler", euler, (0.0, 0.0, 0.0), 3),
              ("velocity", velocity, (0.0, 0.0, 0.0), 3), ("body_rates", body_rates, (0.0, 0.0, 0.0), 3),
              ("rotor_rpm", rotor_rpm, (airframe.hover_rpm,) * 4, 4))
    try:
        pos, eul, vel, rates, rpm = (_state_rows(default if value is None else value, n, width)
                                     for _, value, default, width in fields)
    except (ValueError, TypeError):
        pos = None
    if pos is None or not (np.isfinite(pos).all() and np.isfinite(eul).all() and np.isfinite(vel).all()
                           and np.isfinite(rates).all() and np.isfinite(rpm).all()):
        for name, value, default, width in fields:       # the first field at fault, named
            try:
                ok = np.isfinite(_state_rows(default if value is None else value, n, width)).all()
            except (ValueError, TypeError):
                ok = False
            if not ok:
                raise ValueError(f"reset: {name} must be finite and broadcast to ({n}, {width}), got {value!r}")
    if (rpm < 0).any():
        raise ValueError(f"reset: rotor_rpm must be >= 0, got {rotor_rpm!r}")
    qpos = np.empty((n, 7))
    qpos[:, 0:3] = pos
    qpos[:, 3:7] = quat_from_euler_zyx(eul)
    qvel = np.empty((n, 6))
    qvel[:, 0:3] = vel
    qvel[:, 3:6] = rates
    return qpos, qvel, np.array(rpm, dtype=np.float64)


def _state_rows(value, n: int, width: int) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    return arr if arr.shape == (n, width) else np.broadcast_to(arr, (n, width))


# ---- the batched simulator ---------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Periods:
    """The states after each of the k control periods of one :meth:`BatchSimulator.advance`.

    Arrays are (N, k, ...); they are the simulator's own buffers, overwritten by the next call
    (copy what you keep). A drone whose state went bad (NaN/inf, or a state MuJoCo found bad:
    it then resets that drone, so its ``time`` stops following ``start_time + (j + 1) period``)
    is diverged from that period on; the periods kernel checks both.
    """

    qpos: np.ndarray          # (N, k, 7)
    qvel: np.ndarray          # (N, k, 6)
    rotor_rpm: np.ndarray     # (N, k, 4) realized rotor speeds [RPM]
    act: np.ndarray           # (N, k, 4) the actuators' activations (= rotor_rpm for 'rpm')
    time: np.ndarray          # (N, k) simulation time after each period [s]
    start_time: np.ndarray    # (N,) before the first
    period: float = CONTROL_PERIOD     # the control period [s]


class MjDataBatch:
    """The part of ``mujoco.batch.Batch``'s interface the simulator uses, for one simulation on
    a plain MjData: ``mj_step`` in a loop costs a third of a one-simulation batch call, which
    matters when one drone is stepped one period at a time (the single gymnasium and dm_control
    envs). Same steps, same bits.

    ``data``: an existing MjData of ``model`` to step (a dm_control Physics' own); ``model`` is
    then this simulation's own, and :meth:`expand` gives views of it rather than of a copy."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData | None = None):
        self.model = model
        self.data = mujoco.MjData(model) if data is None else data
        self._own_model = data is not None
        self._state = (self.data.qpos, self.data.qvel, self.data.act)   # live views, made once
        self._out_views: tuple | None = None     # (out, its qpos, qvel, act, time views): the last rollout's

    def expand(self, name: str) -> np.ndarray:
        """A live (1, ...) view of a model field of this simulation's own copy of the model."""
        if not self._own_model:
            self.model, self._own_model = copy.copy(self.model), True
        return getattr(self.model, name)[None]

    def set_const(self, ids=None) -> None:
        """``mj_setConst`` of the simulation's model, keeping its state (``mj_setConst`` leaves
        ``qpos`` at ``qpos0``; ``Batch.set_const`` keeps it)."""
        qpos = self.data.qpos.copy()
        mujoco.mj_setConst(self.model, self.data)
        self.data.qpos[:] = qpos

    def bind(self, name: str) -> np.ndarray:
        """A live (1, ...) view of an MjData array field."""
        value = getattr(self.data, name)
        if not isinstance(value, np.ndarray):
            raise ValueError(f"MjDataBatch binds array fields only, not {name!r}")
        return value.reshape((1,) + value.shape)

    @property
    def time(self) -> np.ndarray:
        return np.array([self.data.time])

    @property
    def warning(self) -> np.ndarray:
        return np.array([[[w.number, w.lastinfo] for w in self.data.warning]])

    def reset(self, ids=None, stage=mujoco.mjtStage.mjSTAGE_NONE) -> None:
        mujoco.mj_resetData(self.model, self.data)

    def rollout(self, nstep: int, record, out: dict) -> dict:
        m, d = self.model, self.data
        views = self._out_views
        if views is None or views[0] is not out:      # the record arrays' views, made once per ``out``
            views = self._out_views = (out, out["qpos"][0], out["qvel"][0], out["act"][0],
                                       out[mujoco.mjtState.mjSTATE_TIME][0, :, 0])
        _, qpos, qvel, act, time = views
        d_qpos, d_qvel, d_act = self._state
        for j in range(nstep):
            mujoco.mj_step(m, d)
            qpos[j], qvel[j], act[j], time[j] = d_qpos, d_qvel, d_act, d.time
        return out

    def get_data(self, sim: int) -> mujoco.MjData:
        return self.data


def _check_given_model(model: mujoco.MjModel | None, data: mujoco.MjData | None, num_drones: int,
                       timestep: float, action_latency: int, movable_com: bool) -> None:
    """Refuse a ``model``/``data`` pair :class:`BatchSimulator` cannot fly as it would its own."""
    if model is None or data is None:
        raise ValueError("BatchSimulator: give both model and data, or neither")
    if num_drones != 1:
        raise ValueError(f"BatchSimulator: an existing model and data fly one drone, not {num_drones}")
    if model.opt.timestep != timestep:
        raise ValueError(f"BatchSimulator: the model's timestep {model.opt.timestep} is not {timestep}")
    if (model.nhistory > 0) != (action_latency > 0):
        raise ValueError(f"BatchSimulator: the model was built with{'' if model.nhistory else 'out'} an "
                         f"actuator delay; action_latency={action_latency} needs one built with "
                         f"build_model(..., action_latency={action_latency})")
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, BODY_NAME)
    if movable_com and body >= 0 and model.body_simple[body]:
        raise ValueError("BatchSimulator: movable_com=True needs a model built with build_model(..., movable_com=True)")


class BatchSimulator:
    """N quadcopters of one airframe, stepped together in C by ``mujoco.batch``.

    The rotor model is MuJoCo's own (the ``quad_mj.sim.rotor`` plugin): the commanded rotor speeds
    are the actuators' ctrl, held until changed, and :meth:`advance` runs k control periods for
    all drones in one multi-threaded call, returning every period's state. Results are
    bit-identical whatever ``nthread`` is (mujoco.batch guarantees it).

    ``model`` and ``data`` (one drone only): fly this existing model and its MjData instead of a
    model built here, e.g. a dm_control Physics' own (built by :func:`build_model` with this
    simulator's airframe and options, ``scene=True`` allowed); plant draws are written into
    ``model`` itself.
    """

    def __init__(self, airframe: Airframe | None = None, num_drones: int = 1, *,
                 timestep: float = DEFAULT_TIMESTEP, integrator: str = DEFAULT_INTEGRATOR,
                 nthread: int | None = None, floor: bool = False, motor_model: str = "rpm",
                 action_latency: int = 0, movable_com: bool = False,
                 model: mujoco.MjModel | None = None, data: mujoco.MjData | None = None):
        self.airframe = airframe or Airframe()
        self.motor_model = check_motor_model(self.airframe, motor_model)
        if isinstance(num_drones, bool) or int(num_drones) != num_drones or int(num_drones) < 1:
            raise ValueError(f"num_drones must be an integer >= 1, got {num_drones!r}")
        self.num_drones = int(num_drones)
        self.n_substeps = int(round(CONTROL_PERIOD / timestep))
        if abs(self.n_substeps * timestep - CONTROL_PERIOD) > 1e-12:
            raise ValueError(f"timestep {timestep} must divide the control period {CONTROL_PERIOD} s")
        if motor_model in ("rpm", "command") and integrator != "Euler":
            raise ValueError(f"integrator {integrator!r}: motor_model={motor_model!r} needs integrator='Euler' "
                             "(MuJoCo integrates the motor lag (30) exactly only there; RK4 is about 3 % off)")
        if model is None and data is None:
            self.model = build_model(self.airframe, timestep=timestep, integrator=integrator, floor=floor,
                                     motor_model=motor_model, action_latency=action_latency,
                                     movable_com=movable_com)
        else:
            _check_given_model(model, data, self.num_drones, timestep, action_latency, movable_com)
            self.model = model
        self.action_latency = int(action_latency)
        if nthread is None:
            nthread = 1 if self.num_drones < 256 else 0
        self.batch = (MjDataBatch(self.model, data) if self.num_drones == 1
                      else mj_batch.Batch(self.model, self.num_drones, nthread=nthread))
        self._qpos = self.batch.bind("qpos")
        self._qvel = self.batch.bind("qvel")
        self._act = self.batch.bind("act")
        self._ctrl = self.batch.bind("ctrl")
        self._time = None if self.num_drones == 1 else self.batch.bind("time")
        self._xfrc = self.batch.bind("xfrc_applied")
        self._history = self.batch.bind("history") if self.model.nhistory else None
        self._history_scratch: mujoco.MjData | None = None
        self._plant: dict[str, np.ndarray] | None = None
        self._body = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, BODY_NAME)
        self._records: dict[int, dict] = {}
        self._rpm_command = np.full((self.num_drones, 4), self.airframe.hover_rpm)
        self.version = 0
        """Counts the resets and advances: what was computed from the state at one count holds
        until the next."""
        self.force_world = np.zeros((self.num_drones, 3))
        """Disturbance force F_dist of (17), inertial frame [N] (set with :meth:`set_disturbance`)."""
        self.torque_body = np.zeros((self.num_drones, 3))
        """Disturbance torque of (19), body frame [N m] (set with :meth:`set_disturbance`)."""
        self._disturbed = False
        self.reset()

    @property
    def time(self) -> np.ndarray:
        return self.batch.time if self._time is None else self._time.reshape(self.num_drones).copy()

    def reset(self, ids: Sequence[int] | np.ndarray | None = None, *, position=None, euler=None,
              velocity=None, body_rates=None, rotor_rpm=None) -> None:
        """Reset drones ``ids`` (all by default); rotors commanded and spinning at ``rotor_rpm``."""
        idx = np.arange(self.num_drones) if ids is None else np.asarray(ids, dtype=np.int64).reshape(-1)
        if idx.size == 0:
            return
        qpos, qvel, rpm = initial_state_arrays(self.airframe, idx.size, position, euler, velocity,
                                               body_rates, rotor_rpm)
        self.version += 1
        self.batch.reset(idx, stage=mujoco.mjtStage.mjSTAGE_NONE)
        self._qpos[idx] = qpos
        self._qvel[idx] = qvel
        act = act_from_rpm(rpm, self.airframe, self.motor_model)
        self._act[idx] = act
        self._ctrl[idx] = act
        self._rpm_command[idx] = rpm
        if self._history is not None:        # the delayed commands before t = 0: the reset's
            for i in idx:
                self._history[i] = self._ctrl_history(self._ctrl[i])
        if self._disturbed:
            self.set_disturbance(0.0, 0.0, idx)

    def _ctrl_history(self, ctrl: np.ndarray) -> np.ndarray:
        """MuJoCo's actuator history buffer of a drone reset at t = 0 whose command was ``ctrl``
        all along (the delayed actuators then see it until a new command has come through)."""
        if self._history_scratch is None:    # one scratch MjData, not one per reset
            self._history_scratch = mujoco.MjData(self.model)
        data = self._history_scratch
        for a in range(self.model.nu):
            n = int(self.model.actuator_history[a, 0]) if self.model.actuator_history.ndim == 2 else 0
            if n > 0:
                mujoco.mj_initCtrlHistory(self.model, data, a, None, np.full((n, 1), ctrl[a]))
        return data.history.copy()

    def set_plant(self, ids, values: dict) -> None:
        """Give drones ``ids`` their own plant: ``values`` from
        :func:`quad_mj.tasks.sim2real.plant_draw_fields`, one dict per drone, written into per-drone
        copies of the model fields (``mujoco.batch.Batch.expand``), then ``mj_setConst``."""
        if self._plant is None:
            self._plant = {name: self.batch.expand(name) for name in PLANT_FIELDS}
            self._sites = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, f"rotor{k + 1}") for k in range(4)]
        f, body = self._plant, self._body
        for i, v in zip(np.asarray(ids).reshape(-1), values):
            f["body_mass"][i, body] = v["body_mass"]
            f["body_inertia"][i, body] = v["body_inertia"]
            f["body_ipos"][i, body] = v["body_ipos"]
            f["site_pos"][i, self._sites] = v["site_pos"]
            f["actuator_gainprm"][i, :, 0] = v["ct"]
            f["actuator_gear"][i, :, 5] = -v["spin"] * v["cq"] / v["ct"]
            f["actuator_dynprm"][i, :, 0] = v["tm"]
            f["actuator_dynprm"][i, :, 1] = v["tm_down"]
            if self.motor_model == "rpm":
                f["actuator_ctrlrange"][i] = v["rpm_range"]
            elif self.motor_model == "thrust":
                f["actuator_ctrlrange"][i] = v["ct"][:, None] * v["rpm_range"][None] ** 2
            else:   # the drawn curve is the nominal one scaled by the drawn c_t; the nominal map commands it
                scale = np.asarray(v["ct"], dtype=np.float64) / self.airframe.ct
                f["actuator_gainprm"][i, :, 3:6] = scale[:, None] * np.asarray(self.airframe.thrust_curve.as_tuple())
                f["actuator_ctrlrange"][i] = act_from_rpm(np.broadcast_to(v["rpm_range"], (4, 2)), self.airframe,
                                                          "command")
        self.batch.set_const(np.asarray(ids).reshape(-1))

    def set_disturbance(self, force_world=0.0, torque_body=0.0, ids=None) -> None:
        """Hold an external force (17), inertial frame [N], and torque of (19), body frame [N m],
        on drones ``ids`` (all by default), until changed; a reset clears them. Over one
        :meth:`advance` the torque is held in the world frame, rotated at the attitude the call
        starts from (exact for one period per call)."""
        idx = slice(None) if ids is None else np.asarray(ids, dtype=np.int64).reshape(-1)
        self.force_world[idx] = check_action(np.broadcast_to(force_world, (3,)) if np.ndim(force_world) == 0
                                             else force_world, 3, "force_world")
        self.torque_body[idx] = check_action(np.broadcast_to(torque_body, (3,)) if np.ndim(torque_body) == 0
                                             else torque_body, 3, "torque_body")
        self._disturbed = bool(self.force_world.any() or self.torque_body.any())
        if not self._disturbed:
            self._xfrc[:, self._body] = 0.0

    def apply_rotor_command(self, rpm_command: np.ndarray) -> None:
        """Command the (N, 4) rotor speeds, clamped to [rpm_min, rpm_max], held until changed."""
        self.command_clamped(np.clip(rpm_command, self.airframe.rpm_min, self.airframe.rpm_max))

    def command_clamped(self, rpm_command: np.ndarray) -> None:
        """:meth:`apply_rotor_command` of speeds already within [rpm_min, rpm_max] (the mixer's)."""
        self._rpm_command[:] = rpm_command
        self._ctrl[:] = rpm_command if self.motor_model == "rpm" else act_from_rpm(rpm_command, self.airframe,
                                                                                    self.motor_model)

    @property
    def rpm_command(self) -> np.ndarray:
        """The (N, 4) commanded rotor speeds [RPM] (after clamping)."""
        return self._rpm_command

    def step_rpm(self, rpm_command) -> None:
        """Hold the (N, 4) commanded rotor speeds [RPM] for one control period Ts."""
        rpm = check_action(rpm_command, 4, "rpm_command")
        if rpm.shape not in ((4,), (self.num_drones, 4)):
            raise ValueError(f"rpm_command must have shape ({self.num_drones}, 4) or (4,), got {rpm.shape}")
        if np.any(rpm < 0):
            raise ValueError("rpm_command must be >= 0 RPM")
        self.apply_rotor_command(np.broadcast_to(rpm, (self.num_drones, 4)))
        self.advance()

    def _buffers(self, periods: int) -> tuple[dict, Periods]:
        """The rollout's record arrays for ``periods`` periods, and the :class:`Periods` views of
        them that :meth:`advance` returns (the same objects every call of that length)."""
        cached = self._records.get(periods)
        if cached is None:
            n, nstep = self.num_drones, periods * self.n_substeps
            rec = {"qpos": np.empty((n, nstep, self.model.nq)), "qvel": np.empty((n, nstep, self.model.nv)),
                   "act": np.empty((n, nstep, self.model.na)), mujoco.mjtState.mjSTATE_TIME: np.empty((n, nstep, 1))}
            sub = slice(self.n_substeps - 1, None, self.n_substeps)   # the state at each period's end
            qpos, qvel, act = (np.ascontiguousarray(rec[key][:, sub]) if self.n_substeps > 1 else rec[key]
                               for key in ("qpos", "qvel", "act"))
            rotor = act if self.motor_model == "rpm" else np.empty_like(act)
            time = rec[mujoco.mjtState.mjSTATE_TIME][:, :, 0]
            time = np.ascontiguousarray(time[:, sub]) if self.n_substeps > 1 else time
            cached = self._records[periods] = (rec, Periods(qpos, qvel, rotor, act, time, np.zeros(n),
                                                            self.n_substeps * self.model.opt.timestep))
        return cached

    def advance(self, periods: int = 1) -> Periods:
        """Fly ``periods`` control periods with the current commands, in one call into MuJoCo;
        returns the state after each (buffers reused by the next call of the same length)."""
        if self._disturbed:
            self._xfrc[:, self._body] = world_wrench(self._qpos[:, 3:7], self.force_world, self.torque_body)
        periods = int(periods)
        self.version += 1
        rec, out = self._buffers(periods)
        if self._time is None:
            out.start_time[0] = self.batch.data.time     # one drone: no (1,) array built per call
        else:
            out.start_time[:] = self._time.reshape(self.num_drones)
        self.batch.rollout(periods * self.n_substeps, record=_RECORD, out=rec)
        if self.n_substeps > 1:
            sub = slice(self.n_substeps - 1, None, self.n_substeps)
            for key, view in (("qpos", out.qpos), ("qvel", out.qvel), ("act", out.act)):
                view[:] = rec[key][:, sub]
            out.time[:] = rec[mujoco.mjtState.mjSTATE_TIME][:, sub, 0]
        if self.motor_model != "rpm":
            out.rotor_rpm[:] = rotor_rpm_from_act(out.act, self.airframe, self.motor_model)
        return out

    def _warning_count(self) -> np.ndarray:
        return self.batch.warning[:, _BAD_STATE_WARNINGS, 0].sum(axis=1)

    def diverged(self) -> np.ndarray:
        """(N,) bool: MuJoCo found a NaN/inf/huge state this episode (and reset that drone's
        data), or the state is not finite."""
        bad_warnings = self._warning_count() > 0
        finite = (np.isfinite(self._qpos).all(1) & np.isfinite(self._qvel).all(1)
                  & np.isfinite(self._act).all(1))
        return bad_warnings | ~finite

    def step_action(self, action, mixer: Mixer) -> np.ndarray:
        """Action2RPM then one control period; returns the commanded rotor speeds."""
        rpm = mixer(action)
        self.apply_rotor_command(np.broadcast_to(rpm, (self.num_drones, 4)))
        self.advance()
        return rpm

    @property
    def rotor_rpm(self) -> np.ndarray:
        """(N, 4) realized rotor speeds [RPM]."""
        return rotor_rpm_from_act(self._act, self.airframe, self.motor_model)

    def rotor_rpm_of(self, ids: np.ndarray) -> np.ndarray:
        """:attr:`rotor_rpm` of drones ``ids`` only."""
        return rotor_rpm_from_act(self._act[ids], self.airframe, self.motor_model)

    def state(self) -> QuadState:
        return read_state(self._qpos, self._qvel, self.rotor_rpm)

    @property
    def qpos(self) -> np.ndarray:
        return self._qpos

    @property
    def qvel(self) -> np.ndarray:
        return self._qvel

    @property
    def act(self) -> np.ndarray:
        return self._act


class Simulator:
    """One quadcopter: the low-level public API for open-loop experiments and identification.

    >>> sim = Simulator()
    >>> sim.reset(position=(0.0, 0.0, 1.0))
    >>> sim.step_rpm([4200.0, 4100.0, 4000.0, 4100.0])
    >>> sim.step_action([0.1, 0.0, 0.2, 0.0])
    >>> s = sim.state()

    It is a :class:`BatchSimulator` of one drone, so it shares the batched env's code path.
    ``mixer`` is the Action2RPM used by :meth:`step_action`; by default all four channels
    unlocked with the paper's alpha_T = 0.2 and tau_scale = (0, 0.001, 0) N m.
    """

    def __init__(self, airframe: Airframe | None = None, *, mixer: Mixer | None = None, **kwargs):
        self._core = BatchSimulator(airframe, 1, **kwargs)
        self.airframe = self._core.airframe
        self.mixer = mixer or Mixer(self.airframe)
        if self.mixer.airframe != self.airframe:
            raise ValueError("Simulator: mixer.airframe differs from the simulator's airframe")

    @property
    def model(self) -> mujoco.MjModel:
        return self._core.model

    @property
    def time(self) -> float:
        return float(self._core.time[0])

    def reset(self, position=(0.0, 0.0, 1.0), euler=None, velocity=None, body_rates=None,
              rotor_rpm=None) -> None:
        self._core.reset(position=position, euler=euler, velocity=velocity,
                         body_rates=body_rates, rotor_rpm=rotor_rpm)

    def step_rpm(self, rpm) -> None:
        self._core.step_rpm(rpm)

    def step_action(self, action) -> np.ndarray:
        """Action of the mixer's unlocked channels -> Action2RPM -> one Ts; returns the RPM."""
        return self._core.step_action(np.reshape(action, (1, -1)), self.mixer)[0]

    def set_disturbance(self, force_world=(0.0, 0.0, 0.0), torque_body=(0.0, 0.0, 0.0)) -> None:
        """External force (17) in the inertial frame [N] and torque of (19) in the body frame."""
        self._core.set_disturbance(force_world, torque_body, [0])

    def state(self) -> QuadState:
        s = self._core.state()
        return QuadState(**{f.name: getattr(s, f.name)[0] for f in dataclasses.fields(s)})
