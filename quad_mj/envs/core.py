"""The batched task core: N drones of one task; one decision is one call into MuJoCo.

The gymnasium envs (single and vector), the TorchRL env and the dm_control task are thin
adapters over :class:`QuadTaskCore`. A decision
holds the action for ``task.action_repeat`` control periods: the simulator flies them in one
multi-threaded MuJoCo call and returns the k states, and one call of the periods kernel
(:mod:`quad_mj.envs.periods`) computes every period's reward terms, goal dwell, bounds and
non-finite checks from those (N, k) arrays; the observation is :func:`quad_mj.tasks.observation`
of each drone's end period.

Randomness: drone (row) k draws its initial states and goals from its own generator, seeded
from ``SeedSequence(seed, spawn_key=(row_offset + k,))``, so row k of a batch of any size and a
single env built with ``row_offset=k`` see the same episodes for the same seed and actions.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from quad_mj.sim.airframe import Airframe
from quad_mj.envs.conditions import PLANT_STATE_DIM, FlightConditions
from quad_mj.envs.periods import PERIOD_TERMS, DecisionOutcome, PeriodKernel, kinematics_now
from quad_mj.sim.model import CONTROL_PERIOD
from quad_mj.sim.physics import BatchSimulator, Periods
from quad_mj.tasks.layout import Layout
from quad_mj.tasks.task import (EndReason, InitialStateSampler, Task, get_task, integrate_error, observation,
                                shift_action_history)


@dataclasses.dataclass(frozen=True)
class GoalCurriculum:
    """Curriculum on goal distance: new goals are pulled towards their starts,
    ``goal = start + s (goal - start)``, with ``s`` ramped linearly from ``scale_from`` to 1 over
    ``length`` episodes or env steps (decisions summed over drones: ``unit``).

    The env applies it itself at each reset, from its own count of env steps or episodes (times
    ``share``, the number of envs that split the training batch, plus ``offset``, the progress
    of a resumed run), so it needs no message from the trainer and works with every collector
    backend. Evaluations use the task's own goals."""

    scale_from: float
    length: int
    unit: str = "env_steps"
    share: int = 1
    offset: int = 0

    UNITS = ("episodes", "env_steps")

    def __post_init__(self) -> None:
        if self.unit not in self.UNITS or not (0 <= self.scale_from <= 1) or self.length < 1 or self.share < 1:
            raise ValueError(f"GoalCurriculum needs unit in {self.UNITS}, scale_from in [0, 1], length >= 1 and "
                             f"share >= 1; got {self}")

    def scale(self, progress: int) -> float:
        """``s`` after ``progress`` episodes or env steps (the curriculum's unit)."""
        return min(1.0, self.scale_from + (1.0 - self.scale_from) * progress / self.length)

    def scale_at(self, episodes: int, env_steps: int) -> float:
        """``s`` of an env that has counted ``episodes`` and ``env_steps`` itself (times
        ``share``, plus ``offset``)."""
        return self.scale(self.offset + self.share * (episodes if self.unit == "episodes" else env_steps))


@dataclasses.dataclass(frozen=True)
class ConditionsCurriculum(GoalCurriculum):
    """Curriculum on the sim-to-real conditions (``Task.sim2real``): new episodes, and every
    decision after them, get the share ``s`` of the conditions
    (:attr:`~quad_mj.envs.conditions.FlightConditions.scale`: plant draws moved toward the
    nominal plant, noise, bias, wind and pushes times ``s``), ``s`` ramped as
    :class:`GoalCurriculum`'s. Evaluations fly the conditions in full."""


@dataclasses.dataclass(frozen=True)
class StartsCurriculum(GoalCurriculum):
    """Curriculum on the starts: each new episode starts from the task's sampler
    (``Task.initial_state``) with probability ``s`` and from ``easy`` otherwise, ``s`` ramped as
    :class:`GoalCurriculum`'s (``scale_from`` is the share of the task's starts at first). The
    choice is one uniform draw of the drone's generator before its start, so a run without the
    curriculum draws what it always drew. Evaluations fly the task's starts."""

    easy: InitialStateSampler | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.easy, InitialStateSampler):
            raise ValueError(f"StartsCurriculum needs the easy starts (an InitialStateSampler), got {self.easy!r}")


PRIVILEGED_STATE = Layout(("kinematics", 12), ("rotor_speed", 4), ("previous_action", 4), ("plant", PLANT_STATE_DIM),
                          ("wind_force", 3))
"""The true state an asymmetric critic sees (:meth:`QuadTaskCore.privileged_state`): the true
position error, Euler angles, body velocity and body rates (:meth:`QuadTaskCore.kinematics`), the
rotor speeds as ``w / w_hover - 1``, the previous full action, the plant draw (a row of
:data:`~quad_mj.tasks.sim2real.PLANT_STATE`) and the wind force [N]."""
PRIVILEGED_DIM = PRIVILEGED_STATE.size
"""Size of :meth:`QuadTaskCore.privileged_state` without the actor's memory."""
ACTOR_MEMORY = ("action_history", "error_integral")
"""The observation's fields that the true state does not hold (what the actor remembers)."""


def privileged_layout(task: Task, memory: bool = False) -> Layout:
    """The fields of :meth:`QuadTaskCore.privileged_state`: :data:`PRIVILEGED_STATE` and, with
    ``memory``, what the actor remembers and the true state does not hold, as the observation
    declares it (:attr:`Task.observation_layout`), in its order: the earlier actions
    (``task.action_history``) and the position-error integral (``task.error_integral``)."""
    if not memory:
        return PRIVILEGED_STATE
    observed = task.observation_layout
    return PRIVILEGED_STATE + observed.select(*(name for name in ACTOR_MEMORY if name in observed))


def privileged_dim(task: Task, memory: bool = False) -> int:
    return privileged_layout(task, memory).size


def model_options(task: Task) -> dict:
    """The :func:`~quad_mj.sim.model.build_model` options a model flying ``task`` needs (its
    sim-to-real conditions': the actuator delay, a centre of mass the plant draws may move)."""
    return {"action_latency": task.sim2real.action_latency,
            "movable_com": task.sim2real.plant.com_offset is not None}


def row_generators(seed: int | None, rows: range) -> list[np.random.Generator]:
    root = np.random.SeedSequence(seed)
    return [np.random.Generator(np.random.PCG64(
        np.random.SeedSequence(root.entropy, spawn_key=(k,)))) for k in rows]


def end_rotor_rpm(rotor_rpm: np.ndarray, last_period: np.ndarray) -> np.ndarray:
    """(N, 4) each drone's rotor speeds at its counted end period, from a decision's (N, k, 4)
    record (or (N, 1, 4) when only the decision's last state was kept)."""
    return rotor_rpm[:, -1] if rotor_rpm.shape[1] == 1 else rotor_rpm[np.arange(len(last_period)), last_period]


def end_observation(task: Task, outcome: DecisionOutcome, rotor_rpm: np.ndarray, previous_action: np.ndarray,
                       hover_rpm: float) -> np.ndarray:
    """The observation (:func:`quad_mj.tasks.observation`) of each drone's counted end period."""
    kin = outcome.kinematics
    rotor = end_rotor_rpm(rotor_rpm, outcome.last_period) if task.rotor_speed_observation else None
    return observation(kin[:, 0:3], kin[:, 3:6], kin[:, 6:9], kin[:, 9:12], previous_action, rotor, hover_rpm,
                       task.position_error_clip)


def decision_result(obs: np.ndarray, outcome: DecisionOutcome):
    """(obs, reward, terminated, truncated, info) of a booked decision, with copies of the
    kernel's buffers (a caller may keep them)."""
    reason = outcome.reason.copy()
    info = {"end_reason": reason, "distance": outcome.distance.copy(), "success": reason == EndReason.SUCCESS,
            **{f"reward/{name}": outcome.terms[:, i].copy() for i, name in enumerate(PERIOD_TERMS)}}
    return obs, outcome.reward.copy(), outcome.terminated.copy(), outcome.truncated.copy(), info


# ---- the core ----------------------------------------------------------------------------------

class QuadTaskCore:
    """N drones flying ``task``; no auto-reset (each front end applies its own semantics).

    ``step`` returns ``(obs, reward, terminated, truncated, info)`` as numpy arrays over the
    batch; ``info`` holds ``end_reason`` (:class:`~quad_mj.tasks.EndReason` values), ``distance``,
    ``success`` and one ``reward/<term>`` array per reward term. A drone whose episode ends at
    period j < k of a decision reports period j's observation, flags and info, and the reward
    summed over periods 0..j; its later periods are flown but not counted (the front end resets
    it). After a step, ``periods`` and ``outcome`` hold the decision's per-period states and what
    the kernel booked (per period too when ``record_periods`` is set, for recorders).

    ``model`` and ``data`` (one drone): fly an existing MuJoCo model and its MjData (the
    dm_control Physics'), built with :func:`model_options` of the task; ``time_limit=False``:
    no episode ends at the task's horizon (the front end keeps its own time limit).

    ``controller_airframe``: the airframe the controller believes it flies, when it is not the
    plant's ``airframe`` (a policy flown on another airframe): its mixer turns actions into rotor
    speeds, and its hover speed scales the observed rotor speeds; the plant, and the conditions'
    draws around it, are ``airframe``'s.
    """

    def __init__(self, task: str | Task, num_envs: int = 1, *, airframe: Airframe | None = None,
                 seed: int | None = None, row_offset: int = 0, nthread: int | None = None,
                 motor_model: str = "rpm", model=None, data=None, time_limit: bool = True,
                 controller_airframe: Airframe | None = None):
        self.task = get_task(task)
        self.num_envs = int(num_envs)
        self.sim = BatchSimulator(airframe, self.num_envs, nthread=nthread, motor_model=motor_model,
                                  model=model, data=data, **model_options(self.task))
        self.airframe = self.sim.airframe
        self.controller_airframe = controller_airframe or self.airframe
        self._hover_rpm = self.controller_airframe.hover_rpm      # computed once, not per observation
        self.mixer = self.task.mixer(self.controller_airframe)
        self.row_offset = int(row_offset)
        n = self.num_envs
        self.goal = np.zeros((n, 3))
        self.previous_action = np.zeros((n, 4))
        self.step_count = np.zeros(n, dtype=np.int64)
        self.steps_in_goal = np.zeros(n, dtype=np.int64)
        self.kernel = PeriodKernel(self.task, n, time_limit)
        self._rpm = np.zeros((n, 4))
        self._action = np.zeros((n, self.action_dim))
        self._mix = self.mixer.bound(self._action, self.previous_action, self._rpm)
        self.periods: Periods | None = None
        self.outcome: DecisionOutcome | None = None
        self.record_periods = False
        self.goal_scale = 1.0
        """New goals are ``start + goal_scale (goal - start)`` (1 = the task's own goals);
        :attr:`curriculum` sets it at every reset when given."""
        self.curriculum: GoalCurriculum | None = None
        self.conditions_curriculum: ConditionsCurriculum | None = None
        self.starts_curriculum: StartsCurriculum | None = None
        self.env_steps = 0
        """Decisions flown, summed over drones (the curriculum's clock)."""
        self.episodes = 0
        """Episodes ended and reset (the resets of rows after the first)."""
        self._started = np.zeros(n, bool)
        self.conditions = FlightConditions(self.task.sim2real.for_airframe(self.airframe), self.sim, self.airframe, self.task.max_steps,
                                           self.task.action_repeat, seed)
        self.action_history = np.zeros((n, self.task.action_history, 4)) if self.task.action_history else None
        self.error_integral = np.zeros((n, 3)) if self.task.error_integral else None
        self._measured: np.ndarray | None = None     # what the sensors showed at the last decision's end
        self._shown: np.ndarray | None = None        # the observation the front end was last given,
        self._shown_at_version = -1                  # made at this sim.version
        self.seed(seed)

    @property
    def observation_dim(self) -> int:
        return self.task.observation_dim

    @property
    def action_dim(self) -> int:
        return self.task.action_dim

    @property
    def rpm_command(self) -> np.ndarray:
        """(N, 4) rotor speeds the mixer commanded for the current decision [RPM]."""
        return self.sim.rpm_command

    def seed(self, seed: int | None) -> None:
        """Seed every random stream as a core built with ``seed`` has it: each drone's generator
        (starts, goals, condition draws) and the conditions' noise stream (sensor and motor noise,
        gusts)."""
        self._rngs = row_generators(seed, range(self.row_offset, self.row_offset + self.num_envs))
        self.conditions.seed(seed)

    def reset(self, ids=None, seed: int | None = None) -> np.ndarray:
        """Reset rows ``ids`` (all by default) with fresh samples; returns the full (N, d) obs:
        the reset rows' new observation, and for the others the one the last decision (or reset)
        gave them, unless the simulator was stepped or reset outside this core since."""
        if seed is not None:
            self.seed(seed)
        if self._measured is not None:
            self._end_observation()      # what the last decision showed: kept where not reset
        version = self.sim.version
        if ids is None:
            idx = np.arange(self.num_envs)
        else:
            ids = np.asarray(ids)
            idx = np.flatnonzero(ids) if ids.dtype == bool else ids.astype(np.int64).reshape(-1)
        if idx.size:
            self.episodes += int(self._started[idx].sum())
            self._started[idx] = True
            if self.curriculum is not None:
                self.goal_scale = self.curriculum.scale_at(self.episodes, self.env_steps)
            if self.conditions_curriculum is not None:
                self.conditions.scale = self.conditions_curriculum.scale_at(self.episodes, self.env_steps)
            hover_rpm = self.airframe.hover_rpm       # the plant's: the unit of a sampler's rotor_speed
            samplers = [self.task.initial_state] * idx.size
            if self.starts_curriculum is not None:
                share = self.starts_curriculum.scale_at(self.episodes, self.env_steps)
                samplers = [self.task.initial_state if self._rngs[i].random() < share else self.starts_curriculum.easy
                            for i in idx]
            samples = [sampler.sample(self._rngs[i], hover_rpm) for sampler, i in zip(samplers, idx)]
            if any("rotor_rpm" in s for s in samples):          # a sampler without rotor speeds starts at hover
                for s in samples:
                    s.setdefault("rotor_rpm", np.full(4, float(hover_rpm)))
            starts = {k: np.array([s[k] for s in samples]) for k in samples[0]}
            goals = np.array([self.task.goal.sample(self._rngs[i], starts["position"][j])
                              for j, i in enumerate(idx)], dtype=np.float64).reshape(-1, 3)
            if self.goal_scale != 1.0:
                goals = starts["position"] + self.goal_scale * (goals - starts["position"])
            self.goal[idx] = goals
            self.sim.reset(idx, **starts)
            self.previous_action[idx] = 0.0
            self.step_count[idx] = 0
            self.steps_in_goal[idx] = 0
            if self.action_history is not None:
                self.action_history[idx] = 0.0
            if self.error_integral is not None:
                self.error_integral[idx] = 0.0
            self.conditions.reset(idx, self._rngs, self.kinematics(idx) if self.conditions.latency else None)
        if idx.size == self.num_envs or self._shown is None or self._shown_at_version != version:
            obs = self.observe()
        else:
            # Only the reset rows are new: the others keep what the last decision showed (its
            # latency and noise included), and only the reset rows are computed.
            obs = self._shown.copy()
            obs[idx] = self._observation(self.conditions.measure(self.kinematics(idx), None, None, rows=idx),
                                         self.sim.rotor_rpm_of(idx) if self.task.rotor_speed_observation else None,
                                         idx)
        self._measured = None
        self._shown, self._shown_at_version = obs, self.sim.version
        return obs.copy()                       # the caller's to keep or change

    def kinematics(self, rows: np.ndarray | None = None) -> np.ndarray:
        """(N, 12) the true position error, Euler angles, body velocity and body rates now (of
        drones ``rows`` only when given)."""
        return kinematics_now(self.sim.qpos, self.sim.qvel, self.goal, rows)

    def observe(self) -> np.ndarray:
        """The (N, d) observation of the current state, as the sensors show it."""
        rotor = self.sim.rotor_rpm if self.task.rotor_speed_observation else None
        return self._observation(self.conditions.measure(self.kinematics(), None, None), rotor)

    def _observation(self, kin: np.ndarray, rotor: np.ndarray | None, rows: np.ndarray | None = None) -> np.ndarray:
        """The observation of every drone from its measured kinematics, or of drones ``rows``."""
        def of(array):
            return array if rows is None or array is None else array[rows]
        return observation(kin[:, 0:3], kin[:, 3:6], kin[:, 6:9], kin[:, 9:12], of(self.previous_action), rotor,
                           self._hover_rpm, self.task.position_error_clip, of(self.action_history),
                           of(self.error_integral))

    def step(self, action, periods: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """One decision (:meth:`decide`) as (obs, reward, terminated, truncated, info) arrays."""
        outcome = self.decide(action, periods)
        return decision_result(self.end_observation(), outcome)

    def decide(self, action, periods: int | None = None) -> DecisionOutcome:
        """One decision: Action2RPM, then the action held for ``task.action_repeat`` control
        periods (or ``periods``), flown in one call and booked in one kernel call; returns the
        kernel's outcome (its buffers: the next decision overwrites them)."""
        shape = action.shape if type(action) is np.ndarray else np.shape(action)
        if shape != (self.num_envs, self.action_dim):
            raise ValueError(f"action must have shape ({self.num_envs}, {self.action_dim}) for "
                             f"task {self.task.name!r} (channels {self.task.channels}), got {shape}")
        np.copyto(self._action, action)     # one float64 buffer: the mixer keeps its address
        self._shown = None
        before = None if self.action_history is None else self.previous_action.copy()
        # The mixer writes the full action into previous_action (the next observation's), or
        # refuses a NaN or inf action before writing anything; the history moves only after it.
        self._mix()                         # self._action -> self.previous_action, self._rpm
        if before is not None:              # the actions before the previous one
            shift_action_history(self.action_history, before)
        k = self.task.action_repeat if periods is None else int(periods)
        conditions = self.conditions
        active = conditions.active                  # on the nominal plant: none of its calls
        if active:
            self.sim.command_clamped(conditions.command(self._rpm, k))
            conditions.hold_wind(k)
        else:
            self.sim.command_clamped(self._rpm)
        self.periods = self.sim.advance(k)
        self.outcome = outcome = self.kernel(self.periods, self.goal, self.steps_in_goal, self.step_count,
                                       self.record_periods, kinematics=conditions.latency > 0)
        self.step_count += k
        self.env_steps += self.num_envs
        self.steps_in_goal[:] = outcome.steps_in_goal
        self._measured = conditions.measure(outcome.kinematics, outcome.period_kinematics, outcome.last_period) \
            if active else outcome.kinematics
        if self.error_integral is not None:
            self.error_integral[:] = integrate_error(self.error_integral, self._measured[:, 0:3], k * CONTROL_PERIOD,
                                                     self.task.error_integral, self.task.error_integral_radius)
        return self.outcome

    def end_observation(self) -> np.ndarray:
        """The observation that ends the last decision, as the sensors show it."""
        return self._end_observation().copy()

    def _end_observation(self) -> np.ndarray:
        """:meth:`end_observation`, computed once per decision and kept (not copied)."""
        if self._shown is None:
            rotor = end_rotor_rpm(self.periods.rotor_rpm, self.outcome.last_period) \
                if self.task.rotor_speed_observation else None
            self._shown, self._shown_at_version = self._observation(self._measured, rotor), self.sim.version
        return self._shown

    def privileged_state(self, memory: bool = False) -> np.ndarray:
        """(N, :func:`privileged_dim`) float32 what an asymmetric critic may see: the true
        kinematics and rotor speeds (after the last decision, or the reset), the previous full
        action, the plant draw (:data:`~quad_mj.tasks.sim2real.PLANT_STATE`) and the wind force
        (:data:`PRIVILEGED_STATE`); with ``memory`` also the actor's memory (:func:`privileged_layout`),
        without which the value of a state would not depend on, say, how far the error integral has wound up."""
        layout = privileged_layout(self.task, memory)
        parts = {"kinematics": self.kinematics(), "rotor_speed": self.sim.rotor_rpm / self._hover_rpm - 1.0,
                 "previous_action": self.previous_action, "plant": self.conditions.plant_state,
                 "wind_force": self.conditions.wind_force}
        held = {"action_history": self.action_history, "error_integral": self.error_integral}
        parts.update((name, held[name]) for name in layout.names if name in held)
        return layout.pack(parts, dtype=np.float32)

    def state(self):
        return self.sim.state()
