"""gymnasium front ends: a single-drone ``gym.Env`` and a batched ``VectorEnv``.

Both are adapters over :class:`quad_mj.envs.core.QuadTaskCore`. Registered on ``import
quad_mj`` as ``quad_mj/Hover-v0``, ``quad_mj/Pitch-v0`` and ``quad_mj/Goal3D-v0``.

Episode ends: ``terminated`` for out-of-bounds or a diverged state; ``truncated`` for the time
limit and for a success (dwelling in the goal ball), with ``info["end_reason"]`` saying which
(:class:`quad_mj.tasks.EndReason`).

Vector autoreset: ``autoreset_mode=AutoresetMode.NEXT_STEP`` (gymnasium's default): the step
after a sub-env ends resets it, ignoring its action and returning its first observation with
reward 0. ``AutoresetMode.SAME_STEP``: a sub-env that ends is reset in the same step; the
returned observation is the new episode's first, and the last one is in
``info["final_obs"]`` (with ``info["final_info"]``).
"""

from __future__ import annotations

import os

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from quad_mj.envs.core import QuadTaskCore
from quad_mj.sim.model import GOAL_BODY, build_model
from quad_mj.envs.periods import PERIOD_TERMS
from quad_mj.tasks.task import EndReason, Task, get_task

GYM_IDS = {"hover": "quad_mj/Hover-v0", "pitch": "quad_mj/Pitch-v0", "goal3d": "quad_mj/Goal3D-v0"}


def _spaces(task: Task) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    obs = gym.spaces.Box(-np.inf, np.inf, (task.observation_dim,), np.float32)
    act = gym.spaces.Box(-1.0, 1.0, (task.action_dim,), np.float32)
    return obs, act


class QuadEnv(gym.Env):
    """One drone flying ``task`` (a name or a :class:`~quad_mj.tasks.Task`)."""

    # Offscreen rendering needs a GL backend; without one the env offers no render mode.
    metadata = {"render_modes": ["rgb_array"] if os.environ.get("MUJOCO_GL") in ("egl", "osmesa") else [],
                "render_fps": 50}

    def __init__(self, task: str | Task = "hover", *, airframe=None, render_mode: str | None = None,
                 row_offset: int = 0, motor_model: str = "rpm", **task_changes):
        self.task = get_task(task)
        if task_changes:
            self.task = self.task.with_options(**task_changes)
        self.core = QuadTaskCore(self.task, 1, airframe=airframe, row_offset=row_offset,
                                 motor_model=motor_model)
        self.observation_space, self.action_space = _spaces(self.task)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} is not available: 'rgb_array' needs "
                             "MUJOCO_GL=egl or MUJOCO_GL=osmesa set before quad_mj is imported")
        self.render_mode = render_mode
        self._renderer = None
        self._info_keys = ("end_reason", "distance", "success", *(f"reward/{t}" for t in PERIOD_TERMS))

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.core.seed(seed)
        obs = self.core.reset()
        return obs[0], {"goal": self.core.goal[0].copy()}

    def step(self, action):
        shape = np.shape(action)
        if shape != (self.task.action_dim,):
            raise ValueError(f"action must have shape ({self.task.action_dim},) for task "
                             f"{self.task.name!r}, got {shape}")
        outcome = self.core.decide(np.asarray(action).reshape(1, -1))
        reason = int(outcome.reason[0])
        info = dict(zip(self._info_keys, [reason, float(outcome.distance[0]), reason == EndReason.SUCCESS,
                                          *outcome.terms[0].tolist()]))
        return (self.core.end_observation()[0], float(outcome.reward[0]), bool(outcome.terminated[0]),
                bool(outcome.truncated[0]), info)

    def render(self):
        """A 480 x 640 frame from the chase camera, in the shared scene (sky, floor, goal marker):
        the drone's state copied into a model built with :func:`quad_mj.sim.model.add_scene`."""
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._scene_model = build_model(self.core.airframe, scene=True, motor_model=self.core.sim.motor_model)
            self._scene_data = mujoco.MjData(self._scene_model)
            self._renderer = mujoco.Renderer(self._scene_model, 480, 640)
        m, d, sim = self._scene_model, self._scene_data, self.core.sim
        d.qpos[:], d.qvel[:], d.act[:] = sim.qpos[0], sim.qvel[0], sim.act[0]
        d.mocap_pos[m.body_mocapid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, GOAL_BODY)]] = self.core.goal[0]
        mujoco.mj_forward(m, d)
        self._renderer.update_scene(d, camera="chase")
        return self._renderer.render()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class QuadVectorEnv(VectorEnv):
    """``num_envs`` drones stepped together in C (mujoco.batch); see the module doc for autoreset."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, task: str | Task = "hover", num_envs: int = 1, *, airframe=None,
                 max_episode_steps: int | None = None, autoreset_mode=AutoresetMode.NEXT_STEP,
                 nthread: int | None = None, motor_model: str = "rpm", **task_changes):
        task = get_task(task)
        if max_episode_steps is not None and max_episode_steps != task.max_steps:
            task_changes.setdefault("horizon", max_episode_steps * task.control_period)
        if task_changes:
            task = task.with_options(**task_changes)
        self.task = task
        self.core = QuadTaskCore(task, num_envs, airframe=airframe, nthread=nthread,
                                 motor_model=motor_model)
        self.num_envs = int(num_envs)
        self.single_observation_space, self.single_action_space = _spaces(task)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        self._needs_reset = np.zeros(self.num_envs, dtype=bool)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.core.seed(seed)
        mask = None if options is None else options.get("reset_mask")
        obs = self.core.reset(mask)
        self._needs_reset[:] = False if mask is None else self._needs_reset & ~np.asarray(mask)
        return obs, {"goal": self.core.goal.copy()}

    def step(self, actions):
        obs, reward, terminated, truncated, info = self.core.step(np.asarray(actions, dtype=np.float64))
        done = terminated | truncated
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            pending = self._needs_reset
            if pending.any():
                obs = self.core.reset(pending)
                reward = np.where(pending, 0.0, reward)
                terminated = terminated & ~pending
                truncated = truncated & ~pending
                done = terminated | truncated
            self._needs_reset = done.copy()
        elif self.autoreset_mode == AutoresetMode.SAME_STEP and done.any():
            info = {**info, "final_obs": np.where(done[:, None], obs, np.nan).astype(np.float32),
                    "final_info": {k: v.copy() for k, v in info.items()}, "_final_obs": done.copy()}
            obs = self.core.reset(done)
        elif self.autoreset_mode == AutoresetMode.DISABLED:
            pass
        return obs, reward, terminated, truncated, info


def make_env(task="hover", **kwargs) -> QuadEnv:
    return QuadEnv(task, **kwargs)


def make_vector_env(task="hover", num_envs=1, **kwargs) -> QuadVectorEnv:
    return QuadVectorEnv(task, num_envs, **kwargs)


def register_envs() -> None:
    for name, env_id in GYM_IDS.items():
        if env_id in gym.registry:
            continue
        gym.register(id=env_id, entry_point="quad_mj.envs.gym_env:QuadEnv",
                     vector_entry_point="quad_mj.envs.gym_env:QuadVectorEnv",
                     max_episode_steps=get_task(name).max_steps, kwargs={"task": name})
