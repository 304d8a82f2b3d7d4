"""Software in the loop: the exported Crazyflie controller (:mod:`quad_mj.deploy.crazyflie`),
compiled on this host, flying the simulated quadcopter at the firmware's 1 kHz tick.

:func:`compile_app` builds the app's sources with ``-DQUAD_MJ_SIL`` and a small harness into a
shared library; :class:`SilController` calls it through ctypes, one stabilizer tick at a time, with
the firmware's structs filled from the MuJoCo state in the firmware's units (position [m], world
velocity [m/s], the attitude quaternion as x, y, z, w, the gyro in deg/s).
:func:`fly_firmware` flies it on a 1 ms MuJoCo model: each tick the controller's
``normalizedForces`` of motors M1..M4 become per-rotor forces ``f THRUST_MAX`` as the firmware's
thrust curve makes them, hence rotor speed commands ``sqrt(F / ct)``, on the actuator of the rotor
at each motor's place (front-right, rear-right, rear-left, front-left: found from the model's
rotor sites, not from the exporter's table). :func:`fly_python` flies the same start with the
torch policy, deciding at the same ticks, as quad_mj's environment does (:mod:`quad_mj.envs.core`).
"""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
from pathlib import Path

import mujoco
import numpy as np

from quad_mj.deploy.crazyflie import MOTOR_QUADRANTS, THRUST_MAX, TICK
from quad_mj.envs.periods import kinematics_now
from quad_mj.sim.model import CONTROL_PERIOD, ROTOR_NAMES, build_model
from quad_mj.sim.physics import act_from_rpm, quat_from_euler_zyx, rotor_rpm_from_act
from quad_mj.tasks.task import Task, integrate_error, observation, shift_action_history

HARNESS_C = r"""/* quad_mj SIL harness: one stabilizer tick of the exported controller from flat arrays. */
#include <string.h>

#include "quad_mj_firmware.h"
#include "quad_mj_controller.h"

int quad_mj_sil_tick(const double *in, uint32_t step, float *forces);

/* in: position (3) [m], world velocity (3) [m/s], quaternion x, y, z, w (4), gyro (3) [deg/s],
 * setpoint position (3) [m], whether the setpoint is absolute (1). Returns the control mode. */
int quad_mj_sil_tick(const double *in, uint32_t step, float *forces) {
  state_t state;
  sensorData_t sensors;
  setpoint_t setpoint;
  control_t control;
  memset(&state, 0, sizeof(state));
  memset(&sensors, 0, sizeof(sensors));
  memset(&setpoint, 0, sizeof(setpoint));
  memset(&control, 0, sizeof(control));
  state.position.x = (float)in[0];
  state.position.y = (float)in[1];
  state.position.z = (float)in[2];
  state.velocity.x = (float)in[3];
  state.velocity.y = (float)in[4];
  state.velocity.z = (float)in[5];
  state.attitudeQuaternion.x = (float)in[6];
  state.attitudeQuaternion.y = (float)in[7];
  state.attitudeQuaternion.z = (float)in[8];
  state.attitudeQuaternion.w = (float)in[9];
  sensors.gyro.x = (float)in[10];
  sensors.gyro.y = (float)in[11];
  sensors.gyro.z = (float)in[12];
  setpoint.position.x = (float)in[13];
  setpoint.position.y = (float)in[14];
  setpoint.position.z = (float)in[15];
  setpoint.mode.x = setpoint.mode.y = setpoint.mode.z = in[16] != 0.0 ? modeAbs : modeDisable;
  controllerOutOfTree(&control, &setpoint, &sensors, &state, step);
  for (int m = 0; m < 4; m++) forces[m] = control.normalizedForces[m];
  return (int)control.controlMode;
}
"""

STRICT_FLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wshadow", "-Wmissing-prototypes",
                "-Wstrict-prototypes", "-Wdouble-promotion", "-Wconversion")
"""The warnings the app's sources must compile without (the firmware itself builds with -Werror)."""


def compiler() -> str | None:
    """gcc (or cc) on this host, or None."""
    return shutil.which("gcc") or shutil.which("cc")


def compile_app(app: str | Path, out: str | Path, flags: tuple[str, ...] = STRICT_FLAGS,
                defines: tuple[str, ...] = ()) -> Path:
    """The shared library of the app's ``src/`` and :data:`HARNESS_C`, built with ``-DQUAD_MJ_SIL``,
    ``flags`` and ``-D`` of each of ``defines`` (e.g. ``QUAD_MJ_NO_GUARD``: no disarming outside the
    task's bounds); raises RuntimeError with the compiler's messages when it does not compile."""
    cc = compiler()
    if cc is None:
        raise RuntimeError("no C compiler (gcc or cc) on this host")
    app, out = Path(app), Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    harness = out.with_name(out.stem + "_harness.c")
    harness.write_text(HARNESS_C)
    src = app / "src"
    cmd = [cc, *flags, "-DQUAD_MJ_SIL", *(f"-D{d}" for d in defines), "-fPIC", "-shared", f"-I{src}", str(src / "quad_mj_policy.c"),
           str(src / "quad_mj_controller.c"), str(harness), "-o", str(out), "-lm"]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode:
        raise RuntimeError(f"the Crazyflie app in {app} does not compile ({' '.join(cmd)}):\n{done.stderr}")
    return out


class SilController:
    """The compiled controller: :meth:`tick` is one ``controllerOutOfTree`` call; ``arm``, the goal
    offset and the last observation are the app's own variables (params ``quadmj.*``)."""

    def __init__(self, library: str | Path):
        self.lib = ctypes.CDLL(str(library))
        self.lib.quad_mj_sil_tick.argtypes = [ctypes.POINTER(ctypes.c_double), ctypes.c_uint32,
                                              ctypes.POINTER(ctypes.c_float)]
        self.lib.quad_mj_sil_tick.restype = ctypes.c_int
        self._in = (ctypes.c_double * 17)()
        self._forces = (ctypes.c_float * 4)()
        self._arm = ctypes.c_uint8.in_dll(self.lib, "quadMjArm")
        self.goal_offset = (ctypes.c_float * 3).in_dll(self.lib, "quadMjGoalOffset")
        self.init()

    def init(self) -> None:
        """``controllerOutOfTreeInit``: what the firmware calls when the controller is selected."""
        self.lib.controllerOutOfTreeInit()

    @property
    def armed(self) -> bool:
        return bool(self._arm.value)

    @armed.setter
    def armed(self, value: bool) -> None:
        self._arm.value = 1 if value else 0

    @property
    def trips(self) -> int:
        return ctypes.c_uint8.in_dll(self.lib, "quadMjTrips").value

    def observation(self, size: int) -> np.ndarray:
        """The last observation the policy saw (``size`` floats)."""
        return np.ctypeslib.as_array((ctypes.c_float * size).in_dll(self.lib, "quadMjObs")).copy()

    def action(self) -> np.ndarray:
        """The last full action (a_T, a_tau_x, a_tau_y, a_tau_z)."""
        return np.ctypeslib.as_array((ctypes.c_float * 4).in_dll(self.lib, "quadMjAction")).copy()

    def tick(self, qpos: np.ndarray, qvel: np.ndarray, step: int, setpoint=None) -> tuple[np.ndarray, int]:
        """One tick from MuJoCo's (7,) qpos and (6,) qvel: (normalized forces of M1..M4, control mode).
        ``setpoint``: an absolute position for the commander's setpoint, or None (no position)."""
        v = self._in
        v[0], v[1], v[2] = qpos[0], qpos[1], qpos[2]
        v[3], v[4], v[5] = qvel[0], qvel[1], qvel[2]
        v[6], v[7], v[8], v[9] = qpos[4], qpos[5], qpos[6], qpos[3]         # (w, x, y, z) -> x, y, z, w
        v[10], v[11], v[12] = (math.degrees(qvel[3]), math.degrees(qvel[4]), math.degrees(qvel[5]))
        if setpoint is None:
            v[13] = v[14] = v[15] = v[16] = 0.0
        else:
            v[13], v[14], v[15], v[16] = float(setpoint[0]), float(setpoint[1]), float(setpoint[2]), 1.0
        mode = self.lib.quad_mj_sil_tick(v, ctypes.c_uint32(step), self._forces)
        return np.ctypeslib.as_array(self._forces).copy(), mode


def motor_actuators(model: mujoco.MjModel) -> list[int]:
    """The actuator of the rotor at each firmware motor's place, M1..M4 (front-right, rear-right,
    rear-left, front-left), from the rotor sites' positions in the model."""
    order = []
    for qx, qy in MOTOR_QUADRANTS:
        found = [i for i, name in enumerate(ROTOR_NAMES)
                 if np.sign(model.site(name).pos[0]) == qx and np.sign(model.site(name).pos[1]) == qy]
        if len(found) != 1:
            raise ValueError(f"no single rotor site in the quadrant ({qx}, {qy}) of the model")
        order.append(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, ROTOR_NAMES[found[0]]))
    return order


def start_state(airframe, start: dict, motor_model: str = "rpm") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(qpos, qvel, act) of a start {position, euler, velocity (world), body_rates}, rotors at hover."""
    qpos = np.concatenate([np.asarray(start["position"], float), quat_from_euler_zyx(np.asarray(start["euler"], float))])
    qvel = np.concatenate([np.asarray(start.get("velocity", (0, 0, 0)), float),
                           np.asarray(start.get("body_rates", (0, 0, 0)), float)])
    act = act_from_rpm(np.full(4, airframe.hover_rpm), airframe, motor_model)
    return qpos, qvel, act


def fly_firmware(controller: SilController, airframe, start: dict, goal, seconds: float, *,
                 motor_model: str = "rpm", setpoint: bool = True, thrust_max: float = THRUST_MAX,
                 decision_ticks: int | None = None, obs_dim: int | None = None) -> dict:
    """Fly the compiled controller, armed from the first tick, for ``seconds`` on a 1 ms model of
    ``airframe`` from ``start``. The goal is the commander's absolute setpoint (``setpoint=True``)
    or, without one, the app's own (armed position + goal offset). Returns the positions after
    each tick (n, 3), the normalized forces of M1..M4 (n, 4), the control modes (n,) and, given
    ``decision_ticks`` and ``obs_dim``, the MuJoCo state (qpos, qvel, act) the controller saw at
    each decision with the observation and full action it made there."""
    model = build_model(airframe, timestep=TICK, motor_model=motor_model)
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:], data.act[:] = start_state(airframe, start, motor_model)
    data.ctrl[:] = data.act
    mujoco.mj_forward(model, data)
    actuators = motor_actuators(model)
    n = int(round(seconds / TICK))
    positions, forces, modes = np.empty((n, 3)), np.empty((n, 4)), np.empty(n, int)
    decisions = {"qpos": [], "qvel": [], "act": [], "observation": [], "action": [], "forces": []}
    controller.init()
    controller.armed = True
    target = np.asarray(goal, float) if setpoint else None
    for t in range(n):
        deciding = decision_ticks is not None and t % decision_ticks == 0
        if deciding:
            for key in ("qpos", "qvel", "act"):
                decisions[key].append(getattr(data, key).copy())
        f, mode = controller.tick(data.qpos, data.qvel, t + 1, target)
        if deciding:
            decisions["observation"].append(controller.observation(obs_dim))
            decisions["action"].append(controller.action())
            decisions["forces"].append(f)
        force = np.clip(f.astype(np.float64), 0.0, 1.0) * thrust_max      # the firmware's clip, then its curve
        rpm = np.sqrt(force / airframe.ct)
        data.ctrl[actuators] = act_from_rpm(rpm, airframe, motor_model)
        mujoco.mj_step(model, data)
        positions[t], forces[t], modes[t] = data.qpos[0:3], f, mode
    out = {"positions": positions, "forces": forces, "modes": modes, "actuators": actuators}
    if decision_ticks is not None:
        out["decisions"] = {key: np.array(value) for key, value in decisions.items()}
    return out


def fly_python(policy, task: Task, airframe, start: dict, goal, seconds: float, *, motor_model: str = "rpm",
               rounding_seed: int | None = None) -> dict:
    """Fly ``policy`` (numpy (1, obs) -> (1, k)) on the same 1 ms model from ``start`` to ``goal``,
    one decision every ``task.action_repeat`` control periods, keeping the previous action, the
    action history and the error integral as :class:`quad_mj.envs.core.QuadTaskCore` keeps them.
    Returns the positions after each 1 ms step (n, 3) and the full action of each decision.

    ``rounding_seed``: move every observation entry one float32 step up or down at random (this
    seed's), the size of the rounding a float32 controller makes: how far apart two flights that
    differ only by rounding end up is what the policy's own closed loop permits (:func:`rounding_envelope`)."""
    model = build_model(airframe, timestep=TICK, motor_model=motor_model)
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:], data.act[:] = start_state(airframe, start, motor_model)
    data.ctrl[:] = data.act
    mujoco.mj_forward(model, data)
    mixer = task.mixer(airframe)
    goal = np.asarray(goal, float)[None]
    k = task.action_repeat
    per_decision = int(round(k * CONTROL_PERIOD / TICK))
    n = int(round(seconds / TICK))
    previous = np.zeros((1, 4))
    history = np.zeros((1, task.action_history, 4)) if task.action_history else None
    integral = np.zeros((1, 3)) if task.error_integral else None
    positions, actions = np.empty((n, 3)), []
    rng = None if rounding_seed is None else np.random.default_rng(rounding_seed)
    for t in range(n):
        if t % per_decision == 0:
            kin = kinematics_now(data.qpos[None], data.qvel[None], goal)
            if integral is not None and t > 0:
                integral = integrate_error(integral, kin[:, 0:3], k * CONTROL_PERIOD, task.error_integral,
                                           task.error_integral_radius)
            rotor = rotor_rpm_from_act(data.act[None], airframe, motor_model) if task.rotor_speed_observation \
                else None
            obs = observation(kin[:, 0:3], kin[:, 3:6], kin[:, 6:9], kin[:, 9:12], previous, rotor,
                              airframe.hover_rpm, task.position_error_clip, history, integral)
            if rng is not None:
                obs = np.nextafter(obs, np.where(rng.random(obs.shape) < 0.5, -np.inf, np.inf).astype(np.float32))
            action = np.asarray(policy(obs), float).reshape(1, task.action_dim)
            full, rpm = mixer.command(action)
            if history is not None:
                shift_action_history(history, previous)
            previous = full
            actions.append(full[0].copy())
            data.ctrl[:] = act_from_rpm(rpm[0], airframe, motor_model)
        mujoco.mj_step(model, data)
        positions[t] = data.qpos[0:3]
    return {"positions": positions, "actions": np.array(actions)}


def rounding_envelope(policy, task: Task, airframe, start: dict, goal, seconds: float, reference: np.ndarray, *,
                      motor_model: str = "rpm", seeds: tuple[int, ...] = (0, 1, 2)) -> np.ndarray:
    """(n,) how far flights of the same start that differ from ``reference`` (:func:`fly_python`'s
    positions) only by float32-sized rounding of each observation drift from it, the largest so far
    at each step [m]: ~1e-7 m for a policy whose closed loop damps small differences, growing where
    the policy's own flight is chaotic (there, no float32 controller can follow a float64 flight)."""
    drift = np.zeros(len(reference))
    for seed in seeds:
        twin = fly_python(policy, task, airframe, start, goal, seconds, motor_model=motor_model,
                          rounding_seed=seed)["positions"]
        drift = np.maximum(drift, np.abs(twin - reference).max(axis=1))
    return np.maximum.accumulate(drift)
