"""``quad-mj train``: DDPG, TD3, SAC and PPO on the batched env, with TorchRL.

    quad-mj train algo=td3 task=hover profile=fast seed=0 out=runs/td3_hover

Reads like TorchRL's sota-implementations: a Hydra config (``experiments/``), factories
(:mod:`quad_mj.rl.agents`), one loop. Collection: TorchRL's ``Collector`` on the native batched
env; replay: TorchRL's ``ReplayBuffer``; losses: TorchRL's objectives. Evaluation follows the
paper: every ``eval.every_episodes`` training episodes, ``eval.rollouts`` noise-free rollouts
through :func:`quad_mj.evaluation.fly` (the same path as ``quad-mj eval``).
"""

from __future__ import annotations

import csv
import itertools
import math
import os
import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from quad_mj.rl import checkpoint as ckpt
from quad_mj.rl.agents import Agent, make_agent
from quad_mj.tasks import get_task

EXPERIMENTS = Path(__file__).resolve().parents[2] / "experiments"
TRAIN_FIELDS = ["episodes", "env_steps", "wall_time", "train_return"]
EVAL_FIELDS = ["episodes", "env_steps", "wall_time", "eval_return_mean", "eval_return_std",
               "eval_final_error_mean", "eval_final_error_max", "eval_success_rate", "eval_crash_rate",
               "solved"]


# ---- config ----------------------------------------------------------------------------------

def load_config(overrides: list[str], config_dir: str | Path | None = None) -> DictConfig:
    """Compose ``experiments/config.yaml`` with Hydra overrides (``key=value`` strings)."""
    from hydra import compose, initialize_config_dir

    config_dir = Path(config_dir or os.environ.get("QUAD_MJ_EXPERIMENTS", EXPERIMENTS))
    if not (config_dir / "config.yaml").is_file():
        raise FileNotFoundError(f"no experiments/config.yaml at {config_dir}; run from a source "
                                "checkout (pip install -e .) or set QUAD_MJ_EXPERIMENTS")
    with initialize_config_dir(config_dir=str(config_dir.resolve()), version_base="1.3"):
        cfg = compose(config_name="config", overrides=list(overrides))
    validate(cfg)
    return cfg


def validate(cfg: DictConfig) -> None:
    get_task(cfg.task)
    checks = [("env.num_envs", cfg.env.num_envs >= 1), ("optim.lr", cfg.optim.lr > 0),
              ("optim.batch_size", cfg.optim.batch_size >= 1), ("optim.utd_ratio", cfg.optim.utd_ratio > 0),
              ("optim.gamma", 0 < cfg.optim.gamma <= 1), ("optim.polyak", 0 < cfg.optim.polyak <= 1),
              ("collector.frames_per_batch", cfg.collector.frames_per_batch >= cfg.env.num_envs),
              ("eval.every_episodes", cfg.eval.every_episodes >= 1), ("eval.rollouts", cfg.eval.rollouts >= 1),
              ("replay.size", cfg.replay.size >= cfg.optim.batch_size)]
    for name, ok in checks:
        if not ok:
            raise ValueError(f"config: {name} = {OmegaConf.select(cfg, name)!r} is out of range")
    if cfg.collector.frames_per_batch % cfg.env.num_envs:
        raise ValueError(f"config: collector.frames_per_batch ({cfg.collector.frames_per_batch}) must be a "
                         f"multiple of env.num_envs ({cfg.env.num_envs})")


def episode_budget(cfg: DictConfig) -> int:
    budget = cfg.train.episodes
    if isinstance(budget, (int, float)):
        return int(budget)
    if cfg.task not in budget:
        raise ValueError(f"config: train.episodes has no entry for task {cfg.task!r}")
    return int(budget[cfg.task])


def run_dir_of(cfg: DictConfig) -> Path:
    if cfg.out:
        return Path(cfg.out)
    profile = "custom"
    try:
        from hydra.core.hydra_config import HydraConfig
        profile = HydraConfig.get().runtime.choices.get("profile", profile)
    except Exception:
        pass
    return Path("runs") / f"{cfg.algo.name}_{cfg.task}_{profile}_s{cfg.seed}"


# ---- env -------------------------------------------------------------------------------------

def make_train_env(cfg: DictConfig, task, num_envs: int | None = None, row_offset: int = 0,
                   nthread: int | None = None):
    """The batched training env: ``num_envs`` drones (default ``env.num_envs``) of ``task``.

    ``row_offset`` numbers the drones from there, so that a worker holding drones k..k+n-1 of
    a split batch sees the same episodes as those rows of the whole batch (same seed).
    ``nthread``: MuJoCo batch threads (default: 1 below 256 drones, else one per CPU).
    """
    from torchrl.envs import Compose, InitTracker, RewardSum, TransformedEnv

    from quad_mj.envs.torchrl_env import QuadTorchEnv
    env = QuadTorchEnv(task, cfg.env.num_envs if num_envs is None else int(num_envs), seed=cfg.seed,
                       motor_model=cfg.env.motor_model, nthread=nthread)
    if row_offset:
        env.core.row_offset = int(row_offset)
        env.core.seed(cfg.seed)
    return TransformedEnv(env, Compose(InitTracker(), RewardSum()))


class TrainEnvFactory:
    """A picklable ``make_train_env`` for collector workers (spawned processes, Slurm jobs, Ray).

    Called in a process other than the one that made it (a worker), it also seeds that
    process's torch/numpy streams (the policy's exploration noise) from ``(seed, worker)`` and
    keeps torch and MuJoCo to one thread each: the worker is the unit of parallelism.
    """

    def __init__(self, cfg: DictConfig, task, num_envs: int | None = None, row_offset: int = 0,
                 worker: int = 0):
        self.cfg = OmegaConf.to_container(cfg, resolve=True)
        self.task, self.worker = task, int(worker)
        self.num_envs = int(cfg.env.num_envs if num_envs is None else num_envs)
        self.row_offset = int(row_offset)
        self.parent_pid = os.getpid()

    def split(self, workers: int) -> list["TrainEnvFactory"]:
        """One factory per worker, each with ``num_envs // workers`` consecutive drones."""
        if self.num_envs % workers:
            raise ValueError(f"config: env.num_envs ({self.num_envs}) must be a multiple of "
                             f"collector.workers ({workers})")
        n = self.num_envs // workers
        cfg = OmegaConf.create(self.cfg)
        return [TrainEnvFactory(cfg, self.task, n, self.row_offset + i * n, worker=i) for i in range(workers)]

    def __call__(self):
        cfg = OmegaConf.create(self.cfg)
        nthread = None
        if os.getpid() != self.parent_pid:
            torch.set_num_threads(1)
            seed = int(np.random.SeedSequence([int(cfg.seed), self.worker]).generate_state(1)[0])
            torch.manual_seed(seed)
            np.random.seed(seed)
            nthread = 1
        return make_train_env(cfg, self.task, self.num_envs, self.row_offset, nthread)


class GoalCurriculum:
    """Curriculum on goal distance (``train.curriculum``): training goals are pulled towards
    their starts, ``goal = start + s (goal - start)``, with ``s`` ramped linearly from
    ``goal_scale_from`` to 1 over ``episodes`` training episodes or over ``env_steps`` env steps
    (decisions; give one of the two). Evaluations always use the task's own goals. Needs the
    in-process collector (it sets the env's
    :attr:`~quad_mj.envs.core.QuadTaskCore.goal_scale` between batches).

    A ramp in env steps is the robust choice where episodes can be short: early crashes end
    thousands of episodes in the first minute, and a ramp in episodes would then be over before
    anything is learnt."""

    UNITS = ("episodes", "env_steps")

    def __init__(self, core, scale_from: float, length: int, unit: str = "episodes"):
        if unit not in self.UNITS:
            raise ValueError(f"GoalCurriculum unit must be one of {self.UNITS}, got {unit!r}")
        self.core, self.scale_from, self.length, self.unit = core, float(scale_from), int(length), unit

    @classmethod
    def check(cls, cfg: DictConfig) -> None:
        """Raise for a bad ``train.curriculum`` before any worker is started."""
        spec = cfg.train.get("curriculum")
        if not spec:
            return
        scale_from = spec.get("goal_scale_from")
        given = [u for u in cls.UNITS if spec.get(u) is not None]
        if scale_from is None or len(given) != 1 or not (0 <= float(scale_from) <= 1) \
                or int(spec.get(given[0])) < 1 or set(spec) - {"goal_scale_from", *cls.UNITS}:
            raise ValueError("config: train.curriculum needs goal_scale_from in [0, 1] and exactly one "
                             "of episodes >= 1 or env_steps >= 1, e.g. "
                             "'{goal_scale_from: 0.1, env_steps: 500000}'; got "
                             f"{OmegaConf.to_container(spec)}")
        if str(cfg.collector.get("backend", "inprocess")) != "inprocess":
            raise ValueError("config: train.curriculum needs collector.backend=inprocess "
                             "(it changes the env's goal distance between batches)")

    @classmethod
    def from_config(cls, cfg: DictConfig, collector) -> "GoalCurriculum | None":
        """The curriculum of a config that passed :meth:`check`, on the collector's env."""
        spec = cfg.train.get("curriculum")
        if not spec:
            return None
        unit = next(u for u in cls.UNITS if spec.get(u) is not None)
        return cls(collector.env.base_env.core, spec.goal_scale_from, spec.get(unit), unit)

    def scale(self, progress: int) -> float:
        """``s`` after ``progress`` episodes or env steps (the curriculum's unit)."""
        return min(1.0, self.scale_from + (1.0 - self.scale_from) * progress / self.length)

    def update(self, counters: dict) -> None:
        self.core.goal_scale = self.scale(counters[self.unit])


# ---- collection backends ---------------------------------------------------------------------

BACKENDS = ("inprocess", "multisync", "multiasync", "distributed", "ray")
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
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("localhost", 0))
        return int(s.getsockname()[1])


def make_collector(cfg: DictConfig, env_fn_or_env, policy, frames_per_batch: int, init_random: int):
    """The TorchRL collector that ``collector.backend`` names (docs/scaling.md).

    ``inprocess``: one batched env in this process (``Collector``). ``multisync`` /
    ``multiasync``: ``collector.workers`` processes, each stepping its own batched env of
    ``env.num_envs // workers`` drones (``MultiSyncCollector`` / ``MultiAsyncCollector``).
    ``distributed``: ``DistributedCollector`` over torch.distributed (gloo), its workers
    launched as local processes (``collector.launcher: mp``) or Slurm jobs (``submitit``).
    ``ray``: ``RayCollector``. ``env_fn_or_env`` is an env (``inprocess`` only), a
    :class:`TrainEnvFactory` (split across the workers) or a callable building one worker's env.
    """
    from torchrl.collectors import Collector
    from torchrl.envs import EnvBase

    c = cfg.collector
    backend = str(c.get("backend", "inprocess") or "inprocess").lower()
    if backend not in BACKENDS:
        raise ValueError(f"config: collector.backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "inprocess":
        env = env_fn_or_env if isinstance(env_fn_or_env, EnvBase) else env_fn_or_env()
        return Collector(env, policy, frames_per_batch=frames_per_batch, total_frames=-1,
                         init_random_frames=init_random or None)

    workers, sync_every = int(c.get("workers", 2)), int(c.get("weight_sync_every", 1))
    if workers < 1:
        raise ValueError(f"config: collector.workers = {workers} is out of range")
    if sync_every < 1:
        raise ValueError(f"config: collector.weight_sync_every = {sync_every} is out of range")
    if isinstance(env_fn_or_env, EnvBase):
        raise ValueError(f"collector.backend={backend} builds one env per worker: pass an env factory "
                         "(quad_mj.rl.train.TrainEnvFactory), not an env")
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
        if backend in ("multisync", "multiasync"):
            from torchrl.collectors import MultiAsyncCollector, MultiSyncCollector
            if backend == "multisync":
                # frames_per_batch is the total over the workers; cat along drones: [W * n, T]
                collector = MultiSyncCollector(env_fns, policy, frames_per_batch=frames_per_batch,
                                               total_frames=-1, init_random_frames=init_random or None,
                                               cat_results=0, num_threads=threads)
            else:
                # each batch comes from one worker: frames_per_batch // workers frames of it
                collector = MultiAsyncCollector(env_fns, policy, frames_per_batch=per_worker,
                                                total_frames=-1, init_random_frames=init_random or None,
                                                num_threads=threads)
        elif backend == "distributed":
            import torch.distributed as dist
            if not dist.is_available():
                raise MissingDependency("collector.backend=distributed: this torch build has no torch.distributed")
            launcher = str(c.get("launcher", "mp"))
            if launcher not in ("mp", "submitit"):
                raise ValueError(f"config: collector.launcher must be 'mp' or 'submitit', got {launcher!r}")
            slurm_kwargs = None
            if launcher == "submitit":
                try:
                    import submitit  # noqa: F401
                except ImportError as err:
                    raise MissingDependency("collector.backend=distributed with collector.launcher=submitit "
                                      f"needs submitit: {_EXTRA_HINT}") from err
                slurm_kwargs = OmegaConf.to_container(c.get("slurm") or {}, resolve=True)
            from torchrl.collectors.distributed import DistributedCollector
            port = c.get("tcp_port") or (_free_port() if launcher == "mp" else 10003)
            collector = DistributedCollector(env_fns, policy, frames_per_batch=frames_per_batch,
                                             total_frames=endless, init_random_frames=init_random or 0,
                                             collector_class=Collector, launcher=launcher, backend="gloo",
                                             tcp_port=int(port), sync=True, slurm_kwargs=slurm_kwargs)
        else:  # ray
            try:
                import ray  # noqa: F401
            except ImportError as err:
                raise MissingDependency(f"collector.backend=ray needs ray: {_EXTRA_HINT}") from err
            from torchrl.collectors.distributed import RayCollector
            address = c.get("ray_address")
            collector = RayCollector(env_fns, policy, frames_per_batch=frames_per_batch,
                                     total_frames=endless, init_random_frames=init_random or 0,
                                     collector_class=Collector, sync=True,
                                     ray_init_config={"address": address} if address else None,
                                     remote_configs={"num_cpus": 1, "num_gpus": 0})
    finally:
        torch.set_rng_state(torch_state)
        np.random.set_state(np_state)
        torch.set_num_threads(threads)
    return WorkerCollector(collector, backend, threads, sync_every)


def train_task(cfg: DictConfig):
    task = get_task(cfg.task)
    if cfg.env.rotor_speed_observation:
        task = task.with_options(rotor_speed_observation=True)
    if cfg.env.get("crash_penalty"):
        task = task.with_options(crash_penalty=float(cfg.env.crash_penalty))
    if cfg.env.get("horizon"):
        task = task.with_options(horizon=float(cfg.env.horizon))
    if cfg.env.get("action_repeat", 1) != 1:
        task = task.with_options(action_repeat=int(cfg.env.action_repeat))
    if cfg.env.get("position_error_clip") is not None:
        task = task.with_options(position_error_clip=float(cfg.env.position_error_clip))
    return task


# ---- logging ---------------------------------------------------------------------------------

class RunLog:
    """train.csv / eval.csv (appended and flushed per row) and optional TensorBoard."""

    def __init__(self, run_dir: Path, cfg: DictConfig, resume_steps: int | None):
        self.run_dir = run_dir
        self.files = {}
        for name, fields in (("train", TRAIN_FIELDS), ("eval", EVAL_FIELDS)):
            path = run_dir / f"{name}.csv"
            rows = self._kept_rows(path, fields, resume_steps)
            f = open(path, "w", newline="")
            writer = csv.DictWriter(f, fieldnames=fields)
            writer.writeheader()
            writer.writerows(rows)
            f.flush()
            self.files[name] = (f, writer)
        self.tb = None
        if cfg.logger.tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter
                self.tb = SummaryWriter(str(run_dir / "tb"))
            except ImportError:
                print("quad-mj train: tensorboard is not installed; TensorBoard logging is off "
                      "(pip install tensorboard)")

    @staticmethod
    def _kept_rows(path: Path, fields, resume_steps):
        """On resume, keep the complete rows up to the checkpoint (a kill may cut a row)."""
        if resume_steps is None or not path.is_file():
            return []
        kept = []
        with open(path, newline="") as f:
            for row in csv.DictReader(f):
                try:
                    if None in row.values() or int(float(row["env_steps"])) > resume_steps:
                        continue
                except (TypeError, ValueError, KeyError):
                    continue
                kept.append({k: row.get(k) for k in fields})
        return kept

    def write(self, name: str, row: dict, step: int) -> None:
        f, writer = self.files[name]
        writer.writerow({k: row.get(k) for k in writer.fieldnames})
        f.flush()
        if self.tb is not None:
            for k, v in row.items():
                if k not in ("episodes", "env_steps", "wall_time") and isinstance(v, (int, float)) \
                        and v is not None and math.isfinite(float(v)):
                    self.tb.add_scalar(f"{name}/{k}", float(v), step)

    def scalar(self, tag: str, value: float, step: int) -> None:
        if self.tb is not None:
            self.tb.add_scalar(tag, value, step)

    def close(self) -> None:
        for f, _ in self.files.values():
            f.close()
        if self.tb is not None:
            self.tb.close()


# ---- evaluation ------------------------------------------------------------------------------

def numpy_policy(actor):
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    def policy(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            td = TensorDict({"observation": torch.as_tensor(obs, dtype=torch.float32)}, batch_size=[obs.shape[0]])
            return actor(td)["action"].numpy().astype(np.float64)
    return policy


def evaluate_agent(agent: Agent, task, cfg: DictConfig, run_dir: Path | None, episodes: int) -> dict:
    from quad_mj.evaluation import fly, record_flights

    rng_state = torch.get_rng_state()  # evaluation must not shift the training RNG streams
    flights = fly(numpy_policy(agent.actor), task, cfg.eval.rollouts, seed=cfg.eval.seed,
                  motor_model=cfg.env.motor_model)
    torch.set_rng_state(rng_state)
    returns = np.array([f["reward"].sum() for f in flights])
    final_errors = np.array([np.linalg.norm(f["position"][-1] - f["goal"]) for f in flights])
    crashed = np.array([f["crashed"] for f in flights])
    success = np.array([f["success"] for f in flights])
    if run_dir is not None and cfg.eval.record:
        record_flights(flights[:1], run_dir / "flights", task.name, prefix=f"eval_ep{episodes:06d}")
    solved = bool((final_errors < cfg.train.success_final_error).all() and not crashed.any())
    return {"eval_return_mean": float(returns.mean()), "eval_return_std": float(returns.std()),
            "eval_final_error_mean": float(final_errors.mean()),
            "eval_final_error_max": float(final_errors.max()),
            "eval_success_rate": float(success.mean()), "eval_crash_rate": float(crashed.mean()),
            "solved": int(solved)}


# ---- updates ---------------------------------------------------------------------------------

def _step(optimizer, loss, params, max_grad_norm):
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    if max_grad_norm:
        torch.nn.utils.clip_grad_norm_(params, max_grad_norm)
    optimizer.step()


def off_policy_update(agent: Agent, batch, cfg: DictConfig, update_index: int) -> dict:
    """One gradient update of DDPG, TD3 or SAC on a replay batch; returns the losses."""
    losses = agent.loss(batch)
    opt, clip = agent.optimizers, cfg.optim.max_grad_norm
    critic_key = "loss_value" if agent.algo == "ddpg" else "loss_qvalue"
    if agent.algo == "sac":
        total = losses["loss_actor"] + losses["loss_qvalue"] + losses["loss_alpha"]
        for o in opt.values():
            o.zero_grad(set_to_none=True)
        total.backward()
        if clip:
            for o in opt.values():
                torch.nn.utils.clip_grad_norm_([p for g in o.param_groups for p in g["params"]], clip)
        for o in opt.values():
            o.step()
        agent.target_updater.step()
    else:
        update_actor = agent.algo == "ddpg" or update_index % cfg.algo.policy_delay == 0
        l2 = cfg.optim.get("actor_preactivation_l2", 0.0)
        if update_actor and l2:
            # keeps the tanh of a deterministic actor out of saturation, where its gradient
            # vanishes and the policy can no longer move (docs/training.md)
            param = agent.actor(batch.select("observation").clone())["param"]
            losses["loss_actor"] = losses["loss_actor"] + l2 * param.pow(2).mean()
        critic_params = [p for g in opt["critic"].param_groups for p in g["params"]]
        actor_params = [p for g in opt["actor"].param_groups for p in g["params"]]
        opt["critic"].zero_grad(set_to_none=True)
        opt["actor"].zero_grad(set_to_none=True)
        if update_actor:
            (losses[critic_key] + losses["loss_actor"]).backward()
        else:
            losses[critic_key].backward()
        if clip:
            torch.nn.utils.clip_grad_norm_(critic_params, clip)
            torch.nn.utils.clip_grad_norm_(actor_params, clip)
        opt["critic"].step()
        if update_actor:
            opt["actor"].step()
            agent.target_updater.step()
    return {k: float(v.detach().mean()) for k, v in losses.items() if k.startswith("loss")}


def ppo_update(agent: Agent, data, cfg: DictConfig) -> dict:
    with torch.no_grad():
        data = agent.advantage(data)
    flat = data.reshape(-1)
    n, mb = flat.shape[0], cfg.algo.minibatch_size
    stats = {}
    for _ in range(cfg.algo.epochs):
        for idx in torch.randperm(n).split(mb):
            losses = agent.loss(flat[idx])
            total = losses["loss_objective"] + losses["loss_critic"]
            if "loss_entropy" in losses.keys():
                total = total + losses["loss_entropy"]
            _step(agent.optimizers["all"], total, agent.loss.parameters(), cfg.optim.max_grad_norm)
            stats = {k: float(v.detach().mean()) for k, v in losses.items() if k.startswith("loss")}
    return stats


# ---- warm start (curriculum) -----------------------------------------------------------------

def warm_start(agent: Agent, source_dir: str | Path, task, cfg: DictConfig) -> list[str]:
    """Copy a finished run's networks into this agent, mapping action channels by name.

    The observation layout is the same for every task (it holds the full 4-channel previous
    action), so the hidden layers copy as they are. What depends on the unlocked channels is
    mapped channel by channel: the actor's output rows (loc and scale halves for a stochastic
    actor) and the critic's action input columns. A channel the source did not have starts at
    zero weight (its action starts at 0 = hover thrust / zero torque, and the critic ignores it
    until trained). Optimizer states and SAC's temperature start fresh.
    """
    saved = ckpt.safe_torch_load(Path(source_dir) / ckpt.CHECKPOINT)
    src_cfg = saved["config"]
    if src_cfg["algo"]["name"] != cfg.algo.name:
        raise ValueError(f"init_from: {source_dir} was trained with {src_cfg['algo']['name']}, "
                         f"this run uses {cfg.algo.name}")
    src_channels = tuple(get_task(src_cfg["task"]).channels)
    dst_channels = tuple(task.channels)
    obs_dim = task.observation_dim
    if saved["obs_dim"] != obs_dim:
        raise ValueError(f"init_from: observation sizes differ ({saved['obs_dim']} vs {obs_dim}); "
                         "use the same env.rotor_speed_observation setting")
    src_state = saved["loss"]
    dst_state = agent.loss.state_dict()
    copied = []
    for key, dst in dst_state.items():
        if key not in src_state or "param" not in key:
            continue
        src = src_state[key]
        if src.shape == dst.shape:
            dst_state[key] = src.clone()
        else:
            dst_state[key] = _map_channels(src, dst.clone(), src_channels, dst_channels, obs_dim)
        copied.append(key)
    agent.loss.load_state_dict(dst_state)
    return copied


def _map_channels(src, dst, src_channels, dst_channels, obs_dim):
    """Copy ``src`` into ``dst`` along the one axis where they differ, channel by channel."""
    shared = [(src_channels.index(c), j) for j, c in enumerate(dst_channels) if c in src_channels]
    ks, kd = len(src_channels), len(dst_channels)
    axis = next(i for i, (a, b) in enumerate(zip(src.shape, dst.shape)) if a != b)
    src, dst = src.movedim(axis, 0), dst.movedim(axis, 0)
    if src.shape[0] == obs_dim + ks:                             # critic input columns
        dst[:obs_dim] = src[:obs_dim]
        dst[obs_dim:] = 0.0
        for i, j in shared:
            dst[obs_dim + j] = src[obs_dim + i]
    else:                                                        # actor output rows
        halves = 2 if src.shape[0] == 2 * ks and dst.shape[0] == 2 * kd else 1
        dst[:kd] = 0.0                                           # new channels' mean: 0
        for h in range(halves):
            for i, j in shared:
                dst[h * kd + j] = src[h * ks + i]
    return dst.movedim(0, axis)


# ---- checkpoint ------------------------------------------------------------------------------

def save_checkpoint(run_dir: Path, agent: Agent, buffer, counters: dict, cfg: DictConfig, task) -> None:
    state = {
        "format": ckpt.FORMAT_VERSION, "config": OmegaConf.to_container(cfg, resolve=True),
        "obs_dim": task.observation_dim, "action_dim": task.action_dim,
        "loss": agent.loss.state_dict(),
        "optimizers": {k: o.state_dict() for k, o in agent.optimizers.items()},
        "exploration": agent.exploration.state_dict() if agent.exploration is not None else None,
        "counters": dict(counters), "rng": ckpt.rng_state(),
        "buffer": ckpt.buffer_state(buffer),
    }
    ckpt.atomic_torch_save(state, run_dir / ckpt.CHECKPOINT)


def save_best_policy(run_dir: Path, agent: Agent, cfg: DictConfig, task, evaluation: dict, counters) -> None:
    ckpt.atomic_torch_save({
        "format": ckpt.FORMAT_VERSION, "config": OmegaConf.to_container(cfg, resolve=True),
        "obs_dim": task.observation_dim, "action_dim": task.action_dim,
        "actor": agent.actor.state_dict(), "evaluation": evaluation, "counters": dict(counters),
    }, run_dir / ckpt.BEST_POLICY)


def restore(run_dir: Path, agent: Agent, buffer, cfg: DictConfig) -> dict:
    saved = ckpt.safe_torch_load(run_dir / ckpt.CHECKPOINT)
    ckpt.check_compatible(saved["config"], OmegaConf.to_container(cfg, resolve=True), run_dir / ckpt.CHECKPOINT)
    agent.loss.load_state_dict(saved["loss"])
    for k, o in agent.optimizers.items():
        o.load_state_dict(saved["optimizers"][k])
        for group in o.param_groups:    # resume=true optim.lr=X continues at the new rate
            group["lr"] = float(cfg.optim.lr)
    old_lr = saved["config"]["optim"]["lr"]
    if float(old_lr) != float(cfg.optim.lr):
        print(f"quad-mj train: learning rate {old_lr} -> {cfg.optim.lr} from here on")
        with open(run_dir / "resumes.txt", "a") as f:
            f.write(f"env_steps {saved['counters']['env_steps']}: optim.lr {old_lr} -> {cfg.optim.lr}\n")
    if agent.exploration is not None and saved["exploration"] is not None:
        agent.exploration.load_state_dict(saved["exploration"])
    ckpt.load_buffer_state(buffer, saved["buffer"])
    ckpt.set_rng_state(saved["rng"])
    return saved["counters"]


# ---- the loop --------------------------------------------------------------------------------

class _TerminateFlag:
    """SIGTERM (a cluster's pre-emption, ``kill``) ends the run cleanly at the next batch, with
    a final checkpoint; Ctrl-C does the same through KeyboardInterrupt."""

    def __init__(self):
        import signal
        import threading
        self.raised, self._old = False, None
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGTERM, self._handle)

    def _handle(self, signum, frame):
        self.raised = True

    def restore(self):
        import signal
        if self._old is not None:
            signal.signal(signal.SIGTERM, self._old)
            self._old = None


def train(cfg: DictConfig) -> dict:
    """Train one agent; returns a summary (also written to RUN_DIR/summary.json)."""
    import json

    from torchrl.data import LazyTensorStorage, ReplayBuffer

    torch.set_num_threads(max(1, int(os.environ.get("QUAD_MJ_TORCH_THREADS", 1))))
    run_dir = run_dir_of(cfg)
    task = train_task(cfg)
    budget = episode_budget(cfg)
    resume = bool(cfg.resume) and (run_dir / ckpt.CHECKPOINT).is_file()
    if cfg.resume and not resume:
        print(f"quad-mj train: resume=true but {run_dir} has no checkpoint; starting fresh")
    if not resume and (run_dir / ckpt.CHECKPOINT).is_file():
        raise ValueError(f"{run_dir} already holds a run; pass resume=true to continue it, or another out=")
    run_dir.mkdir(parents=True, exist_ok=True)
    if not resume:
        (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))

    torch.manual_seed(cfg.seed)
    np.random.seed(cfg.seed)
    agent = make_agent(cfg.algo.name, task.observation_dim, task.action_dim, cfg)
    off_policy = agent.algo != "ppo"
    buffer = ReplayBuffer(storage=LazyTensorStorage(int(cfg.replay.size)),
                          batch_size=int(cfg.optim.batch_size)) if off_policy else None

    counters = {"env_steps": 0, "episodes": 0, "updates": 0, "wall_time": 0.0,
                "next_eval": int(cfg.eval.every_episodes), "best_eval": -math.inf, "solved_at": None}
    if resume:
        counters.update(restore(run_dir, agent, buffer, cfg))
        print(f"quad-mj train: resumed {run_dir} at {counters['episodes']} episodes, "
              f"{counters['env_steps']} env steps")
    elif cfg.init_from:
        copied = warm_start(agent, cfg.init_from, task, cfg)
        print(f"quad-mj train: warm start from {cfg.init_from} ({len(copied)} tensors)")
    log = RunLog(run_dir, cfg, counters["env_steps"] if resume else None)

    env = TrainEnvFactory(cfg, task)
    frames_per_batch = (cfg.algo.steps_per_env * cfg.env.num_envs if not off_policy
                        else int(cfg.collector.frames_per_batch))
    init_random = max(0, int(cfg.collector.init_random_frames) - (len(buffer) if buffer is not None else 0)) \
        if off_policy and not cfg.init_from else 0
    GoalCurriculum.check(cfg)
    collector = make_collector(cfg, env, agent.collector_policy, frames_per_batch, init_random)
    curriculum = GoalCurriculum.from_config(cfg, collector)

    progress = None
    if cfg.train.progress:
        from tqdm import tqdm
        progress = tqdm(total=budget, initial=counters["episodes"], unit="ep",
                        desc=f"{cfg.algo.name}/{task.name}", dynamic_ncols=True, mininterval=1.0)
    last_train, last_eval, fractional, stats = float("nan"), float("nan"), 0.0, {}
    start, wall0, steps0 = time.time(), counters["wall_time"], counters["env_steps"]
    max_seconds = None if cfg.train.max_minutes is None else 60.0 * float(cfg.train.max_minutes)
    stop_reason = "budget"
    terminate = _TerminateFlag()
    try:
        for data in collector:
            n_frames = data.numel()
            counters["env_steps"] += n_frames
            done = data["next", "done"].squeeze(-1)
            finished = data["next", "episode_reward"][done].flatten()
            if finished.numel():
                counters["episodes"] += int(finished.numel())
                last_train = float(finished.mean())
                log.write("train", {"episodes": counters["episodes"], "env_steps": counters["env_steps"],
                                    "wall_time": round(wall0 + time.time() - start, 3),
                                    "train_return": last_train}, counters["env_steps"])
                if progress is not None:
                    progress.update(int(finished.numel()))

            if curriculum is not None:
                curriculum.update(counters)
            data["next", "reward"] = data["next", "reward"] * cfg.optim.reward_scale
            if off_policy:
                buffer.extend(data.reshape(-1))
                if len(buffer) >= max(cfg.optim.batch_size, cfg.collector.init_random_frames if not resume else 0):
                    fractional += cfg.optim.utd_ratio * n_frames
                    n_updates, fractional = int(fractional), fractional - int(fractional)
                    for _ in range(n_updates):
                        stats = off_policy_update(agent, buffer.sample(), cfg, counters["updates"])
                        counters["updates"] += 1
                if agent.exploration is not None and hasattr(agent.exploration, "step"):
                    agent.exploration.step(n_frames)
            else:
                stats = ppo_update(agent, data, cfg)
                counters["updates"] += 1
            elapsed = time.time() - start
            counters["wall_time"] = wall0 + elapsed

            if progress is not None:
                rate = (counters["env_steps"] - steps0) / max(elapsed, 1e-9)
                progress.set_postfix_str(f"{rate:,.0f} steps/s | train {last_train:,.1f} | eval {last_eval:,.1f}",
                                         refresh=False)
            if stats and counters["updates"] % 100 == 0:
                for k, v in stats.items():
                    log.scalar(f"loss/{k}", v, counters["env_steps"])

            while counters["episodes"] >= counters["next_eval"]:
                result = evaluate_agent(agent, task, cfg, run_dir, counters["episodes"])
                last_eval = result["eval_return_mean"]
                row = {"episodes": counters["episodes"], "env_steps": counters["env_steps"],
                       "wall_time": round(counters["wall_time"], 3), **result}
                log.write("eval", row, counters["env_steps"])
                if result["eval_return_mean"] > counters["best_eval"] or (result["solved"] and counters["solved_at"] is None):
                    counters["best_eval"] = max(result["eval_return_mean"], counters["best_eval"])
                    save_best_policy(run_dir, agent, cfg, task, row, counters)
                if result["solved"] and counters["solved_at"] is None:
                    counters["solved_at"] = {"episodes": counters["episodes"], "env_steps": counters["env_steps"],
                                             "wall_time": round(counters["wall_time"], 1)}
                    save_best_policy(run_dir, agent, cfg, task, row, counters)
                counters["next_eval"] += int(cfg.eval.every_episodes)
                save_checkpoint(run_dir, agent, buffer, counters, cfg, task)
                if progress is not None:
                    progress.write(f"eval @ {counters['episodes']} ep, {counters['env_steps']} steps: return "
                                   f"{result['eval_return_mean']:.1f}, final error {result['eval_final_error_mean']:.3f} m "
                                   f"(max {result['eval_final_error_max']:.3f}), crash {result['eval_crash_rate']:.0%}"
                                   + (" -- SOLVED" if result["solved"] else ""))
            if cfg.train.stop_on_success and counters["solved_at"] is not None:
                stop_reason = "solved"
                break
            if counters["episodes"] >= budget:
                break
            if terminate.raised:
                stop_reason = "terminated"
                break
            if max_seconds is not None and counters["wall_time"] >= max_seconds:
                stop_reason = "max_minutes"
                break
    except KeyboardInterrupt:
        stop_reason = "interrupted"
    finally:
        terminate.restore()
        collector.shutdown()
        if progress is not None:
            progress.close()
    if not (run_dir / ckpt.BEST_POLICY).is_file():  # no evaluation happened yet
        result = evaluate_agent(agent, task, cfg, run_dir, counters["episodes"])
        save_best_policy(run_dir, agent, cfg, task, result, counters)
    save_checkpoint(run_dir, agent, buffer, counters, cfg, task)
    log.close()
    summary = {"run_dir": str(run_dir), "stop_reason": stop_reason, "last_losses": stats, **{k: counters[k] for k in
               ("env_steps", "episodes", "updates", "wall_time", "best_eval", "solved_at")}}
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    print(f"quad-mj train: {stop_reason}; {counters['episodes']} episodes, {counters['env_steps']} env steps, "
          f"{counters['wall_time']:.0f} s; solved at {counters['solved_at']}; run in {run_dir}")
    return summary


def main(args: list[str]) -> int:
    overrides = [a for a in args if "=" in a and not a.startswith("-")]
    rest = [a for a in args if a not in overrides]
    if rest:
        raise ValueError(f"unexpected argument(s) {rest}; use key=value overrides (e.g. algo=sac task=pitch)")
    try:
        cfg = load_config(overrides)
    except Exception as err:
        if type(err).__name__ in ("ConfigCompositionException", "OverrideParseException",
                                  "ConfigAttributeError", "MissingConfigException"):
            raise ValueError(f"bad config override: {err}") from err
        raise
    train(cfg)
    return 0
