"""The batched task core: N drones of one task, every per-step operation vectorized.

The gymnasium envs (single and vector) and the TorchRL env are thin adapters over
:class:`QuadTaskCore`; the dm_control task calls the same task functions
(:func:`quad_mj.tasks.observation`, :func:`~quad_mj.tasks.task_reward`,
:func:`~quad_mj.tasks.episode_end`) and the same stepping pipeline.

Randomness: drone (row) k draws its initial states and goals from its own generator, seeded
from ``SeedSequence(seed, spawn_key=(row_offset + k,))``, so row k of a batch of any size and a
single env built with ``row_offset=k`` see the same episodes for the same seed and actions.
"""

from __future__ import annotations

import numpy as np

from quad_mj.airframe import Airframe
from quad_mj.mixer import check_action, expand_action
from quad_mj.physics import BatchSimulator, body_velocity, euler_zyx, rpm_from_thrust
from quad_mj.reward import position_distance
from quad_mj.tasks import EndReason, Task, episode_end, get_task, observation, task_reward


def row_generators(seed: int | None, rows: range) -> list[np.random.Generator]:
    root = np.random.SeedSequence(seed)
    return [np.random.Generator(np.random.PCG64(
        np.random.SeedSequence(root.entropy, spawn_key=(k,)))) for k in rows]


class QuadTaskCore:
    """N drones flying ``task``; no auto-reset (each front end applies its own semantics).

    ``step`` returns ``(obs, reward, terminated, truncated, info)`` as numpy arrays over the
    batch; ``info`` holds ``end_reason`` (:class:`~quad_mj.tasks.EndReason` values), ``distance``,
    ``success`` and one ``reward/<term>`` array per reward term.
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
        self.rpm_command = np.full((n, 4), self.airframe.hover_rpm)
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
            self.rpm_command[idx] = self.airframe.hover_rpm
        return self.observe()

    def _kinematics(self):
        qpos, qvel = self.sim.qpos, self.sim.qvel
        quat = qpos[:, 3:7]
        return (qpos[:, 0:3] - self.goal, euler_zyx(quat), body_velocity(quat, qvel[:, 0:3]),
                qvel[:, 3:6])

    def observe(self) -> np.ndarray:
        return self._observation(*self._kinematics())

    def _observation(self, err, euler, vel_b, rates) -> np.ndarray:
        rotor = rpm_from_thrust(self.sim.act, self.airframe.ct) if self.task.rotor_speed_observation else None
        return observation(err, euler, vel_b, rates, self.previous_action, rotor, self.airframe.hover_rpm,
                           self.task.position_error_clip)

    def step(self, action) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """One decision: the action held for ``task.action_repeat`` control periods.

        With a repeat k > 1 the reward (and each ``reward/<term>``) is the sum over the control
        periods flown; a drone whose episode ends at period j < k returns its observation,
        flags and info of period j (the later periods of that drone are flown but discarded:
        the front end resets it).
        """
        action = check_action(action, self.action_dim)
        if action.shape != (self.num_envs, self.action_dim):
            raise ValueError(f"action must have shape ({self.num_envs}, {self.action_dim}) for "
                             f"task {self.task.name!r} (channels {self.task.channels}), got {action.shape}")
        full = np.clip(expand_action(action, self.task.channels), -1.0, 1.0)
        repeat = self.task.action_repeat
        result = self._control_period(full, observe=repeat == 1)
        for period in range(2, repeat + 1):
            ended = result[2] | result[3]
            if ended.all():
                break
            result = _keep_ended(result, self._control_period(full, observe=period == repeat), ended)
        return result

    def _control_period(self, full: np.ndarray, observe: bool = True):
        """One control period; the observation is built only when ``observe`` or when some
        drone's episode ends here (otherwise ``obs`` is None: the decision is not over)."""
        self.rpm_command[:] = self.mixer.rpm_from_full_action(full)
        self.sim.apply_rotor_command(self.rpm_command)
        self.sim.advance()
        self.previous_action[:] = full
        self.step_count += 1

        err, euler, vel_b, rates = self._kinematics()
        finite = ~self.sim.diverged()
        if not finite.all():  # keep the others' arithmetic clean; the row's episode ends
            err, euler, vel_b, rates = (np.where(finite[:, None], a, 0.0) for a in (err, euler, vel_b, rates))
        distance = position_distance(err)
        inside = distance <= self.task.goal_radius
        self.steps_in_goal = np.where(inside, self.steps_in_goal + 1, 0)
        terminated, truncated, reason = episode_end(self.task, distance, euler, rates, finite,
                                                    self.steps_in_goal, self.step_count)
        reward, terms = task_reward(self.task, err, euler, vel_b, rates, reason)
        obs = self._observation(err, euler, vel_b, rates) if observe or (terminated | truncated).any() else None
        info = {"end_reason": reason, "distance": distance,
                "success": reason == EndReason.SUCCESS,
                **{f"reward/{k}": v for k, v in terms.items()}}
        return obs, reward, terminated, truncated, info

    def state(self):
        return self.sim.state()


def _keep_ended(previous: tuple, latest: tuple, ended: np.ndarray) -> tuple:
    """Merge two control periods of one decision: drones that ``ended`` before ``latest`` keep
    their observation, flags and info; rewards (and ``reward/<term>``) add up for the others."""
    live = ~ended
    obs_prev, reward_prev, term_prev, trunc_prev, info_prev = previous
    obs, reward, terminated, truncated, info = latest
    if obs is None:                 # nobody ended in `latest`: only the ended rows' obs matter
        obs = obs_prev
    elif obs_prev is not None:
        obs = np.where(live[:, None], obs, obs_prev)
    merged_info = {key: info_prev[key] + np.where(live, value, 0.0) if key.startswith("reward/")
                   else np.where(live, value, info_prev[key]) for key, value in info.items()}
    return (obs, reward_prev + np.where(live, reward, 0.0), np.where(live, terminated, term_prev),
            np.where(live, truncated, trunc_prev), merged_info)
