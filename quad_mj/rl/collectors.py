"""Collection backends (``collector.backend``): in-process, multi-process, distributed, Ray.

docs/scaling.md says when each pays off. The trainer (updates, replay, evaluation) is always
the calling process; workers hold copies of the policy and get its weights pushed to them.
"""

from __future__ import annotations

import itertools
import logging
import socket

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from torchrl.collectors import AsyncCollector, Collector, MultiAsyncCollector, MultiSyncCollector
from torchrl.envs import EnvBase
from torchrl.weight_update import DistributedWeightSyncScheme, RayWeightSyncScheme, SharedMemWeightSyncScheme

from quad_mj.rl.config_keys import reads_config
from quad_mj.rl.train_env import TrainEnvFactory

BACKENDS = ("inprocess", "async", "multisync", "multiasync", "distributed", "ray")
_EXTRA_HINT = "pip install 'quad_mj[distributed]'  (or: pip install -e '.[distributed]')"


class MissingDependency(ImportError, ValueError):
    """A backend's optional dependency is not installed (a ValueError too: the CLI prints it)."""


class WorkerCollector:
    """A collector whose workers hold copies of the policy: before every ``sync_every``-th
    batch it pushes the trainer's current weights to them (``update_policy_weights_``), and it
    hands batches over in the in-process layout (``[drones, time]``)."""

    def __init__(self, collector, backend: str, torch_threads: int | None = None, sync_every: int = 1):
        self.collector, self.backend = collector, backend
        self.torch_threads, self.sync_every = torch_threads, max(1, int(sync_every))

    def __iter__(self):
        iterator = iter(self.collector)
        for i in itertools.count():
            if i % self.sync_every == 0:
                self.collector.update_policy_weights_()
            try:
                data = next(iterator)
            except StopIteration:
                return
            if data.batch_dims > 2:        # [workers, drones, time] -> [workers * drones, time]
                data = torch.cat([d.contiguous() for d in data.unbind(0)], 0)
            yield data

    def shutdown(self) -> None:
        self.collector.shutdown()
        if self.torch_threads:     # the multiprocess collectors reset this process's torch threads
            torch.set_num_threads(self.torch_threads)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("localhost", 0))
        return int(s.getsockname()[1])


@reads_config
def make_collector(cfg: DictConfig, env_fn_or_env, policy, frames_per_batch: int, init_random: int):
    """The TorchRL collector that ``collector.backend`` names (docs/scaling.md).

    ``inprocess``: one batched env in this process (``Collector``); deterministic. ``async``: the
    whole batched env in one worker process that collects the next batch while this process
    learns from the last (``AsyncCollector``: both cores busy on a 2-core machine; the batch is
    collected with weights one update phase old, and when the worker picks them up depends on
    timing, so runs are not bit-reproducible). ``multisync`` / ``multiasync``:
    ``collector.workers`` processes, each stepping its own batched env of
    ``env.num_envs // workers`` drones (``MultiSyncCollector`` / ``MultiAsyncCollector``).
    ``distributed``: ``DistributedCollector`` over torch.distributed (gloo), its workers
    launched as local processes (``collector.launcher: mp``) or Slurm jobs (``submitit``).
    ``ray``: ``RayCollector``. ``env_fn_or_env`` is an env (``inprocess`` only), a
    :class:`TrainEnvFactory` (split across the workers) or a callable building one worker's env.
    """
    c = cfg.collector
    backend = str(c.backend or "inprocess").lower()
    if backend not in BACKENDS:
        raise ValueError(f"config: collector.backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "inprocess":
        env = env_fn_or_env if isinstance(env_fn_or_env, EnvBase) else env_fn_or_env()
        return Collector(env, policy, frames_per_batch=frames_per_batch, total_frames=-1,
                         init_random_frames=init_random or None)

    workers, sync_every = (1 if backend == "async" else int(c.workers)), int(c.weight_sync_every)
    if workers < 1:
        raise ValueError(f"config: collector.workers = {workers} is out of range")
    if sync_every < 1:
        raise ValueError(f"config: collector.weight_sync_every = {sync_every} is out of range")
    if isinstance(env_fn_or_env, EnvBase):
        raise ValueError(f"collector.backend={backend} builds one env per worker: pass an env factory "
                         "(quad_mj.rl.train_env.TrainEnvFactory), not an env")
    if isinstance(env_fn_or_env, TrainEnvFactory):
        env_fns = env_fn_or_env.split(workers)
    else:
        env_fns = [env_fn_or_env] * workers
    if frames_per_batch % workers:
        raise ValueError(f"config: collector.frames_per_batch ({frames_per_batch}) must be a multiple of "
                         f"collector.workers ({workers})")
    per_worker = frames_per_batch // workers
    endless = 2 ** 62   # the distributed collectors stop at total_frames; -1 would yield nothing

    # Building a collector may run the policy here (DistributedCollector collects a dummy batch
    # to size its buffers): keep the trainer's random streams where they were.
    torch_state, np_state = torch.get_rng_state(), np.random.get_state()
    threads = torch.get_num_threads()
    try:
        if backend == "async":
            collector = AsyncCollector(env_fns[0], policy, frames_per_batch=frames_per_batch, total_frames=-1,
                                       init_random_frames=init_random or None, num_threads=threads,
                                       weight_sync_schemes={"policy": SharedMemWeightSyncScheme()})
        elif backend in ("multisync", "multiasync"):
            if backend == "multisync":
                # frames_per_batch is the total over the workers; cat along drones: [W * n, T]
                collector = MultiSyncCollector(env_fns, policy, frames_per_batch=frames_per_batch,
                                               total_frames=-1, init_random_frames=init_random or None,
                                               cat_results=0, num_threads=threads,
                                               weight_sync_schemes={"policy": SharedMemWeightSyncScheme()})
            else:
                # each batch comes from one worker: frames_per_batch // workers frames of it
                collector = MultiAsyncCollector(env_fns, policy, frames_per_batch=per_worker,
                                                total_frames=-1, init_random_frames=init_random or None,
                                                num_threads=threads,
                                                weight_sync_schemes={"policy": SharedMemWeightSyncScheme()})
        elif backend == "distributed":
            import torch.distributed as dist
            if not dist.is_available():
                raise MissingDependency("collector.backend=distributed: this torch build has no torch.distributed")
            launcher = str(c.launcher)
            if launcher not in ("mp", "submitit"):
                raise ValueError(f"config: collector.launcher must be 'mp' or 'submitit', got {launcher!r}")
            slurm_kwargs = None
            if launcher == "submitit":
                try:
                    import submitit  # noqa: F401
                except ImportError as err:
                    raise MissingDependency("collector.backend=distributed with collector.launcher=submitit "
                                      f"needs submitit: {_EXTRA_HINT}") from err
                slurm_kwargs = OmegaConf.to_container(c.slurm or {}, resolve=True)
            from torchrl.collectors.distributed import DistributedCollector
            port = c.tcp_port or (_free_port() if launcher == "mp" else 10003)
            collector = DistributedCollector(env_fns, policy, frames_per_batch=frames_per_batch,
                                             total_frames=endless, init_random_frames=init_random or 0,
                                             collector_class=Collector, launcher=launcher, backend="gloo",
                                             tcp_port=int(port), sync=True, slurm_kwargs=slurm_kwargs,
                                             weight_sync_schemes={"policy": DistributedWeightSyncScheme(
                                                 backend="gloo", sync=True)})
        else:  # ray
            try:
                import ray  # noqa: F401
            except ImportError as err:
                raise MissingDependency(f"collector.backend=ray needs ray: {_EXTRA_HINT}") from err
            from torchrl.collectors.distributed import RayCollector
            address = c.ray_address
            collector = RayCollector(env_fns, policy, frames_per_batch=frames_per_batch,
                                     total_frames=endless, init_random_frames=init_random or 0,
                                     collector_class=Collector, sync=True,
                                     # the workers' stdout (their collector's repr) stays out of the
                                     # terminal; their errors still reach the trainer as exceptions
                                     ray_init_config={"log_to_driver": False, "logging_level": logging.WARNING,
                                                      **({"address": address} if address else {})},
                                     remote_configs={"num_cpus": 1, "num_gpus": 0},
                                     weight_sync_schemes={"policy": RayWeightSyncScheme()})
    finally:
        torch.set_rng_state(torch_state)
        np.random.set_state(np_state)
        torch.set_num_threads(threads)
    return WorkerCollector(collector, backend, threads, sync_every)
