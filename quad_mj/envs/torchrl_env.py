"""A native batched TorchRL environment over :class:`quad_mj.envs.core.QuadTaskCore`.

Batch size ``[num_envs]``; partial resets through the ``"_reset"`` mask (TorchRL's collectors
send it for the sub-envs that are done). Keys: ``observation`` (float32), ``action``,
``reward``, ``done``/``terminated``/``truncated`` and ``success`` (bool, ``[N, 1]``), and the
per-drone ``end_reason`` (int64, see :class:`quad_mj.tasks.EndReason`); with
``privileged_state=True`` also ``state`` (float32, what an asymmetric critic sees:
:meth:`~quad_mj.envs.core.QuadTaskCore.privileged_state`, with ``privileged_memory=True`` the
actor's memory as well).
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from quad_mj.envs.core import QuadTaskCore, privileged_dim
from quad_mj.tasks.task import Task, get_task


class QuadTorchEnv(EnvBase):
    """``num_envs`` drones of ``task`` as one TorchRL env (CPU; the physics is MuJoCo's)."""

    def __init__(self, task: str | Task = "hover", num_envs: int = 1, *, airframe=None,
                 seed: int | None = None, nthread: int | None = None, motor_model: str = "rpm",
                 device="cpu", privileged_state: bool = False,
                 privileged_memory: bool = False, **task_changes):
        task = get_task(task)
        if task_changes:
            task = task.with_options(**task_changes)
        super().__init__(device=device, batch_size=torch.Size([int(num_envs)]))
        self.task = task
        self.core = QuadTaskCore(task, num_envs, airframe=airframe, seed=seed, nthread=nthread,
                                 motor_model=motor_model)
        B = self.batch_size
        self.privileged_state = bool(privileged_state)
        self.privileged_memory = bool(privileged_memory)
        if self.privileged_memory and not self.privileged_state:
            raise ValueError("QuadTorchEnv: privileged_memory adds the actor's memory to the privileged state; "
                             "it needs privileged_state=True")
        extra = {"state": Unbounded((*B, privileged_dim(task, self.privileged_memory)), dtype=torch.float32,
                                    device=device)} \
            if self.privileged_state else {}
        self.observation_spec = Composite(
            observation=Unbounded((*B, task.observation_dim), dtype=torch.float32, device=device),
            end_reason=Unbounded((*B, 1), dtype=torch.int64, device=device),
            success=Categorical(2, (*B, 1), dtype=torch.bool, device=device),
            shape=B, device=device, **extra)
        self.action_spec = Bounded(-1.0, 1.0, (*B, task.action_dim), dtype=torch.float32, device=device)
        self.reward_spec = Unbounded((*B, 1), dtype=torch.float32, device=device)
        self.done_spec = Composite(
            done=Categorical(2, (*B, 1), dtype=torch.bool, device=device),
            terminated=Categorical(2, (*B, 1), dtype=torch.bool, device=device),
            truncated=Categorical(2, (*B, 1), dtype=torch.bool, device=device),
            shape=B, device=device)

    def _to(self, array, dtype) -> torch.Tensor:
        return torch.as_tensor(np.ascontiguousarray(array), dtype=dtype, device=self.device)

    def _reset(self, tensordict: TensorDict | None = None, **kwargs) -> TensorDict:
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(self.batch_size).cpu().numpy()
        obs = self.core.reset(mask)
        false = torch.zeros((*self.batch_size, 1), dtype=torch.bool, device=self.device)
        out = TensorDict({
            "observation": self._to(obs, torch.float32),
            "end_reason": torch.zeros((*self.batch_size, 1), dtype=torch.int64, device=self.device),
            "done": false, "terminated": false.clone(), "truncated": false.clone(),
            "success": false.clone(),
        }, batch_size=self.batch_size, device=self.device)
        if self.privileged_state:
            out["state"] = self._to(self.core.privileged_state(self.privileged_memory), torch.float32)
        return out

    def _step(self, tensordict: TensorDict) -> TensorDict:
        action = tensordict.get("action").detach().cpu().numpy().astype(np.float64)
        obs, reward, terminated, truncated, info = self.core.step(action)
        col = (*self.batch_size, 1)
        out = TensorDict({
            "observation": self._to(obs, torch.float32),
            "reward": self._to(reward.reshape(col), torch.float32),
            "terminated": self._to(terminated.reshape(col), torch.bool),
            "truncated": self._to(truncated.reshape(col), torch.bool),
            "done": self._to((terminated | truncated).reshape(col), torch.bool),
            "success": self._to(info["success"].reshape(col), torch.bool),
            "end_reason": self._to(info["end_reason"].reshape(col), torch.int64),
        }, batch_size=self.batch_size, device=self.device)
        if self.privileged_state:
            out["state"] = self._to(self.core.privileged_state(self.privileged_memory), torch.float32)
        return out

    def _set_seed(self, seed: int | None) -> None:
        self.core.seed(seed)


def make_torchrl_env(task: str | Task = "hover", num_envs: int = 1, **kwargs) -> QuadTorchEnv:
    """The batched TorchRL env of ``task`` (name or Task) with ``num_envs`` drones."""
    return QuadTorchEnv(task, num_envs, **kwargs)
