"""The batched training env of a config, and a picklable factory of it for collector workers."""

from __future__ import annotations

import logging
import os

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from torchrl import torchrl_logger
from torchrl.envs import Compose, InitTracker, RewardSum, TransformedEnv

from quad_mj.envs.core import ConditionsCurriculum, GoalCurriculum, StartsCurriculum
from quad_mj.envs.torchrl_env import QuadTorchEnv
from quad_mj.rl.config import airframe_of
from quad_mj.rl.config_keys import reads_config
from quad_mj.rl.curriculum import conditions_curriculum_of, curriculum_of, starts_curriculum_of


@reads_config
def make_train_env(cfg: DictConfig, task, num_envs: int | None = None, row_offset: int = 0,
                   nthread: int | None = None, curriculum: GoalCurriculum | None = None,
                   conditions_curriculum: ConditionsCurriculum | None = None,
                   starts_curriculum: StartsCurriculum | None = None):
    """The batched training env: ``num_envs`` drones (default ``env.num_envs``) of ``task``.

    ``row_offset`` numbers the drones from there, so that a worker holding drones k..k+n-1 of
    a split batch sees the same episodes as those rows of the whole batch (same seed).
    ``nthread``: MuJoCo batch threads (default: 1 below 256 drones, else one per CPU).
    ``curriculum``, ``conditions_curriculum``, ``starts_curriculum``: the goal-distance,
    sim-to-real-conditions and starts curricula the env applies at its resets.
    """
    env = QuadTorchEnv(task, cfg.env.num_envs if num_envs is None else int(num_envs), seed=cfg.seed,
                       airframe=airframe_of(cfg), motor_model=cfg.env.motor_model, nthread=nthread,
                       privileged_state=bool(cfg.network.asymmetric_critic),
                       privileged_memory=bool(cfg.network.critic_memory))
    if row_offset:
        env.core.row_offset = int(row_offset)
        env.core.seed(cfg.seed)
    env.core.curriculum = curriculum
    env.core.conditions_curriculum = conditions_curriculum
    env.core.starts_curriculum = starts_curriculum
    return TransformedEnv(env, Compose(InitTracker(), RewardSum()))


class TrainEnvFactory:
    """A picklable ``make_train_env`` for collector workers (spawned processes, Slurm jobs, Ray).

    Called in a process other than the one that made it (a worker), it also seeds that
    process's torch/numpy streams (the policy's exploration noise) from ``(seed, worker)`` and
    keeps torch and MuJoCo to one thread each: the worker is the unit of parallelism.
    """

    def __init__(self, cfg: DictConfig, task, num_envs: int | None = None, row_offset: int = 0,
                 worker: int = 0, progress: dict | None = None):
        self.cfg = OmegaConf.to_container(cfg, resolve=True)
        self.task, self.worker = task, int(worker)
        self.num_envs = int(cfg.env.num_envs if num_envs is None else num_envs)
        self.row_offset = int(row_offset)
        self.progress = dict(progress or {})
        self.parent_pid = os.getpid()

    def split(self, workers: int) -> list["TrainEnvFactory"]:
        """One factory per worker, each with ``num_envs // workers`` consecutive drones."""
        if self.num_envs % workers:
            raise ValueError(f"config: env.num_envs ({self.num_envs}) must be a multiple of "
                             f"collector.workers ({workers})")
        n = self.num_envs // workers
        cfg = OmegaConf.create(self.cfg)
        return [TrainEnvFactory(cfg, self.task, n, self.row_offset + i * n, worker=i, progress=self.progress)
                for i in range(workers)]

    def __call__(self):
        cfg = OmegaConf.create(self.cfg)
        nthread = None
        if os.getpid() != self.parent_pid:
            torchrl_logger.setLevel(logging.WARNING)      # workers keep quiet as the trainer does
            torch.set_num_threads(1)
            seed = int(np.random.SeedSequence([int(cfg.seed), self.worker]).generate_state(1)[0])
            torch.manual_seed(seed)
            np.random.seed(seed)
            nthread = 1
        share = int(cfg.env.num_envs) // self.num_envs       # envs that split the training batch
        return make_train_env(cfg, self.task, self.num_envs, self.row_offset, nthread,
                              curriculum_of(cfg, share, self.progress),
                              conditions_curriculum_of(cfg, share, self.progress),
                              starts_curriculum_of(cfg, share, self.progress))
