"""``quad-mj train``: DDPG, TD3, SAC and PPO on the batched env, with TorchRL.

    quad-mj train algo=td3 task=hover profile=fast seed=0 out=runs/td3_hover

The loop only, like TorchRL's sota-implementations; the rest lives one job per module:
:mod:`~quad_mj.rl.config` (compose, validate, the task), :mod:`~quad_mj.rl.agents` (networks,
losses, exploration), :mod:`~quad_mj.rl.train_env` and :mod:`~quad_mj.rl.collectors`
(collection), :mod:`~quad_mj.rl.curriculum`, :mod:`~quad_mj.rl.runlog` (CSV and TensorBoard),
:mod:`~quad_mj.rl.checkpoint` (save, resume, warm start) and :mod:`~quad_mj.rl.evaluate`.
Evaluation follows the paper: every ``eval.every_episodes`` training episodes,
``eval.rollouts`` noise-free rollouts through :func:`quad_mj.evaluation.fly` (the same path as
``quad-mj eval``).
"""

from __future__ import annotations

import json
import math
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from torchrl.data import LazyTensorStorage, ReplayBuffer
from tqdm import tqdm

from quad_mj.rl.agents import Agent, make_agent
from quad_mj.rl.checkpoint import (BEST_POLICY, CHECKPOINT, restore, save_best_policy, save_checkpoint,
                                   warm_start)
from quad_mj.rl.collectors import make_collector
from quad_mj.rl.config import episode_budget, load_config, run_dir_of, train_task
from quad_mj.rl.curriculum import GoalCurriculum
from quad_mj.rl.evaluate import evaluate_agent
from quad_mj.rl.runlog import RunLog
from quad_mj.rl.train_env import TrainEnvFactory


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


# ---- the loop --------------------------------------------------------------------------------

class _TerminateFlag:
    """SIGTERM (a cluster's pre-emption, ``kill``) ends the run cleanly at the next batch, with
    a final checkpoint; Ctrl-C does the same through KeyboardInterrupt."""

    def __init__(self):
        self.raised, self._old = False, None
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGTERM, self._handle)

    def _handle(self, signum, frame):
        self.raised = True

    def restore(self):
        if self._old is not None:
            signal.signal(signal.SIGTERM, self._old)
            self._old = None


def train(cfg: DictConfig) -> dict:
    """Train one agent; returns a summary (also written to RUN_DIR/summary.json)."""
    torch.set_num_threads(max(1, int(os.environ.get("QUAD_MJ_TORCH_THREADS", 1))))
    run_dir = run_dir_of(cfg)
    task = train_task(cfg)
    budget = episode_budget(cfg)
    resume = bool(cfg.resume) and (run_dir / CHECKPOINT).is_file()
    if cfg.resume and not resume:
        print(f"quad-mj train: resume=true but {run_dir} has no checkpoint; starting fresh")
    if not resume and (run_dir / CHECKPOINT).is_file():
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
    if not (run_dir / BEST_POLICY).is_file():  # no evaluation happened yet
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
    train(load_config(overrides))
    return 0
