"""The quadcopter domain for dm_control, in the style of ``dm_control/suite/cartpole.py``.

>>> from quad_mj import suite
>>> env = suite.load("quadcopter", "pitch", task_kwargs={"random": 0})
>>> timestep = env.reset()

A third-party domain keeps its own registry (dm_control's ``suite._DOMAINS`` is private);
:func:`load` mirrors ``dm_control.suite.load``. The physics is the same plugin model as every
other front end's, one agent step is one decision of ``task.action_repeat`` control periods, and
its observation, reward and episode end come from the batched env's own bookkeeping
(:func:`quad_mj.envs.core.period_outcomes`, :func:`~quad_mj.envs.core.decision_outcome`).
"""

from __future__ import annotations

import collections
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
from quad_mj.envs.core import decision_outcome, period_outcomes
from quad_mj.mixer import CHANNEL_NAMES, check_action, expand_action
from quad_mj.model import build_model
from quad_mj.physics import (_BAD_STATE_WARNINGS, Periods, act_from_rpm, body_velocity, diverged_periods,
                             euler_zyx, initial_state_arrays, rotor_rpm_from_act)
from quad_mj.tasks import OBSERVATION_LAYOUT, EndReason, Task, get_task, observation

SUITE = containers.TaggedTasks()


class Physics(dm_mujoco.Physics):
    """Named accessors for the quadcopter, and a ``step`` that records each control period.

    The rotor model is MuJoCo's own (the ``quad_mj.rotor`` plugin in the model), so a step is
    plain ``mj_step``; :meth:`step` keeps the state after each of its ``nstep`` periods for the
    task's per-period bookkeeping (the same :func:`quad_mj.envs.core.period_outcomes` as the
    batched env).
    """

    airframe: Airframe
    motor_model: str

    @classmethod
    def from_airframe(cls, airframe: Airframe | None = None, motor_model: str = "rpm") -> "Physics":
        airframe = airframe or Airframe()
        physics = cls.from_model(dm_mujoco.wrapper.MjModel(build_model(airframe, motor_model=motor_model)))
        physics.airframe = airframe
        physics.motor_model = motor_model
        physics.rpm_command = np.full((1, 4), airframe.hover_rpm)
        physics.periods = None
        return physics

    def step(self, nstep: int = 1) -> None:
        m, d = self.model.ptr, self.data.ptr
        qpos, qvel, act = np.empty((1, nstep, m.nq)), np.empty((1, nstep, m.nv)), np.empty((1, nstep, m.na))
        time, time0, warnings0 = np.empty((1, nstep)), np.array([d.time]), self._warning_count()
        for j in range(nstep):
            mujoco.mj_step(m, d)
            qpos[0, j], qvel[0, j], act[0, j], time[0, j] = d.qpos, d.qvel, d.act, d.time
        bad = diverged_periods(time, time0, m.opt.timestep, qpos, qvel, act,
                               np.array([self._warning_count() > warnings0]))
        self.periods = Periods(qpos, qvel, rotor_rpm_from_act(act, self.airframe.ct, self.motor_model), act, bad)

    def _warning_count(self) -> int:
        return sum(self.data.warning[i].number for i in _BAD_STATE_WARNINGS)

    def set_rpm_command(self, rpm: np.ndarray) -> None:
        self.rpm_command = np.clip(np.reshape(rpm, (1, 4)), self.airframe.rpm_min, self.airframe.rpm_max)
        self.data.ctrl[:] = act_from_rpm(self.rpm_command[0], self.airframe.ct, self.motor_model)

    def set_state(self, position, euler, velocity, body_rates, rotor_rpm=None) -> None:
        qpos, qvel, rpm = initial_state_arrays(self.airframe, 1, position, euler, velocity,
                                               body_rates, rotor_rpm)
        self.data.qpos[:] = qpos[0]
        self.data.qvel[:] = qvel[0]
        self.data.act[:] = act_from_rpm(rpm[0], self.airframe.ct, self.motor_model)
        self.data.ctrl[:] = self.data.act
        self.rpm_command = rpm

    def position(self) -> np.ndarray:
        return self.data.qpos[0:3].copy()

    def euler(self) -> np.ndarray:
        return euler_zyx(self.data.qpos[3:7])

    def body_velocity(self) -> np.ndarray:
        return body_velocity(self.data.qpos[3:7], self.data.qvel[0:3])

    def body_rates(self) -> np.ndarray:
        return self.data.qvel[3:6].copy()

    def rotor_rpm(self) -> np.ndarray:
        return rotor_rpm_from_act(self.data.act, self.airframe.ct, self.motor_model)

    def diverged(self) -> bool:
        counts = sum(self.data.warning[i].number for i in _BAD_STATE_WARNINGS)
        return bool(counts > 0 or not (np.isfinite(self.data.qpos).all() and np.isfinite(self.data.qvel).all()))


class QuadTask(base.Task):
    """A :class:`quad_mj.tasks.Task` as a dm_control task.

    One agent step is one decision of ``task.action_repeat`` control periods (the Environment's
    ``n_sub_steps``), booked with the batched env's own functions; ``get_termination`` returns
    0.0 (terminal) out of bounds or diverged, 1.0 (episode over, bootstrapping continues) on
    success; the time limit is the Environment's.
    """

    def __init__(self, task: Task, random=None):
        self.task = task
        self._end_reason = EndReason.RUNNING
        self.goal = np.zeros(3)
        self.previous_action = np.zeros((1, 4))
        self.steps_in_goal = np.zeros(1, dtype=np.int64)
        self._obs = None
        self.reward_terms = {}
        super().__init__(random=random)

    def action_spec(self, physics):
        return specs.BoundedArray((self.task.action_dim,), np.float64, -1.0, 1.0,
                                  name=",".join(CHANNEL_NAMES[c] for c in self.task.channels))

    def initialize_episode(self, physics):
        start = self.task.initial_state.sample(self.random)
        self.goal = self.task.goal.sample(self.random, start["position"])
        physics.set_state(**start)
        physics.forward()  # keep dm_control's derived quantities current
        self.mixer = self.task.mixer(physics.airframe)
        self.previous_action = np.zeros((1, 4))
        self.steps_in_goal = np.zeros(1, dtype=np.int64)
        self._end_reason = EndReason.RUNNING
        self._reward = 0.0
        physics.periods = None            # base.Task.initialize_episode calls after_step: no step yet
        self._observe(physics)
        super().initialize_episode(physics)

    def before_step(self, action, physics):
        action = check_action(action, self.task.action_dim)
        if action.shape != (self.task.action_dim,):
            raise ValueError(f"action must have shape ({self.task.action_dim},), got {action.shape}")
        full = np.clip(expand_action(action[None], self.task.channels), -1.0, 1.0)
        physics.set_rpm_command(self.mixer.rpm_from_full_action(full))
        self.previous_action = full

    def after_step(self, physics):
        if physics.periods is None:
            return
        # the time limit is dm_control's: the task's own step count stays at 0
        out = period_outcomes(self.task, physics.periods, self.goal[None], self.steps_in_goal, np.zeros(1, np.int64))
        self.steps_in_goal = out.steps_in_goal[:, -1]
        obs, reward, _, _, info = decision_outcome(self.task, out, physics.periods.rotor_rpm,
                                                   self.previous_action, physics.airframe.hover_rpm)
        self._obs, self._reward = obs[0], float(reward[0])
        self._end_reason = EndReason(int(info["end_reason"][0]))
        self.reward_terms = {k[len("reward/"):]: float(v[0]) for k, v in info.items() if k.startswith("reward/")}

    def _observe(self, physics):
        rotor = physics.rotor_rpm()[None] if self.task.rotor_speed_observation else None
        self._obs = observation((physics.position() - self.goal)[None], physics.euler()[None],
                                physics.body_velocity()[None], physics.body_rates()[None],
                                self.previous_action, rotor, physics.airframe.hover_rpm,
                                self.task.position_error_clip)[0]

    def get_observation(self, physics):
        if self._obs is None:  # dm_control asks for the spec before the first episode
            self._observe(physics)
        names = [n for n, _ in OBSERVATION_LAYOUT] + (["rotor_speed"] if self.task.rotor_speed_observation else [])
        sizes = [s for _, s in OBSERVATION_LAYOUT] + ([4] if self.task.rotor_speed_observation else [])
        obs, start = collections.OrderedDict(), 0
        for name, size in zip(names, sizes):
            obs[name] = self._obs[start:start + size]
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
    physics = Physics.from_airframe(airframe, motor_model)
    environment_kwargs = dict(environment_kwargs or {})
    if "control_timestep" not in environment_kwargs and "n_sub_steps" not in environment_kwargs:
        environment_kwargs["n_sub_steps"] = task.action_repeat   # one agent step = one decision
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
