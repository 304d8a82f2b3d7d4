"""The batched task core: N drones of one task; one decision is one call into MuJoCo.

The gymnasium envs (single and vector) and the TorchRL env are thin adapters over
:class:`QuadTaskCore`; the dm_control task calls the same :func:`decision_outcome` on its own
physics. A decision holds the action for ``task.action_repeat`` control periods: the simulator
flies them in one multi-threaded MuJoCo call and returns the k states, and the per-period
reward terms, goal dwell, bounds and non-finite checks are computed from those (N, k) arrays at
once (:func:`period_outcomes`), with the task functions of :mod:`quad_mj.tasks`.

Randomness: drone (row) k draws its initial states and goals from its own generator, seeded
from ``SeedSequence(seed, spawn_key=(row_offset + k,))``, so row k of a batch of any size and a
single env built with ``row_offset=k`` see the same episodes for the same seed and actions.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from quad_mj.airframe import Airframe
from quad_mj.mixer import check_action, expand_action
from quad_mj.physics import BatchSimulator, Periods, body_velocity, euler_zyx
from quad_mj.reward import position_distance
from quad_mj.tasks import EndReason, Task, episode_end, get_task, observation, task_reward


def row_generators(seed: int | None, rows: range) -> list[np.random.Generator]:
    root = np.random.SeedSequence(seed)
    return [np.random.Generator(np.random.PCG64(
        np.random.SeedSequence(root.entropy, spawn_key=(k,)))) for k in rows]


# ---- one decision's bookkeeping, vectorized over (drones, periods) ----------------------------

def dwell_counts(inside: np.ndarray, steps_in_goal: np.ndarray) -> np.ndarray:
    """(N, k) consecutive periods in the goal ball up to each period, continuing the count of
    the decision before (``steps_in_goal``, (N,)); 0 at a period outside the ball."""
    k = inside.shape[1]
    period = np.arange(k)
    last_outside = np.maximum.accumulate(np.where(inside, -1, period), axis=1)
    return np.where(last_outside >= 0, period - last_outside, steps_in_goal[:, None] + period + 1)


@dataclasses.dataclass
class PeriodOutcomes:
    """Everything the task says about each of the k periods of a decision, (N, k) arrays."""

    position_error: np.ndarray      # (N, k, 3)
    euler: np.ndarray               # (N, k, 3)
    body_velocity: np.ndarray       # (N, k, 3)
    body_rates: np.ndarray          # (N, k, 3)
    distance: np.ndarray
    steps_in_goal: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    reason: np.ndarray
    reward: np.ndarray
    terms: dict[str, np.ndarray]


def period_outcomes(task: Task, periods: Periods, goal: np.ndarray, steps_in_goal: np.ndarray,
                    step_count: np.ndarray) -> PeriodOutcomes:
    """Kinematics, goal dwell, episode end and reward of every period of one decision.

    ``steps_in_goal`` and ``step_count`` are the (N,) counters before the decision. A diverged
    drone's kinematics are zeroed (its state is meaningless; the others' arithmetic stays clean)."""
    qpos, qvel = periods.qpos, periods.qvel
    quat = qpos[..., 3:7]
    err = qpos[..., 0:3] - goal[:, None, :]
    euler, vel_b, rates = euler_zyx(quat), body_velocity(quat, qvel[..., 0:3]), qvel[..., 3:6]
    finite = ~periods.diverged
    if not finite.all():
        err, euler, vel_b, rates = (np.where(finite[..., None], a, 0.0) for a in (err, euler, vel_b, rates))
    distance = position_distance(err)
    dwell = dwell_counts(distance <= task.goal_radius, steps_in_goal)
    count = step_count[:, None] + np.arange(1, qpos.shape[1] + 1)
    terminated, truncated, reason = episode_end(task, distance, euler, rates, finite, dwell, count)
    reward, terms = task_reward(task, err, euler, vel_b, rates, reason)
    return PeriodOutcomes(err, euler, vel_b, rates, distance, dwell, terminated, truncated, reason,
                          reward, terms)


def decision_outcome(task: Task, out: PeriodOutcomes, rotor_rpm: np.ndarray, previous_action: np.ndarray,
                     hover_rpm: float):
    """(obs, reward, terminated, truncated, info) of a decision from its periods' outcomes.

    A drone whose episode ends at period j < k returns the observation, flags and info of
    period j, and the reward (and each ``reward/<term>``) summed over periods 0..j, added in
    period order (as a loop over the periods would); later periods are flown but discarded
    (the front end resets the drone)."""
    n, k = out.reward.shape
    ended = out.terminated | out.truncated
    last = np.where(ended.any(1), ended.argmax(1), k - 1)
    rows = np.arange(n)
    counted = np.arange(k) <= last[:, None]
    names = list(out.terms)
    stacked = np.stack([out.reward] + [out.terms[name] for name in names], axis=-1)
    sums = np.add.accumulate(np.where(counted[..., None], stacked, 0.0), axis=1)[:, -1]
    rotor = rotor_rpm[rows, last] if task.rotor_speed_observation else None
    obs = observation(out.position_error[rows, last], out.euler[rows, last], out.body_velocity[rows, last],
                      out.body_rates[rows, last], previous_action, rotor, hover_rpm,
                      task.position_error_clip)
    reason = out.reason[rows, last]
    info = {"end_reason": reason, "distance": out.distance[rows, last],
            "success": reason == EndReason.SUCCESS,
            **{f"reward/{name}": sums[:, i + 1] for i, name in enumerate(names)}}
    return obs, sums[:, 0], out.terminated[rows, last], out.truncated[rows, last], info


# ---- the core ----------------------------------------------------------------------------------

class QuadTaskCore:
    """N drones flying ``task``; no auto-reset (each front end applies its own semantics).

    ``step`` returns ``(obs, reward, terminated, truncated, info)`` as numpy arrays over the
    batch; ``info`` holds ``end_reason`` (:class:`~quad_mj.tasks.EndReason` values), ``distance``,
    ``success`` and one ``reward/<term>`` array per reward term. After a step, ``periods`` and
    ``outcomes`` hold the decision's per-period states and outcomes (for recorders).
    """

    def __init__(self, task: str | Task, num_envs: int = 1, *, airframe: Airframe | None = None,
                 seed: int | None = None, row_offset: int = 0, nthread: int | None = None,
                 motor_model: str = "rpm"):
        self.task = get_task(task)
        self.num_envs = int(num_envs)
        self.sim = BatchSimulator(airframe, self.num_envs, nthread=nthread, motor_model=motor_model)
        self.airframe = self.sim.airframe
        self.mixer = self.task.mixer(self.airframe)
        self.row_offset = int(row_offset)
        n = self.num_envs
        self.goal = np.zeros((n, 3))
        self.previous_action = np.zeros((n, 4))
        self.step_count = np.zeros(n, dtype=np.int64)
        self.steps_in_goal = np.zeros(n, dtype=np.int64)
        self.periods: Periods | None = None
        self.outcomes: PeriodOutcomes | None = None
        self.goal_scale = 1.0
        """Curriculum on goal distance: new goals are ``start + goal_scale (goal - start)``
        (1 = the task's own goals; the trainer's ``train.curriculum`` ramps it)."""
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
        self._rngs = row_generators(seed, range(self.row_offset, self.row_offset + self.num_envs))

    def reset(self, ids=None, seed: int | None = None) -> np.ndarray:
        """Reset rows ``ids`` (all by default) with fresh samples; returns the full (N, d) obs."""
        if seed is not None:
            self.seed(seed)
        if ids is None:
            idx = np.arange(self.num_envs)
        else:
            ids = np.asarray(ids)
            idx = np.flatnonzero(ids) if ids.dtype == bool else ids.astype(np.int64).reshape(-1)
        if idx.size:
            samples = [self.task.initial_state.sample(self._rngs[i]) for i in idx]
            starts = {k: np.stack([s[k] for s in samples]) for k in samples[0]}
            goals = np.stack([self.task.goal.sample(self._rngs[i], starts["position"][j])
                              for j, i in enumerate(idx)])
            if self.goal_scale != 1.0:
                goals = starts["position"] + self.goal_scale * (goals - starts["position"])
            self.goal[idx] = goals
            self.sim.reset(idx, **starts)
            self.previous_action[idx] = 0.0
            self.step_count[idx] = 0
            self.steps_in_goal[idx] = 0
        return self.observe()

    def observe(self) -> np.ndarray:
        """The (N, d) observation of the current state."""
        qpos, qvel = self.sim.qpos, self.sim.qvel
        quat = qpos[:, 3:7]
        rotor = self.sim.rotor_rpm if self.task.rotor_speed_observation else None
        return observation(qpos[:, 0:3] - self.goal, euler_zyx(quat), body_velocity(quat, qvel[:, 0:3]),
                           qvel[:, 3:6], self.previous_action, rotor, self.airframe.hover_rpm,
                           self.task.position_error_clip)

    def step(self, action, periods: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """One decision: Action2RPM, then the action held for ``task.action_repeat`` control
        periods (or ``periods``), flown in one call; see :func:`decision_outcome` for episodes
        that end inside it."""
        action = check_action(action, self.action_dim)
        if action.shape != (self.num_envs, self.action_dim):
            raise ValueError(f"action must have shape ({self.num_envs}, {self.action_dim}) for "
                             f"task {self.task.name!r} (channels {self.task.channels}), got {action.shape}")
        full = np.clip(expand_action(action, self.task.channels), -1.0, 1.0)
        self.sim.apply_rotor_command(self.mixer.rpm_from_full_action(full))
        k = self.task.action_repeat if periods is None else int(periods)
        self.periods = self.sim.advance(k)
        self.outcomes = period_outcomes(self.task, self.periods, self.goal, self.steps_in_goal, self.step_count)
        self.previous_action[:] = full
        self.step_count += k
        self.steps_in_goal[:] = self.outcomes.steps_in_goal[:, -1]
        return decision_outcome(self.task, self.outcomes, self.periods.rotor_rpm, self.previous_action,
                                self.airframe.hover_rpm)

    def state(self):
        return self.sim.state()
