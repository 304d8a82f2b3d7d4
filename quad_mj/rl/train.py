"""``quad-mj train``: DDPG, TD3, SAC and PPO on the batched env, with TorchRL.

    quad-mj train algo=td3 task=hover profile=fast seed=0 out=runs/td3_hover

The loop only, like TorchRL's sota-implementations; the rest lives one job per module:
:mod:`~quad_mj.rl.config` (compose, validate, the task), :mod:`~quad_mj.rl.agents` (networks,
losses, exploration), :mod:`~quad_mj.rl.train_env` and :mod:`~quad_mj.rl.collectors`
(collection), :mod:`~quad_mj.rl.curriculum`, :mod:`~quad_mj.rl.runlog` (CSV and TensorBoard),
:mod:`~quad_mj.rl.checkpoint` (save, resume, warm start) and :mod:`~quad_mj.rl.evaluate`.
Evaluation follows the paper: every ``eval.every_episodes`` training episodes,
``eval.rollouts`` noise-free rollouts through :func:`quad_mj.eval.evaluation.fly` (the same path as
``quad-mj eval``).
"""

from __future__ import annotations

import json
import logging
import math
import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from torchrl import torchrl_logger
from torchrl.data import LazyTensorStorage, ReplayBuffer
from tqdm import tqdm

from quad_mj.envs.core import privileged_dim
from quad_mj.eval.evaluation import TABLE2_TARGETS, beats_table2
from quad_mj.rl.agents import action_limit, exploration_anneals, make_agent
from quad_mj.rl.checkpoint import (
    BEST_POLICY,
    CHECKPOINT,
    restore,
    safe_torch_load,
    save_best_policy,
    save_checkpoint,
    warm_start,
)
from quad_mj.rl.collectors import make_collector
from quad_mj.rl.config import (
    airframe_of,
    criterion_of,
    episode_budget,
    run_dir_of,
    train_task,
    usable_cores,
)
from quad_mj.rl.config_keys import reads_config
from quad_mj.rl.curriculum import conditions_curriculum_of, curriculum_of, starts_curriculum_of
from quad_mj.rl.eval_worker import BackgroundEvaluator, snapshot_state_dict
from quad_mj.rl.evaluate import evaluate_agent, evaluation_score
from quad_mj.rl.normalization import update_observation_norms
from quad_mj.rl.nstep import n_step_transitions
from quad_mj.rl.runlog import RunLog
from quad_mj.rl.train_env import TrainEnvFactory
from quad_mj.rl.updates import OffPolicyLearner, PPOLearner, n_steps_of
from quad_mj.tasks.sim2real import torque_bound_shortfall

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


@reads_config
def set_threads(cfg: DictConfig) -> int:
    """Torch's intra-op threads: ``train.threads`` (a number, or ``all``: one per core this
    process may use), or (null) one per core that the collector's worker processes leave free
    (the env has a core of its own when the collection runs in a worker; in process, one).
    ``QUAD_MJ_TORCH_THREADS`` overrides both."""
    cores = usable_cores()
    threads = cfg.train.threads
    if os.environ.get("QUAD_MJ_TORCH_THREADS"):
        threads = int(os.environ["QUAD_MJ_TORCH_THREADS"])
    elif threads == "all":
        threads = cores
    elif isinstance(threads, str):
        raise ValueError(f"config: train.threads must be a number, all or null, got {threads!r}")
    elif threads is None:
        backend = str(cfg.collector.backend)
        workers = 0 if backend == "inprocess" else (1 if backend == "async" else int(cfg.collector.workers))
        threads = max(1, cores - workers) if workers else 1
    threads = int(threads)
    if threads < 1:
        raise ValueError(f"config: train.threads must be >= 1 (or null: from the machine's cores), got {threads}")
    torch.set_num_threads(threads)
    return threads


def updates_due(cfg: DictConfig, n_frames: int, fractional: float) -> tuple[int, float]:
    """Off-policy gradient updates owed after ``n_frames`` new frames at ``optim.utd_ratio``."""
    fractional += cfg.optim.utd_ratio * n_frames
    return int(fractional), fractional - int(fractional)


def evaluate_and_keep_best(agent, task, cfg, run_dir: Path, counters: dict, log: RunLog) -> dict:
    """The periodic evaluation: log it, keep the best policy (ranked by
    :func:`~quad_mj.rl.evaluate.evaluation_score`, or the first that meets the stage criterion)
    and advance ``next_eval``."""
    result = evaluate_agent(agent, task, cfg, run_dir, counters["episodes"])
    keep_evaluation(result, counters, agent, task, cfg, run_dir, log)
    counters["next_eval"] += int(cfg.eval.every_episodes)
    return result


def keep_evaluation(result: dict, counters: dict, agent, task, cfg, run_dir: Path, log: RunLog,
                    taken: dict | None = None) -> None:
    """Log one evaluation and keep the best policy. ``taken``: where a background evaluation's
    weights were taken (its episodes, env_steps, updates and ``actor`` snapshot,
    :mod:`quad_mj.rl.eval_worker`); the row and ``solved_at`` then carry those counters, with the
    wall time at which the result came back, and the best policy is that snapshot."""
    at = counters if taken is None else {**counters, **{k: taken[k] for k in ("episodes", "env_steps", "updates")}}
    row = {"episodes": at["episodes"], "env_steps": at["env_steps"],
           "wall_time": round(counters["wall_time"], 3), **result}
    log.write("eval", row, at["env_steps"])
    first_solve = result["solved"] and counters["solved_at"] is None
    score, best = list(evaluation_score(result, cfg)), counters["best_eval"]
    if isinstance(best, (int, float)):            # a checkpoint written before scores were tuples
        best = [best] if math.isfinite(best) else None
    if best is not None and len(best) != len(score):   # ... or ranked by other terms: rank afresh
        best = None
    if best is None or score > best or first_solve:
        counters["best_eval"] = score if best is None else max(score, best)
        if first_solve:
            counters["solved_at"] = {"episodes": at["episodes"], "env_steps": at["env_steps"],
                                     "wall_time": round(counters["wall_time"], 1)}
        save_best_policy(run_dir, agent, cfg, task, row, {**at, "best_eval": counters["best_eval"],
                                                          "solved_at": counters["solved_at"]},
                         actor_state=None if taken is None else snapshot_state_dict(taken["actor"]))


def keep_background(done: tuple[dict, dict], wall_time: float, counters: dict, agent, task, cfg, run_dir: Path,
                    log: RunLog, report) -> tuple[dict, int]:
    """Log a background evaluation that came back at ``wall_time`` (the run's seconds) and keep its
    weights if it is the best; returns the result and the episode count its weights were taken at."""
    result, taken = done
    counters["wall_time"] = wall_time
    keep_evaluation(result, counters, agent, task, cfg, run_dir, log, taken=taken)
    counters["background_evals"] = counters.get("background_evals", 0) + 1
    report(eval_line({**counters, "episodes": taken["episodes"], "env_steps": taken["env_steps"]}, result))
    return result, taken["episodes"]


@reads_config
def criterion_progress(cfg: DictConfig, result: dict | None) -> str:
    """Where the last evaluation stands against the stage criterion, in words (the progress bar's)."""
    if result is None:
        return "criterion: no evaluation yet"
    crashed = f", {result['eval_crash_rate']:.0%} crashed" if result["eval_crash_rate"] else ""
    name = criterion_of(cfg)
    if name == "held_goals":
        target = cfg.train.success_rate or 0.9
        return f"criterion: {result['eval_success_rate']:.0%} of goals held (needs {target:.0%}, no crash){crashed}"
    if name == "table2":
        beaten = sum(bool(result.get(f"table2_{k}") is not None
                          and beats_table2({m: result[f"table2_{m}"] for m in TABLE2_TARGETS} | {"crashed": False})[k])
                     for k in TABLE2_TARGETS) if "table2_final_error" in result else 0
        return f"criterion: {beaten} of {len(TABLE2_TARGETS)} Table II numbers beaten{crashed}"
    return (f"criterion: max final error {result['eval_final_error_max']:.3f} m "
            f"(needs < {cfg.train.success_final_error:g} m){crashed}")


def budget_share(counters: dict, budget: int, max_seconds: float | None) -> float:
    """How much of the run's budget is spent: episodes of ``train.episodes`` or the wall clock of
    ``train.max_minutes``, whichever is nearer its end."""
    share = counters["episodes"] / max(budget, 1)
    if max_seconds:
        share = max(share, counters["wall_time"] / max_seconds)
    return min(1.0, share)


@reads_config
def annealed_lr(cfg: DictConfig, share: float) -> float:
    """The learning rate after ``share`` (0-1) of the run's budget: ``optim.lr`` to ``optim.lr_end``
    linearly (:func:`budget_share`; a resumed run goes on from where its counters are)."""
    share = min(1.0, max(0.0, share))
    return (1.0 - share) * float(cfg.optim.lr) + share * float(cfg.optim.lr_end)


def set_learning_rate(agent, lr: float) -> None:
    """Every optimizer of ``agent`` at ``lr``."""
    for optimizer in agent.optimizers.values():
        for group in optimizer.param_groups:
            group["lr"] = lr


def _length(metres: float) -> str:
    return f"{100 * metres:.1f} cm" if metres < 1.0 else f"{metres:.2f} m"


def summary_sentence(stop_reason: str, counters: dict, best: dict | None, run_dir: Path) -> str:
    """The run's last line: how it ended, after how long and how many decisions, and how its best
    policy flew its evaluation."""
    how = {"solved": "solved", "budget": "reached its episode budget", "max_minutes": "reached train.max_minutes",
           "terminated": "stopped (terminated)", "interrupted": "stopped (interrupted)"}.get(stop_reason, stop_reason)
    solved = counters["solved_at"]
    if stop_reason == "solved" and solved is not None:
        head = f"solved in {solved['wall_time']:.0f} s ({solved['env_steps']:,} decisions, {solved['episodes']:,} episodes)"
    else:
        head = (f"{how} after {counters['wall_time']:.0f} s ({counters['env_steps']:,} decisions, "
                f"{counters['episodes']:,} episodes)" + ("" if solved is None else
                                                         f"; first solved at {solved['wall_time']:.0f} s"))
    if best:
        flew = (f"{best['eval_success_rate']:.0%} of the evaluation's goals held, {best['eval_crash_rate']:.0%} crashed, "
                f"final error {_length(best['eval_final_error_mean'])} mean ({_length(best['eval_final_error_max'])} max)")
        head += f": best policy {flew}"
    return f"quad-mj train: {head}; run in {run_dir}"


def eval_line(counters: dict, result: dict) -> str:
    return (f"eval @ {counters['episodes']} ep, {counters['env_steps']} steps: return "
            f"{result['eval_return_mean']:.1f}, final error {result['eval_final_error_mean']:.3f} m "
            f"(max {result['eval_final_error_max']:.3f}), crash {result['eval_crash_rate']:.0%}"
            + (" -- SOLVED" if result["solved"] else ""))


def warn_unholdable_plants(task, cfg: DictConfig) -> None:
    """Say so when the plant randomization draws drones that need a steadier torque to hold level
    than the actor's bound lets it command (a centre-of-mass offset, a rotor mismatch): those
    drones crash whatever the policy learns."""
    if not task.sim2real.plant.active:
        return
    bound = action_limit(task.action_dim, cfg).numpy()
    airframe = airframe_of(cfg)
    share, needed = torque_bound_shortfall(task.sim2real.for_airframe(airframe).plant, airframe, task.tau_scale,
                                           task.channels, bound)
    if share > 0:
        wanted = ", ".join(f"{max(b, n):.2f}" if c else f"{b:g}" for c, b, n in zip(task.channels, bound, needed))
        print(f"quad-mj train: warning: {share:.1%} of env.randomization's plant draws need a steady torque "
              f"beyond network.action_limit ({', '.join(f'{b:g}' for b in bound)}) to hold level, and cannot be "
              f"flown; a bound of at least [{wanted}] holds every draw (quad_mj.tasks.sim2real.holding_command)",
              file=sys.stderr)


@reads_config
def train(cfg: DictConfig) -> dict:
    """Train one agent; returns a summary (also written to RUN_DIR/summary.json)."""
    if cfg.phases:
        raise ValueError("config: phases is a schedule of runs, not one: train it with quad-mj train (or "
                         "quad_mj.rl.phases.train_phases), or set phases=null for a single run")
    set_threads(cfg)
    quiet = bool(cfg.train.quiet)
    say = (lambda *a, **k: None) if quiet else print
    torchrl_logger.setLevel(logging.WARNING)   # a default run shows progress, evaluations, summary
    run_dir = run_dir_of(cfg)
    task = train_task(cfg)
    warn_unholdable_plants(task, cfg)
    budget = episode_budget(cfg)
    resume = bool(cfg.resume) and (run_dir / CHECKPOINT).is_file()
    if cfg.resume and not resume:
        print(f"quad-mj train: resume=true, but {run_dir} holds no checkpoint (the run stopped before its "
              f"first one, written every train.checkpoint_minutes and at each evaluation); starting a fresh run "
              "there")
    if not resume and (run_dir / CHECKPOINT).is_file():
        raise ValueError(f"{run_dir} already holds a run; pass resume=true to continue it, or another out=")
    run_dir.mkdir(parents=True, exist_ok=True)
    if not resume:
        (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))

    # the evaluation worker imports and builds its task on the other core while this process sets up
    background = BackgroundEvaluator(cfg, run_dir) if cfg.eval.background else None
    try:
        torch.manual_seed(cfg.seed)
        np.random.seed(cfg.seed)
        agent = make_agent(cfg.algo.name, task.observation_dim, task.action_dim, cfg,
                           state_dim=privileged_dim(task, bool(cfg.network.critic_memory)))
        off_policy = agent.algo != "ppo"
        buffer = ReplayBuffer(storage=LazyTensorStorage(int(cfg.replay.size)),
                              batch_size=int(cfg.optim.batch_size)) if off_policy else None
        counters = {"env_steps": 0, "episodes": 0, "updates": 0, "wall_time": 0.0,
                    "next_eval": int(cfg.eval.every_episodes), "best_eval": None, "solved_at": None,
                    "eval_wall_time": 0.0}
        if resume:
            counters.update(restore(run_dir, agent, buffer, cfg))
            say(f"quad-mj train: resumed {run_dir} at {counters['episodes']} episodes, "
                f"{counters['env_steps']} env steps")
        elif cfg.init_from:
            copied = warm_start(agent, cfg.init_from, task, cfg)
            say(f"quad-mj train: warm start from {cfg.init_from} ({len(copied)} tensors)")
        learner = OffPolicyLearner(agent, cfg, start_update=counters["updates"]) if off_policy else PPOLearner(agent, cfg)
        n_steps = n_steps_of(cfg)
        normalizes = bool(cfg.network.observation_norm)
        log = RunLog(run_dir, cfg, counters["env_steps"] if resume else None)

        curriculum_of(cfg)                  # a bad train.curriculum fails here, before any worker starts
        conditions_curriculum_of(cfg)
        starts_curriculum_of(cfg)
        env = TrainEnvFactory(cfg, task, progress=counters)
        frames_per_batch = cfg.algo.steps_per_env * cfg.env.num_envs if not off_policy else int(cfg.collector.frames_per_batch)
        init_random = max(0, int(cfg.collector.init_random_frames) - (len(buffer) if buffer is not None else 0)) \
            if off_policy and not cfg.init_from else 0
        learn_from = max(cfg.optim.batch_size, cfg.collector.init_random_frames if not resume else 0)
        collector = make_collector(cfg, env, agent.collector_policy, frames_per_batch, init_random)
    except BaseException:
        if background is not None:
            background.close()
        raise

    max_seconds = None if cfg.train.max_minutes is None else 60.0 * float(cfg.train.max_minutes)
    progress = None
    if cfg.train.progress and not quiet:    # toward whichever budget ends the run first: episodes or minutes
        progress = tqdm(total=1000, initial=round(1000 * budget_share(counters, budget, max_seconds)),
                        desc=f"{cfg.algo.name}/{task.name}", dynamic_ncols=True, mininterval=1.0,
                        bar_format="{desc} {percentage:3.0f}% of budget|{bar}| {elapsed}<{remaining} {postfix}")
    report = progress.write if progress is not None else say
    last_train, last_result, fractional, next_loss_log = float("nan"), None, 0.0, 1
    evaluated_at = None                 # the episode count of this process's last evaluation
    start, wall0, steps0 = time.time(), counters["wall_time"], counters["env_steps"]
    checkpoint_every = 60.0 * float(cfg.train.checkpoint_minutes or math.inf)
    anneals = exploration_anneals(agent.exploration)     # a constant noise scale: its step is a no-op
    last_checkpoint = time.time()
    stop_reason = "budget"
    terminate = _TerminateFlag()
    try:
        for data in collector:
            n_frames = data.numel()
            counters["env_steps"] += n_frames
            finished = data["next", "episode_reward"][data["next", "done"].squeeze(-1)].flatten()
            if finished.numel():
                counters["episodes"] += int(finished.numel())
                last_train = float(finished.mean())
                log.write("train", {"episodes": counters["episodes"], "env_steps": counters["env_steps"],
                                    "wall_time": round(wall0 + time.time() - start, 3),
                                    "train_return": last_train}, counters["env_steps"])

            data["next", "reward"] = data["next", "reward"] * cfg.optim.reward_scale
            if cfg.optim.lr_end is not None:      # the linear anneal toward optim.lr_end over the budget
                set_learning_rate(agent, annealed_lr(cfg, budget_share(counters, budget, max_seconds)))
            if off_policy:
                buffer.extend(n_step_transitions(data, n_steps, cfg.optim.gamma).reshape(-1))
                if len(buffer) >= learn_from:
                    n_updates, fractional = updates_due(cfg, n_frames, fractional)
                    learner.sample_and_update(buffer, n_updates)
                    counters["updates"] = learner.num_updates
                if anneals:
                    agent.exploration.step(n_frames)
            else:
                learner.update(data)
                counters["updates"] += 1
            if normalizes:                # after the update: the batch was collected and learnt with the same statistics
                update_observation_norms(agent, data)
            elapsed = time.time() - start
            counters["wall_time"] = wall0 + elapsed
            if progress is not None:
                rate = (counters["env_steps"] - steps0) / max(elapsed, 1e-9)
                progress.n = round(1000 * budget_share(counters, budget, max_seconds))
                progress.set_postfix_str(f"{counters['episodes']:,} ep, {counters['env_steps']:,} decisions "
                                         f"({rate:,.0f}/s) | {criterion_progress(cfg, last_result)}", refresh=False)
            if counters["updates"] >= next_loss_log:                   # losses every 100 updates
                for k, v in learner.stats().items():
                    log.scalar(f"loss/{k}", v, counters["env_steps"])
                next_loss_log = counters["updates"] + 100

            if background is not None:
                done = background.poll()
                if done is not None:
                    last_result, evaluated_at = keep_background(done, wall0 + time.time() - start, counters, agent,
                                                                task, cfg, run_dir, log, report)
            while background is not None and counters["episodes"] >= counters["next_eval"] and background.ready():
                counters["next_eval"] += int(cfg.eval.every_episodes)
                if not background.busy():   # a point that finds the worker flying is skipped
                    eval_start = time.time()
                    background.submit(agent.actor, counters)
                    save_checkpoint(run_dir, agent, buffer, counters, cfg, task)
                    last_checkpoint = time.time()
                    counters["eval_wall_time"] = counters.get("eval_wall_time", 0.0) + last_checkpoint - eval_start
            while counters["episodes"] >= counters["next_eval"]:
                eval_start = time.time()
                result = last_result = evaluate_and_keep_best(agent, task, cfg, run_dir, counters, log)
                evaluated_at = counters["episodes"]
                save_checkpoint(run_dir, agent, buffer, counters, cfg, task)
                last_checkpoint = time.time()
                counters["eval_wall_time"] = counters.get("eval_wall_time", 0.0) + last_checkpoint - eval_start
                counters["wall_time"] = wall0 + time.time() - start
                report(eval_line(counters, result))
            if time.time() - last_checkpoint >= checkpoint_every:     # on the clock, between evaluations
                save_checkpoint(run_dir, agent, buffer, counters, cfg, task)
                last_checkpoint = time.time()
            if cfg.train.stop_on_success and counters["solved_at"] is not None:
                stop_reason = "solved"
            elif counters["episodes"] >= budget:
                stop_reason = "budget"
            elif terminate.raised:
                stop_reason = "terminated"
            elif max_seconds is not None and counters["wall_time"] >= max_seconds:
                stop_reason = "max_minutes"
            else:
                continue
            break
    except KeyboardInterrupt:
        stop_reason = "interrupted"
    finally:
        terminate.restore()
        collector.shutdown()
        if background is not None:
            try:                        # at the budget, the evaluation in flight still counts (it may solve)
                done = background.poll(timeout=None) if stop_reason in ("budget", "max_minutes") else None
                if done is not None:
                    last_result, evaluated_at = keep_background(done, wall0 + time.time() - start, counters, agent,
                                                                task, cfg, run_dir, log, report)
            finally:
                background.close()
        if progress is not None:
            progress.close()
    if not (run_dir / BEST_POLICY).is_file():  # no evaluation happened yet
        result = evaluate_agent(agent, task, cfg, run_dir, counters["episodes"])
        save_best_policy(run_dir, agent, cfg, task, result, counters)
    elif stop_reason in ("budget", "max_minutes") and evaluated_at is not None and counters["episodes"] > evaluated_at:
        # the policy at the end of the budget trained on after the last evaluation: it competes too
        counters["next_eval"] = counters["episodes"]
        report(eval_line(counters, evaluate_and_keep_best(agent, task, cfg, run_dir, counters, log)))
    save_checkpoint(run_dir, agent, buffer, counters, cfg, task)
    log.close()
    summary = {"run_dir": str(run_dir), "stop_reason": stop_reason, "last_losses": learner.stats(),
               **{k: counters[k] for k in ("env_steps", "episodes", "updates", "wall_time", "best_eval", "solved_at")},
               "eval_wall_time": round(counters.get("eval_wall_time", 0.0), 3),   # evaluations and their checkpoints
               "background_evals": counters.get("background_evals", 0),          # of them, flown by the worker
               "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None}
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    best = safe_torch_load(run_dir / BEST_POLICY).get("evaluation")
    print(summary_sentence(stop_reason, counters, best, run_dir))
    return summary
