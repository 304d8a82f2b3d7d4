"""The quadcopter domain for dm_control, in the style of ``dm_control/suite/cartpole.py``.

>>> from quad_mj import suite
>>> env = suite.load("quadcopter", "pitch", task_kwargs={"random": 0})
>>> timestep = env.reset()

A third-party domain keeps its own registry (dm_control's ``suite._DOMAINS`` is private);
:func:`load` mirrors ``dm_control.suite.load``. The physics steps through the same pipeline as
every other front end (:func:`quad_mj.physics.substep_inputs`), and observation, reward and
episode end are the task functions of :mod:`quad_mj.tasks`.
"""

from __future__ import annotations

import collections
import math
import os

if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "disable"  # headless: no GLFW warnings on import

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.rl import control
from dm_control.suite import base
from dm_control.utils import containers
from dm_env import specs

from quad_mj.airframe import Airframe
from quad_mj.mixer import check_action, expand_action
from quad_mj.model import BODY_NAME, build_model
from quad_mj.physics import (_BAD_STATE_WARNINGS, CONTROL_PERIOD, body_velocity, euler_zyx,
                             initial_state_arrays, rotor_command, rpm_from_thrust,
                             substep_inputs)
from quad_mj.reward import position_distance
from quad_mj.tasks import (OBSERVATION_LAYOUT, EndReason, Task, episode_end, get_task,
                           observation, task_reward)

SUITE = containers.TaggedTasks()


class Physics(dm_mujoco.Physics):
    """Named accessors for the quadcopter, and a ``step`` through the shared pipeline."""

    airframe: Airframe
    rpm_command: np.ndarray
    motor_model: str

    @classmethod
    def from_airframe(cls, airframe: Airframe | None = None, motor_model: str = "rpm") -> "Physics":
        airframe = airframe or Airframe()
        physics = cls.from_model(dm_mujoco.wrapper.MjModel(
            build_model(airframe, ctrl_limited=(motor_model == "thrust"))))
        physics.airframe = airframe
        physics.motor_model = motor_model
        physics.rpm_command = np.full((1, 4), airframe.hover_rpm)
        physics.force_world = np.zeros((1, 3))
        physics.torque_body = np.zeros((1, 3))
        physics.decay = math.exp(-physics.model.opt.timestep / airframe.motor_time_constant)
        physics.body_id = mujoco.mj_name2id(physics.model.ptr, mujoco.mjtObj.mjOBJ_BODY, BODY_NAME)
        return physics

    def step(self, nstep: int = 1) -> None:
        d = self.data.ptr
        for _ in range(nstep):
            ctrl, wrench = substep_inputs(d.qpos[None], d.qvel[None], d.act[None], self.rpm_command,
                                          self.airframe, self.decay, self.motor_model,
                                          self.force_world, self.torque_body)
            if ctrl is not None:
                d.ctrl[:] = ctrl[0]
            d.xfrc_applied[self.body_id] = wrench[0]
            mujoco.mj_step(self.model.ptr, d)

    def set_rpm_command(self, rpm: np.ndarray) -> None:
        self.rpm_command, ctrl = rotor_command(np.reshape(rpm, (1, 4)), self.airframe, self.motor_model)
        if ctrl is not None:
            self.data.ctrl[:] = ctrl[0]

    def set_state(self, position, euler, velocity, body_rates, rotor_rpm=None) -> None:
        qpos, qvel, act = initial_state_arrays(self.airframe, 1, position, euler, velocity,
                                               body_rates, rotor_rpm)
        self.data.qpos[:] = qpos[0]
        self.data.qvel[:] = qvel[0]
        self.data.act[:] = act[0]
        self.data.ctrl[:] = act[0]
        self.rpm_command = rpm_from_thrust(act, self.airframe.ct)

    def position(self) -> np.ndarray:
        return self.data.qpos[0:3].copy()

    def euler(self) -> np.ndarray:
        return euler_zyx(self.data.qpos[3:7])

    def body_velocity(self) -> np.ndarray:
        return body_velocity(self.data.qpos[3:7], self.data.qvel[0:3])

    def body_rates(self) -> np.ndarray:
        return self.data.qvel[3:6].copy()

    def rotor_rpm(self) -> np.ndarray:
        return rpm_from_thrust(self.data.act, self.airframe.ct)

    def diverged(self) -> bool:
        counts = sum(self.data.warning[i].number for i in _BAD_STATE_WARNINGS)
        return bool(counts > 0 or not (np.isfinite(self.data.qpos).all() and np.isfinite(self.data.qvel).all()))


class QuadTask(base.Task):
    """A :class:`quad_mj.tasks.Task` as a dm_control task.

    ``get_termination`` returns 0.0 (terminal) out of bounds or diverged, 1.0 (episode over,
    bootstrapping continues) on success; the time limit is the Environment's.
    """

    def __init__(self, task: Task, random=None):
        self.task = task
        self._end_reason = EndReason.RUNNING
        self.goal = np.zeros(3)
        self.previous_action = np.zeros(4)
        self.steps_in_goal = 0
        self._err = None
        super().__init__(random=random)

    def action_spec(self, physics):
        return specs.BoundedArray((self.task.action_dim,), np.float64, -1.0, 1.0,
                                  name=",".join(("thrust", "tau_x", "tau_y", "tau_z")[c] for c in self.task.channels))

    def initialize_episode(self, physics):
        start = self.task.initial_state.sample(self.random)
        self.goal = self.task.goal.sample(self.random, start["position"])
        physics.set_state(**start)
        physics.forward()  # keep dm_control's derived quantities current
        self.mixer = self.task.mixer(physics.airframe)
        self.previous_action = np.zeros(4)
        self.steps_in_goal = 0
        self._end_reason = EndReason.RUNNING
        self._evaluate(physics)
        super().initialize_episode(physics)

    def before_step(self, action, physics):
        action = check_action(action, self.task.action_dim)
        if action.shape != (self.task.action_dim,):
            raise ValueError(f"action must have shape ({self.task.action_dim},), got {action.shape}")
        full = np.clip(expand_action(action[None], self.task.channels), -1.0, 1.0)
        physics.set_rpm_command(self.mixer.rpm_from_full_action(full))
        self.previous_action = full[0]

    def after_step(self, physics):
        self._evaluate(physics)
        inside = self._distance <= self.task.goal_radius
        self.steps_in_goal = self.steps_in_goal + 1 if inside else 0
        finite = np.array([not physics.diverged()])
        terminated, truncated, reason = episode_end(
            self.task, np.array([self._distance]), self._euler[None], self._rates[None], finite,
            np.array([self.steps_in_goal]), np.array([0]))
        self._end_reason = EndReason(int(reason[0]))
        total, self.reward_terms = task_reward(self.task, self._err, self._euler, self._vel, self._rates,
                                               reason[0])
        self._reward = float(total)

    def _evaluate(self, physics):
        self._err = physics.position() - self.goal
        self._euler = physics.euler()
        self._vel = physics.body_velocity()
        self._rates = physics.body_rates()
        self._distance = float(position_distance(self._err))

    def get_observation(self, physics):
        if self._err is None:  # dm_control asks for the spec before the first episode
            self._evaluate(physics)
        rotor = physics.rotor_rpm()[None] if self.task.rotor_speed_observation else None
        flat = observation(self._err[None], self._euler[None], self._vel[None], self._rates[None],
                           self.previous_action[None], rotor, physics.airframe.hover_rpm,
                           self.task.position_error_clip)[0]
        names = [n for n, _ in OBSERVATION_LAYOUT] + (["rotor_speed"] if rotor is not None else [])
        sizes = [s for _, s in OBSERVATION_LAYOUT] + ([4] if rotor is not None else [])
        obs, start = collections.OrderedDict(), 0
        for name, size in zip(names, sizes):
            obs[name] = flat[start:start + size]
            start += size
        return obs

    def get_reward(self, physics):
        return self._reward

    def get_termination(self, physics):
        if self._end_reason in (EndReason.OUT_OF_BOUNDS, EndReason.NON_FINITE):
            return 0.0
        if self._end_reason == EndReason.SUCCESS:
            return 1.0
        return None

    @property
    def end_reason(self) -> EndReason:
        return self._end_reason


def _make(task: Task, time_limit=None, random=None, environment_kwargs=None, airframe=None,
          motor_model="rpm"):
    if task.action_repeat != 1:
        raise ValueError(f"Task.action_repeat={task.action_repeat}: the dm_control front end "
                         "steps one control period per action (dm_control's Environment does not "
                         "sum rewards over sub-steps); use action_repeat=1 here, or the gymnasium "
                         "or TorchRL env, which repeat actions in the shared core")
    physics = Physics.from_airframe(airframe, motor_model)
    environment_kwargs = dict(environment_kwargs or {})
    environment_kwargs.setdefault("control_timestep", CONTROL_PERIOD)
    return control.Environment(physics, QuadTask(task, random=random),
                               time_limit=task.horizon if time_limit is None else time_limit,
                               **environment_kwargs)


@SUITE.add("benchmarking", "easy")
def hover(time_limit=None, random=None, environment_kwargs=None, **kwargs):
    """Stage 1: thrust only, hold 1 m altitude."""
    return _make(get_task("hover"), time_limit, random, environment_kwargs, **kwargs)


@SUITE.add("benchmarking")
def pitch(time_limit=None, random=None, environment_kwargs=None, **kwargs):
    """Stage 2: thrust + 0.001 N m pitch torque, fly to (1, 0, 1) m."""
    return _make(get_task("pitch"), time_limit, random, environment_kwargs, **kwargs)


@SUITE.add("benchmarking", "hard")
def goal3d(time_limit=None, random=None, environment_kwargs=None, **kwargs):
    """Stage 3: all four channels, random goals in a box."""
    return _make(get_task("goal3d"), time_limit, random, environment_kwargs, **kwargs)


DOMAINS = {"quadcopter": SUITE}
ALL_TASKS = tuple(("quadcopter", name) for name in SUITE)


def load(domain_name: str, task_name: str | Task, task_kwargs=None, environment_kwargs=None):
    """Like ``dm_control.suite.load``: a dm_control Environment of ``domain_name``/``task_name``.

    ``task_name`` may also be a :class:`quad_mj.tasks.Task` (a user-defined task).
    ``task_kwargs``: ``random`` (seed or RandomState), ``time_limit``, ``airframe``,
    ``motor_model``.
    """
    if domain_name not in DOMAINS:
        raise ValueError(f"unknown domain {domain_name!r}; known: {sorted(DOMAINS)}")
    task_kwargs = dict(task_kwargs or {})
    if isinstance(task_name, Task):
        return _make(task_name, environment_kwargs=environment_kwargs, **task_kwargs)
    if task_name not in DOMAINS[domain_name]:
        raise ValueError(f"unknown task {task_name!r} for domain {domain_name!r}; "
                         f"known: {sorted(DOMAINS[domain_name])}")
    return DOMAINS[domain_name][task_name](environment_kwargs=environment_kwargs, **task_kwargs)
