"""The quadcopter domain for dm_control, in the style of ``dm_control/suite/cartpole.py``.

>>> from quad_mj import suite
>>> env = suite.load("quadcopter", "pitch", task_kwargs={"random": 0})
>>> timestep = env.reset()

A third-party domain keeps its own registry (dm_control's ``suite._DOMAINS`` is private);
:func:`load` mirrors ``dm_control.suite.load``. The physics is the same plugin model as every
other front end's, one agent step is one decision of ``task.action_repeat`` control periods, and
its observation, reward and episode end come from the batched env's own bookkeeping (the periods
kernel, :mod:`quad_mj.envs.periods`).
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

from quad_mj.sim.airframe import Airframe
from quad_mj.envs.core import booked_observation
from quad_mj.envs.periods import PERIOD_TERMS, PeriodKernel
from quad_mj.sim.mixer import CHANNEL_NAMES
from quad_mj.sim.model import GOAL_BODY, GOAL_GEOM, build_model
from quad_mj.sim.physics import (_BAD_STATE_WARNINGS, Periods, act_from_rpm, body_velocity, euler_zyx,
                             initial_state_arrays, rotor_rpm_from_act, thrust_from_rpm)
from quad_mj.tasks.task import OBSERVATION_LAYOUT, ROTOR_OBSERVATION, EndReason, Task, get_task, observation

SUITE = containers.TaggedTasks()


class Physics(dm_mujoco.Physics):
    """Named accessors for the quadcopter, and a ``step`` that records each control period.

    The rotor model is MuJoCo's own (the ``quad_mj.sim.rotor`` plugin in the model), so a step is
    plain ``mj_step``; :meth:`step` keeps the state after each of its ``nstep`` periods for the
    task's per-period bookkeeping (the same periods kernel as the batched env).
    """

    airframe: Airframe
    motor_model: str

    @classmethod
    def from_airframe(cls, airframe: Airframe | None = None, motor_model: str = "rpm") -> "Physics":
        """The airframe's model with the visual scene (:func:`quad_mj.sim.model.add_scene`: skybox,
        visual-only floor, the goal marker that :class:`QuadTask` moves to each episode's goal,
        the ``overview`` camera); its dynamics are the batched env's bit for bit."""
        airframe = airframe or Airframe()
        physics = cls.from_model(dm_mujoco.wrapper.MjModel(build_model(airframe, motor_model=motor_model,
                                                                        scene=True)))
        physics.airframe = airframe
        physics.motor_model = motor_model
        physics.rpm_command = np.full((1, 4), airframe.hover_rpm)
        physics.periods = None
        return physics

    def step(self, nstep: int = 1) -> None:
        m, d = self.model.ptr, self.data.ptr
        periods = self._records(nstep)
        periods.start_time[0] = d.time
        views = self.__dict__.get("_state_views")
        if views is None or views[0] is not d:       # MjData's arrays, viewed once per MjData
            views = self.__dict__["_state_views"] = (d, d.qpos, d.qvel, d.act)
        _, qpos, qvel, act = views
        for j in range(nstep):
            mujoco.mj_step(m, d)
            periods.qpos[0, j], periods.qvel[0, j], periods.act[0, j] = qpos, qvel, act
            periods.time[0, j] = d.time
        if self.motor_model != "rpm":
            periods.rotor_rpm[:] = rotor_rpm_from_act(periods.act, self.airframe.ct, self.motor_model)
        self.periods = periods

    def _records(self, nstep: int) -> Periods:
        """The buffers a step of ``nstep`` periods records into (the same ones every such step)."""
        cache = self.__dict__.setdefault("_period_records", {})
        if nstep not in cache:
            m = self.model.ptr
            act = np.empty((1, nstep, m.na))
            cache[nstep] = Periods(np.empty((1, nstep, m.nq)), np.empty((1, nstep, m.nv)),
                                   act if self.motor_model == "rpm" else np.empty_like(act), act,
                                   np.empty((1, nstep)), np.zeros(1), m.opt.timestep)
        return cache[nstep]



    def set_rpm_command(self, rpm: np.ndarray) -> None:
        self.rpm_command[:] = np.clip(np.reshape(rpm, (1, 4)), self.airframe.rpm_min, self.airframe.rpm_max)
        self.data.ctrl[:] = act_from_rpm(self.rpm_command[0], self.airframe.ct, self.motor_model)

    def set_state(self, position, euler, velocity, body_rates, rotor_rpm=None) -> None:
        qpos, qvel, rpm = initial_state_arrays(self.airframe, 1, position, euler, velocity,
                                               body_rates, rotor_rpm)
        self.data.qpos[:] = qpos[0]
        self.data.qvel[:] = qvel[0]
        self.data.act[:] = act_from_rpm(rpm[0], self.airframe.ct, self.motor_model)
        self.data.ctrl[:] = self.data.act
        self.rpm_command[:] = rpm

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
        self._goal = np.zeros((1, 3))
        self.previous_action = np.zeros((1, 4))
        self.steps_in_goal = np.zeros(1, dtype=np.int64)
        self._obs = None
        self._terms = [0.0] * len(PERIOD_TERMS)
        self.kernel = PeriodKernel(task, 1)
        layout = list(OBSERVATION_LAYOUT) + ([ROTOR_OBSERVATION] if task.rotor_speed_observation else [])
        ends = np.cumsum([size for _, size in layout])
        self._parts = [(name, slice(end - size, end)) for (name, size), end in zip(layout, ends)]
        self._no_time_limit = np.zeros(1, np.int64)   # the time limit is dm_control's
        super().__init__(random=random)

    @property
    def goal(self) -> np.ndarray:
        """This episode's goal position [m]."""
        return self._goal[0]

    @goal.setter
    def goal(self, value) -> None:
        self._goal[0] = value

    def action_spec(self, physics):
        return specs.BoundedArray((self.task.action_dim,), np.float64, -1.0, 1.0,
                                  name=",".join(CHANNEL_NAMES[c] for c in self.task.channels))

    def initialize_episode(self, physics):
        start = self.task.initial_state.sample(self.random)
        self.goal = self.task.goal.sample(self.random, start["position"])
        physics.set_state(**start)
        _show_goal(physics, self.goal, self.task.goal_radius)
        physics.forward()  # keep dm_control's derived quantities current
        mixed_for = getattr(self, "_mixed_for", (None, None))
        if mixed_for[0] is not physics.airframe or mixed_for[1] is not physics.rpm_command:
            self.mixer = self.task.mixer(physics.airframe)
            self._action = np.zeros((1, self.task.action_dim))
            self._mix = self.mixer.bound(self._action, self.previous_action, physics.rpm_command)
            self._mixed_for = (physics.airframe, physics.rpm_command)
            self._hover_rpm = physics.airframe.hover_rpm
        self.previous_action[:] = 0.0
        self.steps_in_goal[:] = 0
        self._end_reason = EndReason.RUNNING
        self._reward = 0.0
        physics.periods = None            # base.Task.initialize_episode calls after_step: no step yet
        self._observe(physics)
        super().initialize_episode(physics)

    def before_step(self, action, physics):
        if np.shape(action) != (self.task.action_dim,):
            raise ValueError(f"action must have shape ({self.task.action_dim},), got {np.shape(action)}")
        self._action[0] = action
        self._mix()                       # -> self.previous_action, physics.rpm_command
        rpm = physics.rpm_command[0]
        physics.data.ctrl[:] = rpm if physics.motor_model == "rpm" else thrust_from_rpm(rpm, physics.airframe.ct)

    def after_step(self, physics):
        if physics.periods is None:
            return
        book = self.kernel(physics.periods, self._goal, self.steps_in_goal, self._no_time_limit)
        self.steps_in_goal[:] = book.steps_in_goal
        self._obs = booked_observation(self.task, book, physics.periods.rotor_rpm, self.previous_action,
                                       self._hover_rpm)[0]
        self._reward, self._end_reason = float(book.reward[0]), int(book.reason[0])
        self._terms = book.terms[0].tolist()

    @property
    def reward_terms(self) -> dict[str, float]:
        """The last step's reward terms (summed over its periods), by name."""
        return dict(zip(PERIOD_TERMS, self._terms))

    def _observe(self, physics):
        rotor = physics.rotor_rpm()[None] if self.task.rotor_speed_observation else None
        self._obs = observation((physics.position() - self.goal)[None], physics.euler()[None],
                                physics.body_velocity()[None], physics.body_rates()[None],
                                self.previous_action, rotor, physics.airframe.hover_rpm,
                                self.task.position_error_clip)[0]

    def get_observation(self, physics):
        if self._obs is None:  # dm_control asks for the spec before the first episode
            self._observe(physics)
        return collections.OrderedDict((name, self._obs[part]) for name, part in self._parts)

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
        return EndReason(self._end_reason)


def _show_goal(physics, goal: np.ndarray, radius: float) -> None:
    """Move the scene's goal marker (a mocap body) to ``goal``, sized as the task's goal ball."""
    model = physics.model.ptr
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, GOAL_BODY)
    if body < 0 or model.body_mocapid[body] < 0:
        return                                  # a Physics built without the scene
    physics.data.mocap_pos[model.body_mocapid[body]] = goal
    geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, GOAL_GEOM)
    model.geom_size[geom, 0] = model.geom_rbound[geom] = radius


def _make(task: Task, time_limit=None, random=None, environment_kwargs=None, airframe=None,
          motor_model="rpm"):
    if task.sim2real.active or task.action_history or task.error_integral:
        raise ValueError(f"task {task.name!r} has sim-to-real conditions or observation options (sim2real, "
                         "action_history, error_integral) that the dm_control front end does not apply; use "
                         "the gymnasium or TorchRL env, which do")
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
