"""The quadcopter domain for dm_control, in the style of ``dm_control/suite/cartpole.py``.

>>> from quad_mj import suite
>>> env = suite.load("quadcopter", "pitch", task_kwargs={"random": 0})
>>> timestep = env.reset()

A third-party domain keeps its own registry (dm_control's ``suite._DOMAINS`` is private);
:func:`load` mirrors ``dm_control.suite.load``. :class:`QuadTask` is a thin adapter over the
shared decision core: a one-drone :class:`~quad_mj.envs.core.QuadTaskCore` whose simulator
flies the :class:`Physics`' own MjModel and MjData (the scene model, with its goal marker and
cameras). The core resets each episode and takes each decision, so every task option flies here
as in the gymnasium and TorchRL envs, to the bit: sim-to-real conditions (plant draws, sensor
noise, bias and latency, action latency, motor noise, wind), action history and error integral.

One agent step is one decision: ``before_step`` hands the action to the physics, whose
``step(n_sub_steps)`` flies it through the core (``n_sub_steps`` is ``task.action_repeat``
unless ``environment_kwargs`` set it), and ``after_step`` reads what the periods kernel booked.
The time limit is dm_control's (the task horizon by default); ``get_termination`` is 0.0 on a
crash (out of bounds, diverged), 1.0 on success (the episode ends, bootstrapping continues). At
the time limit dm_control's Environment gives the discount 1.0 whatever the task says, so a crash
in an episode's last step ends it with 1.0 there, where the gymnasium env reports it terminated.

Randomness: with ``random`` an int, the core is seeded with it, so the episodes are those of
``QuadEnv(task).reset(seed=random)`` and of the resets after it; with a ``RandomState`` or None
the core's seed is drawn from dm_control's ``task.random``.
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
from quad_mj.envs.core import QuadTaskCore, model_options
from quad_mj.envs.periods import PERIOD_TERMS
from quad_mj.sim.mixer import CHANNEL_NAMES
from quad_mj.sim.model import GOAL_BODY, GOAL_GEOM, build_model
from quad_mj.sim.physics import (_BAD_STATE_WARNINGS, PLANT_FIELDS, act_from_rpm, body_velocity, euler_zyx,
                             initial_state_arrays, rotor_rpm_from_act)
from quad_mj.tasks.task import EndReason, Task, crashed, get_task

SUITE = containers.TaggedTasks()


class Physics(dm_mujoco.Physics):
    """Named accessors for the quadcopter, and a ``step`` that flies the task's pending decision.

    The rotor model is MuJoCo's own (the ``quad_mj.rotor`` plugin in the model, :mod:`quad_mj.sim.rotor`). After
    :meth:`QuadTask.before_step`, :meth:`step` flies that decision through the task's core: its
    ``nstep`` control periods in one call, booked by the periods kernel. Without a pending
    decision it is plain ``mj_step`` (e.g. after :meth:`set_rpm_command`).
    """

    airframe: Airframe
    motor_model: str
    pending_decision: tuple | None = None
    """(core, (1, action_dim) action) that the next :meth:`step` flies (:meth:`QuadTask.before_step`)."""

    @classmethod
    def from_airframe(cls, airframe: Airframe | None = None, motor_model: str = "rpm", *,
                      action_latency: int = 0, movable_com: bool = False) -> "Physics":
        """The airframe's model with the visual scene (:func:`quad_mj.sim.model.add_scene`: skybox,
        visual-only floor, the goal marker that :class:`QuadTask` moves to each episode's goal,
        the ``overview`` camera); its dynamics are the batched env's bit for bit.
        ``action_latency`` and ``movable_com``: the model options a task's sim-to-real conditions
        need (:func:`quad_mj.envs.core.model_options`)."""
        airframe = airframe or Airframe()
        options = {"action_latency": int(action_latency), "movable_com": bool(movable_com)}
        physics = cls.from_model(dm_mujoco.wrapper.MjModel(build_model(airframe, motor_model=motor_model,
                                                                        scene=True, **options)))
        physics.airframe = airframe
        physics.motor_model = motor_model
        physics.model_options = options
        physics.rpm_command = np.full((1, 4), airframe.hover_rpm)
        physics.nominal_plant = {name: getattr(physics.model.ptr, name).copy() for name in PLANT_FIELDS}
        return physics

    def step(self, nstep: int = 1) -> None:
        """Fly the pending decision for ``nstep`` control periods, or ``nstep`` plain ``mj_step``s."""
        pending, self.pending_decision = self.pending_decision, None
        if pending is None:
            mujoco.mj_step(self.model.ptr, self.data.ptr, nstep)
        else:
            core, action = pending
            core.decide(action, nstep)

    def restore_nominal_plant(self) -> None:
        """Write the nominal airframe's values back into the model fields a plant draw changes
        (a core flying sim-to-real conditions draws them into this model), keeping the state."""
        m = self.model.ptr
        changed = [name for name, value in self.nominal_plant.items() if not np.array_equal(getattr(m, name), value)]
        if changed:
            for name in changed:
                getattr(m, name)[:] = self.nominal_plant[name]
            qpos = self.data.qpos.copy()
            mujoco.mj_setConst(m, self.data.ptr)
            self.data.qpos[:] = qpos

    def set_rpm_command(self, rpm: np.ndarray) -> None:
        self.rpm_command[:] = np.clip(np.reshape(rpm, (1, 4)), self.airframe.rpm_min, self.airframe.rpm_max)
        self.data.ctrl[:] = act_from_rpm(self.rpm_command[0], self.airframe, self.motor_model)

    def set_state(self, position, euler, velocity, body_rates, rotor_rpm=None) -> None:
        qpos, qvel, rpm = initial_state_arrays(self.airframe, 1, position, euler, velocity,
                                               body_rates, rotor_rpm)
        self.data.qpos[:] = qpos[0]
        self.data.qvel[:] = qvel[0]
        self.data.act[:] = act_from_rpm(rpm[0], self.airframe, self.motor_model)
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
        return rotor_rpm_from_act(self.data.act, self.airframe, self.motor_model)

    def diverged(self) -> bool:
        counts = sum(self.data.warning[i].number for i in _BAD_STATE_WARNINGS)
        return bool(counts > 0 or not (np.isfinite(self.data.qpos).all() and np.isfinite(self.data.qvel).all()))


class QuadTask(base.Task):
    """A :class:`quad_mj.tasks.Task` as a dm_control task, over a one-drone
    :class:`~quad_mj.envs.core.QuadTaskCore` (:attr:`core`).

    The core is built at the first episode on the physics it is given and flies that physics' own
    MjModel and MjData: :meth:`initialize_episode` is the core's reset, and one agent step is one
    :meth:`~quad_mj.envs.core.QuadTaskCore.decide` of the Environment's ``n_sub_steps`` control
    periods (:meth:`Physics.step`). ``get_termination`` returns 0.0 (terminal) on a crash (out of
    bounds, diverged), 1.0 (episode over, bootstrapping continues) on success, None otherwise;
    the time limit is the Environment's. ``time_limit_at_horizon``: the Environment's time limit is
    the task's horizon, so the core ends an episode there as the gymnasium env does (counting the
    reward up to the horizon's period); otherwise the core ends none at the horizon.
    """

    def __init__(self, task: Task, random=None, time_limit_at_horizon: bool = True):
        integer = isinstance(random, (int, np.integer)) and not isinstance(random, bool)
        self._seed = int(random) if integer else None
        self._time_limit = bool(time_limit_at_horizon)
        self.task = task
        self._end_reason = EndReason.RUNNING
        self._reward = 0.0
        self._awaiting = False
        self._decided = False              # a decision was booked since the episode began
        super().__init__(random=random)

    @property
    def task(self) -> Task:
        return self._task

    @task.setter
    def task(self, task: Task) -> None:
        """A new task: the next episode builds a core for it."""
        self._task = get_task(task)
        self._core: QuadTaskCore | None = None
        self._pending: tuple | None = None     # (core, (1, action_dim) action buffer): a decision to fly
        self._obs = None
        self._action_shape = (self._task.action_dim,)
        self._parts = list(self._task.observation_layout.slices.items())     # (name, slice), by field

    @property
    def core(self) -> QuadTaskCore | None:
        """The decision core flying this task (None before the first episode)."""
        return self._core

    def core_for(self, physics) -> QuadTaskCore:
        """The core flying ``physics``: this task's, built anew for another physics (or MjData,
        airframe or motor model). Seeded with the int ``random`` the task was given, else with
        a seed drawn from :attr:`random`."""
        core = self._core
        if (core is not None and core.sim.batch.data is physics.data.ptr and core.airframe is physics.airframe
                and core.sim.motor_model == physics.motor_model):
            return core
        options = model_options(self.task)
        built = getattr(physics, "model_options", options)
        if built != options:
            raise ValueError(f"task {self.task.name!r} needs a Physics built with {options} "
                             f"(Physics.from_airframe(..., **quad_mj.envs.core.model_options(task))), not {built}")
        if hasattr(physics, "nominal_plant"):
            physics.restore_nominal_plant()        # an earlier core's plant draw
        seed = self._seed if self._seed is not None else int(self.random.randint(0, 2**32, dtype=np.int64))
        self._core = QuadTaskCore(self.task, 1, airframe=physics.airframe, seed=seed,
                                  motor_model=physics.motor_model, model=physics.model.ptr, data=physics.data.ptr,
                                  time_limit=self._time_limit)
        self._pending = (self._core, np.zeros((1, self.task.action_dim)))
        return self._core

    @property
    def goal(self) -> np.ndarray:
        """This episode's goal position [m]."""
        return np.zeros(3) if self._core is None else self._core.goal[0]

    @goal.setter
    def goal(self, value) -> None:
        self._core.goal[0] = value

    @property
    def previous_action(self) -> np.ndarray:
        """(1, 4) the last decision's full action (the observation's)."""
        return np.zeros((1, 4)) if self._core is None else self._core.previous_action

    @property
    def steps_in_goal(self) -> np.ndarray:
        return np.zeros(1, np.int64) if self._core is None else self._core.steps_in_goal

    @property
    def mixer(self):
        return None if self._core is None else self._core.mixer

    def action_spec(self, physics):
        return specs.BoundedArray((self.task.action_dim,), np.float64, -1.0, 1.0,
                                  name=",".join(CHANNEL_NAMES[c] for c in self.task.channels))

    def initialize_episode(self, physics):
        core = self.core_for(physics)
        physics.pending_decision = None
        self._obs = core.reset()[0]
        _show_goal(physics, core.goal[0], self.task.goal_radius)
        physics.forward()  # keep dm_control's derived quantities current
        self._end_reason = EndReason.RUNNING
        self._reward = 0.0
        self._awaiting = self._decided = False     # base.Task.initialize_episode calls after_step: no step yet
        super().initialize_episode(physics)

    def before_step(self, action, physics):
        if (action.shape if type(action) is np.ndarray else np.shape(action)) != self._action_shape:
            raise ValueError(f"action must have shape ({self.task.action_dim},), got {np.shape(action)}")
        pending = self._pending
        pending[1][0] = action            # the core's mixer refuses a NaN or inf action, naming it
        physics.pending_decision = pending
        self._awaiting = True

    def after_step(self, physics):
        if not self._awaiting:
            return
        self._awaiting = False
        core = self._core
        outcome = core.outcome
        self._obs = core.end_observation()[0]
        self._reward, self._end_reason = outcome.reward.item(0), outcome.reason.item(0)
        self._decided = True

    @property
    def reward_terms(self) -> dict[str, float]:
        """The last step's reward terms (summed over its periods), by name."""
        terms = self._core.outcome.terms[0].tolist() if self._decided else [0.0] * len(PERIOD_TERMS)
        return dict(zip(PERIOD_TERMS, terms))

    def get_observation(self, physics):
        obs = self._obs
        if obs is None:  # dm_control asks for the spec before the first episode: zeros of the layout
            obs = np.zeros(self.task.observation_dim, np.float32)    # float32, as every observation
        return collections.OrderedDict([(name, obs[part]) for name, part in self._parts])

    def get_reward(self, physics):
        return self._reward

    def get_termination(self, physics):
        if crashed(self._end_reason):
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
    physics = Physics.from_airframe(airframe, motor_model, **model_options(task))
    environment_kwargs = dict(environment_kwargs or {})
    if "control_timestep" not in environment_kwargs and "n_sub_steps" not in environment_kwargs:
        environment_kwargs["n_sub_steps"] = task.action_repeat   # one agent step = one decision
    time_limit = task.horizon if time_limit is None else time_limit
    return control.Environment(physics, QuadTask(task, random, time_limit_at_horizon=time_limit == task.horizon),
                               time_limit=time_limit, **environment_kwargs)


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
