"""A quad_mj policy flown in an independent simulator: L2F's Crazyflie (``quad-mj crosscheck``).

L2F ("learning to fly", the ``l2f`` package of rl-tools, Eschmann et al.) is the simulator whose
policies fly real Crazyflies. Its Crazyflie is not quad_mj's plant: a quadratic thrust curve of
the normalized motor command instead of c_t w^2, the motor lag on that command (quad_mj's
``motor_model='command'`` models these two as L2F does), no gyroscopic term, RK4 at its own
step, its own initial states. A policy that holds its goals in both has learnt the quadcopter,
not MuJoCo's model of it. The simulator is flown as the package builds
it (nominal parameters, no noise, no disturbance, no domain randomization).

What the adapter does (:class:`L2FAdapter`, :class:`ObservationBuilder`, :func:`fly_l2f`):

* **Starts and goals.** Each flight starts from a state of L2F's own initial-state sampler
  (``sample_initial_state``, the package's compiled ``init_90_deg``: position uniform in
  +-0.5 m per axis, attitude a rotation of up to 1 rad about a uniformly drawn axis, linear
  velocity uniform in +-1 m/s and body rates in +-1 rad/s per axis, each motor state uniform in
  [0, 0.5] of the normalized range (below hover, 0.806); one flight in ten at the origin, level
  and at rest), drawn in order from one L2F generator seeded with ``seed``. The goal is the
  origin, L2F's convention (the policy sees the position error p - goal, so a goal anywhere is
  the same flight). The flight lasts the task's horizon (10 s) or ``horizon``.
* **The observation**, exactly as quad_mj builds it (:func:`quad_mj.tasks.task.observation`):
  L2F's position, its (w, x, y, z) orientation quaternion (body to world), its world-frame linear
  velocity and its body-frame angular velocity are quad_mj's qpos and qvel, and quad_mj's periods
  kernel (:class:`quad_mj.envs.periods.PeriodKernel`, the C code every env books its periods
  with) turns them into the position error, the Z-Y-X Euler angles, the body velocity R^T v and
  the body rates. Then the previous full action, the rotor speeds when the task observes them
  (each lagged motor state u as the speed with the same thrust on the policy's airframe,
  sqrt(T(u) / c_t)), the earlier actions and the position-error integral, updated at every
  decision as :class:`quad_mj.envs.core.QuadTaskCore` updates them. The sensor latency of the
  task's sim-to-real conditions is kept (the observation shows the kinematics
  ``task.sim2real.sensors.latency`` control periods old); sensor noise and bias are not added:
  the crosscheck checks the model, not the policy's robustness to noise.
* **The action.** The policy's action goes through the task's Action2RPM mixer
  (:meth:`quad_mj.tasks.task.Task.mixer`, with its clipping and RPM clamp), each commanded speed w
  becomes the thrust F = c_t w^2 of the policy's airframe, and F becomes L2F's normalized motor
  command u by inverting L2F's thrust curve T(u) = c0 + c1 u + c2 u^2, clipped to [0, 1]; L2F's
  action is 2 u - 1 in [-1, 1]. quad_mj numbers the rotors 1 front-left, 2 rear-left,
  3 rear-right, 4 front-right; L2F's rotor 0 is front-right, 1 rear-right, 2 rear-left,
  3 front-left: :func:`rotor_map` matches them by position and checks that each pair turns the
  same way.
* **Timing.** The policy decides every ``task.action_repeat`` x 5 ms, the command held in
  between; L2F integrates at its own step (10 ms) unless ``dt`` is given. The decision period
  and the latency must be whole numbers of L2F steps, else the flight is refused (``dt=0.005``
  fits every task).
* **The end.** The task's crash rules (:data:`quad_mj.tasks.task.CRASH_REASONS`: out of the
  task's bounds or non-finite), checked at every L2F step by the same kernel; a crashed flight is
  recorded up to its crash. A flight *holds its goal* when it did not crash and stayed within the
  goal radius over the task's dwell time (1 s) at the end, as in ``quad-mj eval``; the metrics are
  those of ``quad-mj eval`` (:func:`quad_mj.eval.evaluation.flight_metrics`).

What is not applied: the task's plant randomization, wind, motor noise and action latency (the
plant is L2F's), and L2F's own termination (its 1 m position limit).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from quad_mj.envs.periods import PERIOD_TERMS, PeriodKernel, kinematics_now
from quad_mj.eval.evaluation import flight_metrics, json_default
from quad_mj.eval.metrics import aggregate
from quad_mj.eval.recording import safe_record_flight
from quad_mj.eval.rollouts import episodes as split_episodes
from quad_mj.eval.rollouts import fly_batch
from quad_mj.sim.airframe import AIRFRAMES, CRAZYFLIE_AIRFRAMES, CRAZYFLIE_L2F, Airframe, ThrustCurve
from quad_mj.sim.mixer import check_action
from quad_mj.sim.model import CONTROL_PERIOD
from quad_mj.sim.physics import Periods, body_velocity, euler_zyx
from quad_mj.tasks.sim2real import NOMINAL, SensorModel
from quad_mj.tasks.task import (EndReason, Task, crashed, get_task, integrate_error, observation,
                             shift_action_history)

Policy = Callable[[np.ndarray], np.ndarray]

SIMULATORS = ("l2f",)
"""The independent simulators ``quad-mj crosscheck sim=`` knows."""
L2F_REQUIREMENT = "l2f==2.0.18"
"""The L2F release the adapter was written against (the ``l2f`` extra pins it)."""
L2F_INSTALL = ('pip install "quad_mj[l2f]" (it installs ' + L2F_REQUIREMENT + ", which compiles from "
               "source: about 10 minutes on 2 cores)")

L2F_CRAZYFLIE = {
    "rotor_positions": ((0.028, -0.028, 0.0), (-0.028, -0.028, 0.0), (-0.028, 0.028, 0.0), (0.028, 0.028, 0.0)),
    "rotor_torque_directions": ((0.0, 0.0, -1.0), (0.0, 0.0, 1.0), (0.0, 0.0, -1.0), (0.0, 0.0, 1.0)),
    "rotor_thrust_coefficients": (CRAZYFLIE_L2F.thrust_curve.as_tuple(),) * 4,
    "mass": 0.0306, "dt": 0.01,
}
"""L2F's Crazyflie as rl-tools' ``parameters/dynamics/crazyflie.h`` and the package's default
parameters give it (rotor i: position [m], reaction-torque direction, thrust coefficients
(c0, c1, c2) [N]; mass [kg]; integration step [s]). A flight reads the package's own parameters
(:meth:`L2FSimulator.parameters`); these are the full digits of the thrust coefficients, which
the package prints to six decimals only, and the values the mapping tests use without it."""


class SimulatorMissing(ImportError, ValueError):
    """The independent simulator's package is not installed (the message says how to install it)."""


def check_simulator(sim: str) -> str:
    """``sim`` if it is one of :data:`SIMULATORS`, else a ValueError naming the known ones."""
    if sim not in SIMULATORS:
        raise ValueError(f"unknown simulator {sim!r} for the crosscheck; known: {', '.join(SIMULATORS)}")
    return sim


def import_l2f():
    """The ``l2f`` module, or :class:`SimulatorMissing` with the install line."""
    try:
        import l2f
    except ImportError as err:
        raise SimulatorMissing(f"the crosscheck in L2F needs the l2f package, which is not installed: "
                               f"{L2F_INSTALL}", name="l2f") from err
    return l2f


def crazyflie_name(airframe: str | Airframe) -> str:
    """The name (in :data:`quad_mj.sim.airframe.AIRFRAMES`) of a Crazyflie airframe, given by name or as
    the :class:`Airframe` itself; a ValueError naming it for any other airframe (L2F flies a
    Crazyflie only)."""
    if isinstance(airframe, Airframe):
        names = [name for name, known in AIRFRAMES.items() if known == airframe]
        name = names[0] if names else None
        shown = repr(name) if name else f"(an unnamed airframe of mass {airframe.mass:g} kg)"
    else:
        name = shown = str(airframe)
        shown = repr(name)
    if name not in CRAZYFLIE_AIRFRAMES:
        raise ValueError(f"the policy's airframe {shown} is not a Crazyflie: the crosscheck flies L2F's "
                         f"Crazyflie, so it takes a policy trained on one of {', '.join(CRAZYFLIE_AIRFRAMES)} "
                         "(env.airframe=crazyflie)")
    return name


# ---- the mapping ------------------------------------------------------------------------------

def thrust_curve(coefficients) -> ThrustCurve:
    """The :class:`ThrustCurve` of L2F's ``rotor_thrust_coefficients`` ((4, 3), one row per rotor,
    all rows alike). Values that agree with :data:`L2F_CRAZYFLIE`'s to the six decimals the
    package prints are taken at that table's full digits."""
    c = np.asarray(coefficients, dtype=np.float64)
    if c.shape != (4, 3) or not np.allclose(c, c[0], rtol=0.0, atol=1e-12):
        raise ValueError(f"L2F's thrust coefficients must be four equal rows (c0, c1, c2), got {c.tolist()}")
    full = np.asarray(L2F_CRAZYFLIE["rotor_thrust_coefficients"][0])
    row = full if np.allclose(c[0], full, rtol=0.0, atol=5.1e-7) else c[0]
    if not row[2] > 0:
        raise ValueError(f"L2F's thrust curve must be convex (c2 > 0), got {row.tolist()}")
    return ThrustCurve(*(float(v) for v in row))


def rotor_map(airframe: Airframe, rotor_positions=L2F_CRAZYFLIE["rotor_positions"],
              rotor_torque_directions=L2F_CRAZYFLIE["rotor_torque_directions"]) -> tuple[int, ...]:
    """For each of L2F's rotors j, the index (0-3) of quad_mj's rotor in the same place: the one
    whose hub lies in the same quadrant of the body xy plane. Each pair must turn the same way:
    quad_mj's rotor of spin s (+1 counter-clockwise seen from above) has its drag reaction along
    -s z, L2F's along its ``rotor_torque_directions`` z; a ValueError otherwise."""
    l2f = np.asarray(rotor_positions, dtype=np.float64)[:, :2]
    ours = airframe.rotor_positions[:, :2]
    out = []
    for j in range(4):
        same = [i for i in range(4) if np.all(np.sign(ours[i]) == np.sign(l2f[j])) and np.all(l2f[j] != 0)]
        if len(same) != 1:
            raise ValueError(f"L2F's rotor {j} at {l2f[j].tolist()} m matches no single rotor of the airframe "
                             f"(hubs at {np.round(ours, 4).tolist()} m): the crosscheck needs an x-layout quad")
        out.append(same[0])
    torque_z = np.asarray(rotor_torque_directions, dtype=np.float64)[:, 2]
    for j, i in enumerate(out):
        if np.sign(torque_z[j]) != -airframe.spin[i]:
            raise ValueError(f"L2F's rotor {j} and the airframe's rotor {i + 1} sit in the same place but turn "
                             f"opposite ways (spin {airframe.spin}): not a Crazyflie's propellers")
    return tuple(out)


@dataclasses.dataclass(frozen=True)
class L2FAdapter:
    """The map between the policy's airframe and L2F's Crazyflie: rotor speeds of the mixer ->
    L2F's normalized motor commands, and L2F's motor states -> the rotor speeds quad_mj observes.

    ``rotors[j]`` is the index of quad_mj's rotor that is L2F's rotor j (:func:`rotor_map`);
    ``curve`` is L2F's thrust curve (:func:`thrust_curve`)."""

    airframe: Airframe
    curve: ThrustCurve
    rotors: tuple[int, ...]

    @classmethod
    def for_airframe(cls, airframe: Airframe, parameters: Mapping | None = None) -> "L2FAdapter":
        """The adapter of ``airframe`` to L2F's Crazyflie of ``parameters`` (the package's
        parameters as :meth:`L2FSimulator.parameters` reads them; default :data:`L2F_CRAZYFLIE`)."""
        dyn = (parameters or {}).get("dynamics", L2F_CRAZYFLIE)
        return cls(airframe, thrust_curve(dyn["rotor_thrust_coefficients"]),
                   rotor_map(airframe, dyn["rotor_positions"], dyn["rotor_torque_directions"]))

    def motor_command(self, rpm) -> np.ndarray:
        """(..., 4) commanded rotor speeds [RPM] in quad_mj's order -> (..., 4) L2F's motor commands
        u in [0, 1] in L2F's order: the thrust c_t w^2 of each rotor through the inverse curve."""
        rpm = np.asarray(rpm, dtype=np.float64)
        return self.curve.command(self.airframe.ct * rpm[..., list(self.rotors)] ** 2)

    @staticmethod
    def l2f_action(u) -> np.ndarray:
        """L2F's action in [-1, 1] of motor commands u in [0, 1] (its step maps a to (a + 1) / 2)."""
        return 2.0 * np.asarray(u, dtype=np.float64) - 1.0

    def rotor_rpm(self, u) -> np.ndarray:
        """(..., 4) L2F's lagged motor states u in L2F's order -> (..., 4) rotor speeds [RPM] in
        quad_mj's order: the speed with the same thrust on the airframe, sqrt(T(u) / c_t)."""
        w = np.sqrt(np.maximum(self.curve.thrust(u), 0.0) / self.airframe.ct)
        out = np.empty_like(w)
        out[..., list(self.rotors)] = w
        return out


def qpos_qvel(position, orientation, linear_velocity, angular_velocity) -> tuple[np.ndarray, np.ndarray]:
    """L2F's state as quad_mj's free-body (qpos, qvel): (..., 7) position and (w, x, y, z) quaternion
    (both body to world), (..., 6) world-frame linear velocity and body-frame angular velocity:
    the frames of L2F's state are MuJoCo's."""
    qpos = np.concatenate([np.asarray(position, np.float64), np.asarray(orientation, np.float64)], -1)
    qvel = np.concatenate([np.asarray(linear_velocity, np.float64), np.asarray(angular_velocity, np.float64)], -1)
    return qpos, qvel


class ObservationBuilder:
    """What quad_mj's env core keeps between decisions (:class:`quad_mj.envs.core.QuadTaskCore`),
    for ``n`` drones: the previous full action, the earlier actions, the error integral and the
    sensor latency's history of kinematics (``latency_steps`` simulator steps; filled with
    ``start_kinematics``, (n, 12), as a reset fills it), and the observation made from them."""

    def __init__(self, task: Task, n: int, hover_rpm: float, latency_steps: int = 0,
                 start_kinematics: np.ndarray | None = None):
        self.task, self.hover_rpm, self.latency = task, float(hover_rpm), int(latency_steps)
        self.previous_action = np.zeros((n, 4))
        self.action_history = np.zeros((n, task.action_history, 4)) if task.action_history else None
        self.error_integral = np.zeros((n, 3)) if task.error_integral else None
        start = np.zeros((n, 12)) if start_kinematics is None else np.asarray(start_kinematics, np.float64)
        self.history = np.repeat(start[:, None, :], self.latency, axis=1)

    def observe(self, kinematics: np.ndarray, rotor_rpm: np.ndarray | None = None) -> np.ndarray:
        """(n, obs_dim) float32: :func:`quad_mj.tasks.task.observation` of the measured kinematics
        (n, 12) and the rotor speeds (n, 4) [RPM], with the memory kept here."""
        kin = kinematics
        rotor = rotor_rpm if self.task.rotor_speed_observation else None
        return observation(kin[:, 0:3], kin[:, 3:6], kin[:, 6:9], kin[:, 9:12], self.previous_action, rotor,
                           self.hover_rpm, self.task.position_error_clip, self.action_history, self.error_integral)

    def act(self, full_action: np.ndarray) -> None:
        """A decision's full (clipped) action: the actions before it move down the history."""
        if self.action_history is not None:
            shift_action_history(self.action_history, self.previous_action)
        self.previous_action[:] = full_action

    def measure(self, step_kinematics: np.ndarray, last: int | None = None) -> np.ndarray:
        """What the sensors show at a decision's end from its steps' kinematics (n, m, 12): the
        kinematics ``latency_steps`` steps before step ``last`` (default the decision's last), as
        :meth:`quad_mj.envs.conditions.FlightConditions.measure` selects them."""
        n, m = step_kinematics.shape[:2]
        last = m - 1 if last is None else int(last)
        if not self.latency:
            return step_kinematics[:, last].copy()
        timeline = np.concatenate([self.history, step_kinematics], axis=1)
        self.history = timeline[:, -self.latency:].copy()
        return timeline[:, last].copy()

    def integrate(self, measured: np.ndarray, seconds: float) -> None:
        """One decision's step of the error integral (:func:`quad_mj.tasks.task.integrate_error`)."""
        if self.error_integral is not None:
            self.error_integral[:] = integrate_error(self.error_integral, measured[:, 0:3], seconds,
                                                     self.task.error_integral, self.task.error_integral_radius)


def _divides(seconds: float, dt: float) -> bool:
    ratio = seconds / dt
    return abs(ratio - round(ratio)) <= 1e-6 * max(1.0, ratio)


def whole_steps(seconds: float, dt: float, what: str) -> int:
    """``seconds`` as a whole number of steps of ``dt``; a ValueError saying what to pass otherwise."""
    if not _divides(seconds, dt):
        raise ValueError(f"{what} ({seconds * 1e3:g} ms) is not a whole number of L2F steps of {dt * 1e3:g} ms: "
                         f"give dt= a step that divides it (dt={CONTROL_PERIOD:g} divides every decision period)")
    return int(round(seconds / dt))


# ---- the simulator ----------------------------------------------------------------------------

class L2FSimulator:
    """``n`` Crazyflies of the ``l2f`` package, one L2F state each, with its nominal parameters
    (``initial_parameters``) and one generator seeded with ``seed``; ``dt`` [s] replaces its
    integration step (through its JSON parameters), None keeps it (10 ms)."""

    def __init__(self, n: int, seed: int = 0, dt: float | None = None):
        l2f = self._l2f = import_l2f()
        self.n = int(n)
        self.device, self.env, self.params, self.rng = l2f.Device(), l2f.Environment(), l2f.Parameters(), l2f.Rng()
        l2f.initialize_environment(self.device, self.env)
        l2f.initialize_rng(self.device, self.rng, int(seed))
        l2f.initial_parameters(self.device, self.env, self.params)
        if dt is not None:
            if not (math.isfinite(dt) and dt > 0):
                raise ValueError(f"dt must be a positive step [s], got {dt!r}")
            parameters = self.parameters()
            parameters["integration"]["dt"] = float(dt)
            l2f.parameters_from_json(self.device, self.env, json.dumps(parameters), self.params)
        self.dt = float(self.parameters()["integration"]["dt"])
        self.states = [l2f.State() for _ in range(self.n)]
        self._next = [l2f.State() for _ in range(self.n)]

    def parameters(self) -> dict:
        """The package's parameters as it prints them (``parameters_to_json``)."""
        return json.loads(self._l2f.parameters_to_json(self.device, self.env, self.params))

    def sample(self) -> None:
        """A state of L2F's initial-state sampler for each drone, in order."""
        for s in self.states:
            self._l2f.sample_initial_state(self.device, self.env, self.params, s, self.rng)

    def set(self, i: int, *, position=None, orientation=None, linear_velocity=None, angular_velocity=None,
            rpm=None) -> None:
        """Overwrite parts of drone ``i``'s state (orientation (w, x, y, z); rpm the normalized
        motor states in L2F's rotor order)."""
        s = self.states[i]
        for name, value in (("position", position), ("orientation", orientation),
                            ("linear_velocity", linear_velocity), ("angular_velocity", angular_velocity),
                            ("rpm", rpm)):
            if value is not None:
                setattr(s, name, [float(v) for v in value])

    def read(self) -> dict[str, np.ndarray]:
        """The drones' states as float64 arrays: position (n, 3), orientation (n, 4) (w, x, y, z),
        linear_velocity (n, 3) world frame, angular_velocity (n, 3) body frame, rpm (n, 4) the
        lagged normalized motor states in L2F's order."""
        names = ("position", "orientation", "linear_velocity", "angular_velocity", "rpm")
        return {name: np.array([getattr(s, name) for s in self.states], dtype=np.float64) for name in names}

    def step(self, action: np.ndarray, rows=None) -> None:
        """One L2F step of drones ``rows`` (all by default) with ``action`` (n, 4) in [-1, 1]."""
        step, d, e, p, r = self._l2f.step, self.device, self.env, self.params, self.rng
        for i in (range(self.n) if rows is None else rows):
            step(d, e, p, self.states[i], action[i].tolist(), self._next[i], r)
            self.states[i], self._next[i] = self._next[i], self.states[i]


# ---- flying -----------------------------------------------------------------------------------

START_MOTORS = ("l2f", "hover")
"""The motor states a flight starts from: ``l2f``, L2F's sampler's (each motor uniform in [0, 0.5]
of the normalized range, drawn independently); ``hover``, every motor at the hover command, as
quad_mj's episodes start (the rest of the state is L2F's sampler's either way)."""


def fly_l2f(policy: Policy, task: str | Task, airframe: str | Airframe, episodes: int = 100, *, seed: int = 0,
            horizon: float | None = None, dt: float | None = None, start_motors: str = "l2f",
            reset_policy: Callable[[], None] | None = None,
            progress: Callable[[float, float], None] | None = None) -> tuple[list[dict], dict]:
    """Fly ``episodes`` flights of ``policy`` (trained on ``task`` and ``airframe``) in L2F at once
    (see the module's docstring); returns (flights, setup).

    A flight holds arrays sampled every L2F step from t = 0: time, position, goal, quaternion,
    euler, velocity, body_velocity, body_rates, rotor_rpm (L2F's motor states as the airframe's
    thrust-equivalent speeds), rpm_command (the mixer's), action (NaN at t = 0), reward and
    reward_terms (the task's, per step: 0 at t = 0), l2f_motor_state and l2f_motor_command (u,
    L2F's rotor order); and crashed, end_reason, success, steps, start (L2F's initial state).
    ``setup`` says how it was flown (steps, periods, latency, thrust curve, rotor map, sampler).
    ``start_motors``: one of :data:`START_MOTORS`. ``progress(t, horizon)`` is called after every
    decision.
    """
    if int(episodes) < 1:
        raise ValueError(f"episodes must be at least 1, got {episodes!r}")
    if start_motors not in START_MOTORS:
        raise ValueError(f"unknown start_motors {start_motors!r}; known: {', '.join(START_MOTORS)}")
    name = crazyflie_name(airframe)
    airframe = AIRFRAMES[name] if not isinstance(airframe, Airframe) else airframe
    task = get_task(task)
    seconds = task.horizon if horizon is None else float(horizon)
    if not (math.isfinite(seconds) and seconds > 0):
        raise ValueError(f"horizon must be a positive number of seconds, got {horizon!r}")
    n = int(episodes)
    sim = L2FSimulator(n, seed=seed, dt=dt)
    latency = task.sim2real.sensors.latency
    if dt is None and not all(_divides(k * CONTROL_PERIOD, sim.dt) for k in (task.action_repeat, latency or 1)):
        # L2F's own step does not divide the policy's timing: its step halved to the control period
        sim = L2FSimulator(n, seed=seed, dt=CONTROL_PERIOD)
    parameters = sim.parameters()
    adapter = L2FAdapter.for_airframe(airframe, parameters)
    h = sim.dt
    per_decision = whole_steps(task.action_repeat * CONTROL_PERIOD, h, "the policy's decision period")
    latency_steps = whole_steps(latency * CONTROL_PERIOD, h, "the observation latency") if latency else 0
    steps = max(1, int(round(seconds / h)))
    dwell_time = task.dwell_time if math.isfinite(task.dwell_time) else 1.0
    dwell = max(1, int(round(dwell_time / h)))
    booked = task.with_options(dwell_time=math.inf)
    kernel = PeriodKernel(booked, n, time_limit=False)
    mixer = task.mixer(airframe)
    k_dim = task.action_dim

    sim.sample()
    hover_u = adapter.motor_command(np.full(4, airframe.hover_rpm))
    if start_motors == "hover":
        for i in range(n):
            sim.set(i, rpm=hover_u)
    start = sim.read()
    goal = np.zeros((n, 3))
    qpos, qvel = qpos_qvel(start["position"], start["orientation"], start["linear_velocity"],
                           start["angular_velocity"])
    kin = kinematics_now(qpos, qvel, goal)
    builder = ObservationBuilder(task, n, airframe.hover_rpm, latency_steps, kin)
    if reset_policy is not None:
        reset_policy()

    rec = {key: np.zeros((steps + 1, n, w)) for key, w in
           (("position", 3), ("quaternion", 4), ("velocity", 3), ("body_rates", 3), ("rotor_rpm", 4),
            ("rpm_command", 4), ("l2f_motor_state", 4), ("l2f_motor_command", 4))}
    actions = np.full((steps + 1, n, k_dim), np.nan)
    rewards = np.zeros((steps + 1, n))
    terms = np.zeros((steps + 1, n, len(PERIOD_TERMS)))
    rotor = adapter.rotor_rpm(start["rpm"])
    for key, value in (("position", start["position"]), ("quaternion", start["orientation"]),
                       ("velocity", start["linear_velocity"]), ("body_rates", start["angular_velocity"]),
                       ("rotor_rpm", rotor), ("l2f_motor_state", start["rpm"])):
        rec[key][0] = value
    rec["rpm_command"][0] = airframe.hover_rpm
    rec["l2f_motor_command"][0] = np.nan
    alive = np.ones(n, bool)
    length = np.full(n, steps + 1)
    reason = np.full(n, int(EndReason.TIME_LIMIT))
    steps_in_goal, step_count = np.zeros(n, np.int64), np.zeros(n, np.int64)
    measured = kin
    t0 = 0
    while t0 < steps and alive.any():
        m = min(per_decision, steps - t0)
        obs = builder.observe(measured, rotor)
        obs[~alive] = 0.0                  # a crashed drone's state may be anything; it is not flown
        action = check_action(policy(obs), k_dim, "policy output")
        action = np.broadcast_to(action, (n, k_dim)) if action.ndim == 1 else action
        if action.shape != (n, k_dim):
            raise ValueError(f"policy returned shape {action.shape}, expected {(n, k_dim)}")
        full, rpm = mixer.command(action)
        builder.act(full)
        u = adapter.motor_command(rpm)
        command = adapter.l2f_action(u)
        rows = np.flatnonzero(alive)
        qpos, qvel = np.zeros((n, m, 7)), np.zeros((n, m, 6))
        motor = np.zeros((n, m, 4))
        for j in range(m):
            sim.step(command, rows)
            s = sim.read()
            qpos[:, j], qvel[:, j] = qpos_qvel(s["position"], s["orientation"], s["linear_velocity"],
                                               s["angular_velocity"])
            motor[:, j] = s["rpm"]
        rotor_steps = adapter.rotor_rpm(motor)
        time_ = (t0 + 1 + np.arange(m))[None, :] * h + np.zeros((n, 1))
        periods = Periods(qpos, qvel, rotor_steps, rotor_steps, time_, np.full(n, t0 * h), h)
        outcome = kernel(periods, goal, steps_in_goal, step_count, per_period=True, kinematics=True)
        step_count += m
        steps_in_goal[:] = outcome.steps_in_goal
        sl = slice(t0 + 1, t0 + 1 + m)
        for key, value in (("position", qpos[..., 0:3]), ("quaternion", qpos[..., 3:7]),
                           ("velocity", qvel[..., 0:3]), ("body_rates", qvel[..., 3:6]),
                           ("rotor_rpm", rotor_steps), ("l2f_motor_state", motor)):
            rec[key][sl] = np.where(alive[:, None, None], value, rec[key][t0][:, None, :]).swapaxes(0, 1)
        rec["rpm_command"][sl] = rpm[None]
        rec["l2f_motor_command"][sl] = u[None]
        actions[sl] = np.where(alive[:, None], action, 0.0)[None]
        rewards[sl] = np.where(alive[:, None], outcome.period_reward, 0.0).T
        terms[sl] = np.where(alive[:, None, None], outcome.period_terms, 0.0).swapaxes(0, 1)
        crash = crashed(outcome.period_reason) & alive[:, None]
        ended = crash.any(1)
        if ended.any():
            first = crash.argmax(1)
            for i in np.flatnonzero(ended):
                reason[i] = int(outcome.period_reason[i, first[i]])
                length[i] = t0 + first[i] + 2
            alive &= ~ended
        measured = builder.measure(outcome.period_kinematics)
        builder.integrate(measured, m * h)
        rotor = rotor_steps[:, -1]
        t0 += m
        if progress is not None:
            progress(t0 * h, steps * h)

    time = np.arange(steps + 1) * h
    flights = []
    for i in range(n):
        k = int(length[i])
        f = {key: rec[key][:k, i].copy() for key in rec}
        f["time"] = time[:k].copy()
        f["goal"] = goal[i].copy()
        f["euler"] = euler_zyx(f["quaternion"])
        f["body_velocity"] = body_velocity(f["quaternion"], f["velocity"])
        f["action"] = actions[:k, i].copy()
        f["reward"] = rewards[:k, i].copy()
        f["reward_terms"] = {name_: terms[:k, i, t].copy() for t, name_ in enumerate(PERIOD_TERMS)}
        distance = np.linalg.norm(f["position"] - f["goal"], axis=-1)
        f["crashed"] = bool(crashed(int(reason[i])))
        f["end_reason"] = int(reason[i])
        f["steps"] = k - 1
        f["success"] = bool(not f["crashed"] and np.all(distance[-dwell:] <= task.goal_radius))
        f["task"] = task.name
        f["start"] = {key: start[key][i].tolist() for key in start}
        flights.append(f)
    dyn = parameters["dynamics"]
    init = parameters.get("mdp", {}).get("init", {})
    setup = {
        "sim": "l2f", "l2f_version": _l2f_version(), "dt": h, "decision_period": task.action_repeat * CONTROL_PERIOD,
        "steps_per_decision": per_decision, "latency_periods": latency, "latency_steps": latency_steps,
        "horizon": steps * h, "dwell_steps": dwell, "seed": int(seed), "episodes": n, "goal": [0.0, 0.0, 0.0],
        "task": task.name, "airframe": name, "noise": "none (the crosscheck checks the model)",
        "thrust_curve": dataclasses.asdict(adapter.curve), "l2f_mass": dyn.get("mass"),
        "rotor_map": {f"l2f_{j}": f"rotor{i + 1}" for j, i in enumerate(adapter.rotors)},
        "hover_command": float(hover_u[0]), "start_motors": start_motors,
        "initial_state": {"sampler": "L2F sample_initial_state (the package's compiled init)", **init,
                          "attitude": "a rotation of uniform(0, 1) rad about a uniformly drawn axis "
                                      "(L2F's sample_orientation; max_angle is not read by it)"},
    }
    return flights, setup


def _l2f_version() -> str | None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("l2f")
    except PackageNotFoundError:
        return None


def fly_same_starts(policy: Policy, task: str | Task, airframe: str | Airframe, flights: list[dict], *,
                    seconds: float | None = None, reset_policy: Callable[[], None] | None = None,
                    motor_model: str = "rpm") -> list[dict]:
    """The starts of :func:`fly_l2f`'s ``flights`` flown in quad_mj's own simulator (MuJoCo, the
    policy's airframe, :func:`quad_mj.eval.rollouts.fly_batch`): the same position, attitude,
    velocity, body rates and rotor speeds (the thrust-equivalent speeds of L2F's motor states), the
    same goal and horizon (``seconds``, default the task's), the task's observation latency, the
    nominal plant, no noise and the policy's ``motor_model`` (its training run's ``env.motor_model``). One flight dict per start, with what
    :func:`quad_mj.eval.evaluation.flight_metrics` reads (sampled every control period, 5 ms)."""
    name = crazyflie_name(airframe)
    airframe = AIRFRAMES[name] if not isinstance(airframe, Airframe) else airframe
    task = get_task(task)
    latency = task.sim2real.sensors.latency
    conditions = dataclasses.replace(NOMINAL, sensors=SensorModel(latency=latency)) if latency else NOMINAL
    flown = task.with_options(sim2real=conditions, dwell_time=math.inf)
    starts = [{"position": f["position"][0], "euler": f["euler"][0], "velocity": f["velocity"][0],
               "body_rates": f["body_rates"][0], "rotor_rpm": f["rotor_rpm"][0]} for f in flights]
    goals = np.stack([f["goal"] for f in flights])
    if reset_policy is not None:
        reset_policy()
    rec = fly_batch(policy, flown, starts, goals, task.horizon if seconds is None else seconds, airframe,
                    motor_model=motor_model)
    dwell_time = task.dwell_time if math.isfinite(task.dwell_time) else 1.0
    dwell = max(1, int(round(dwell_time / CONTROL_PERIOD)))
    out = []
    for ep in split_episodes(rec):
        out.append({"time": ep["time"], "position": ep["position"], "goal": ep["goal"],
                    "reward": np.concatenate([[0.0], ep["reward"]]), "steps": len(ep["time"]) - 1,
                    "crashed": ep["crashed"], "end_reason": ep["end_reason"],
                    "success": bool(not ep["crashed"] and np.all(ep["distance"][-dwell:] <= task.goal_radius))})
    return out


# ---- the crosscheck ---------------------------------------------------------------------------

def crosscheck(policy: Policy, task: str | Task, airframe: str | Airframe, episodes: int = 100, *,
               sim: str = "l2f", out: str | Path | None = None, record: bool = True, seed: int = 0,
               horizon: float | None = None, dt: float | None = None, start_motors: str = "l2f",
               compare: bool = True, reset_policy: Callable[[], None] | None = None,
               progress: Callable[[float, float], None] | None = None, motor_model: str = "rpm") -> dict:
    """Fly ``policy`` in the independent simulator ``sim`` (:func:`fly_l2f`) and judge the flights
    as ``quad-mj eval`` does: Table II metrics per flight (:func:`quad_mj.eval.evaluation.flight_metrics`)
    and their :func:`quad_mj.eval.metrics.aggregate` (success_rate, crash_rate, the mean final error, ...),
    with the median and largest final error added. With ``compare``, the same starts are also
    flown in quad_mj's own simulator (:func:`fly_same_starts`, with the policy's ``motor_model``), under ``quad_mj``. With ``out``:
    DIR/metrics.json (``aggregate``, ``episodes``: one row per flight, ``crosscheck``: how it was
    flown, ``quad_mj``), DIR/flights.csv (one row per flight) and, with ``record``, one .rrd per
    L2F flight. Returns that dict, with ``flights`` (and ``recordings``, the paths written)."""
    check_simulator(sim)
    crazyflie_name(airframe)                      # refused before the package is looked for
    import_l2f()
    flights, setup = fly_l2f(policy, task, airframe, episodes, seed=seed, horizon=horizon, dt=dt,
                             start_motors=start_motors, reset_policy=reset_policy, progress=progress)
    rows, summary = judge(flights)
    for row, f in zip(rows, flights):
        row["l2f_start"] = f["start"]
    result = {"aggregate": summary, "episodes": rows, "crosscheck": setup}
    if compare:
        same, same_summary = judge(fly_same_starts(policy, task, airframe, flights, seconds=setup["horizon"],
                                                   reset_policy=reset_policy, motor_model=motor_model))
        outcome = [(r["success"], r["crashed"]) for r in rows]
        agree = float(np.mean([o == (r["success"], r["crashed"]) for o, r in zip(outcome, same)]))
        result["quad_mj"] = {"aggregate": same_summary, "episodes": same, "same_outcome_rate": agree,
                             "motor_model": motor_model,
                             "note": "the same starts, goal and horizon in quad_mj's simulator (MuJoCo), "
                                     "nominal plant, no noise; same_outcome_rate: the share of starts whose "
                                     "outcome (held, crashed or neither) is the same in both"}
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "metrics.json").write_text(json.dumps(result, indent=2, default=json_default))
        write_rows(out / "flights.csv", rows, result.get("quad_mj", {}).get("episodes"))
        if record:
            af = AIRFRAMES[setup["airframe"]] if not isinstance(airframe, Airframe) else airframe
            task_name = get_task(task).name
            result["recordings"] = [str(p) for i, f in enumerate(flights) if (p := safe_record_flight(
                out / f"flight_{i:02d}.rrd", f, task_name=task_name, airframe=af,
                title=f"{task_name} in L2F, flight {i}")) is not None]
    result["flights"] = flights
    return result


def judge(flights: list[dict]) -> tuple[list[dict], dict]:
    """(one row per flight, their aggregate): :func:`quad_mj.eval.evaluation.flight_metrics` with the
    end reason's name, and :func:`quad_mj.eval.metrics.aggregate` with the median and the largest
    final error."""
    rows = []
    for f in flights:
        m = flight_metrics(f)
        m["end_reason"] = EndReason(f["end_reason"]).name.lower()
        rows.append(m)
    summary = aggregate(rows)
    final = np.array([r["final_error"] for r in rows])
    summary["final_error_median"] = float(np.median(final))
    summary["final_error_max"] = float(final.max())
    return rows, summary


CSV_COLUMNS = ("flight", "success", "crashed", "end_reason", "steps", "final_error", "t_reach_0_10", "rmse_3d",
               "ss_rms", "start_x", "start_y", "start_z", "start_tilt_deg", "start_speed", "start_rate",
               "quad_mj_success", "quad_mj_crashed", "quad_mj_final_error")
"""The columns of DIR/flights.csv: the outcome in L2F, a few metrics, L2F's start (position [m],
the angle from level [deg], |v| [m/s], |omega| [rad/s]), and the outcome of the same start in
quad_mj's simulator (empty without the comparison)."""


def write_rows(path: Path, rows: list[dict], same: list[dict] | None = None) -> None:
    """One CSV row per flight (:data:`CSV_COLUMNS`); ``same``: the rows of the same starts in
    quad_mj's simulator."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        for i, r in enumerate(rows):
            o = same[i] if same else None
            s = r["l2f_start"]
            q = np.asarray(s["orientation"])
            tilt = math.degrees(math.acos(float(np.clip(1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2), -1.0, 1.0))))
            w.writerow([i, r["success"], r["crashed"], r["end_reason"], r["steps"],
                        f"{r['final_error']:.4f}", "" if r["t_reach_0_10"] is None else f"{r['t_reach_0_10']:.3f}",
                        f"{r['rmse_3d']:.4f}", f"{r['ss_rms']:.4f}", *(f"{v:.4f}" for v in s["position"]),
                        f"{tilt:.2f}", f"{np.linalg.norm(s['linear_velocity']):.3f}",
                        f"{np.linalg.norm(s['angular_velocity']):.3f}",
                        *((o["success"], o["crashed"], f"{o['final_error']:.4f}") if o else ("", "", ""))])

