"""Evaluating agents: the trainer's periodic evaluation, and the ``quad-mj eval`` command.

    quad-mj eval policy=pid task=pitch episodes=5 seed=0 start=0,0,0 horizon=20 out=DIR
    quad-mj eval checkpoint=RUN_DIR task=goal3d episodes=100 seed=777 out=DIR

Both fly through :func:`quad_mj.eval.evaluation.fly` (the same physics and episode ends as training);
this module turns a checkpoint into a policy and hands it over.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig

from quad_mj.eval.evaluation import (TABLE2_TARGETS, beats_table2, fly, nominal_pitch_flight,
                                record_flights)
from quad_mj.rl.agents import Agent, numpy_policy
from quad_mj.rl.config import airframe_of, criterion_of, usable_cores
from quad_mj.rl.config_keys import reads_config
from quad_mj.tasks.task import Task

ROBUST_SEED = 20251215
"""The robustness suite's seed: no training run or in-training evaluation draws it."""


@reads_config
def eval_threads(cfg: DictConfig) -> int:
    """MuJoCo's threads for the in-training evaluation: ``eval.threads``, or (null) one per core.
    An evaluation stops the learner, and a collector worker has usually finished its batch by
    then, so the evaluation can take every core (docs/training.md measures it)."""
    threads = cfg.eval.threads
    threads = usable_cores() if threads is None else int(threads)
    if threads < 1:
        raise ValueError(f"config: eval.threads must be >= 1 (or null: one per core), got {threads}")
    return threads


def evaluate_agent(agent: Agent, task: Task, cfg: DictConfig, run_dir: Path | None, episodes: int) -> dict:
    """The paper's periodic evaluation (Sec. VII): ``eval.rollouts`` noise-free rollouts from
    the ``eval.seed`` starts, on :func:`eval_threads` MuJoCo threads; the first is recorded under
    RUN_DIR/flights/."""
    rng_state = torch.get_rng_state()  # evaluation must not shift the training RNG streams
    flights = fly(numpy_policy(agent.actor), task, cfg.eval.rollouts, seed=cfg.eval.seed,
                  airframe=airframe_of(cfg), motor_model=cfg.env.motor_model,
                  nthread=eval_threads(cfg))
    torch.set_rng_state(rng_state)
    returns = np.array([f["reward"].sum() for f in flights])
    final_errors = np.array([np.linalg.norm(f["position"][-1] - f["goal"]) for f in flights])
    crashed = np.array([f["crashed"] for f in flights])
    success = np.array([f["success"] for f in flights])
    if run_dir is not None and cfg.eval.record:
        record_flights(flights[:1], run_dir / "flights", task.name, prefix=f"eval_ep{episodes:06d}")
    table2 = None
    if criterion_of(cfg) == "table2":      # Stage 2: the Table II flight itself, from (0, 0, 0)
        table2 = nominal_pitch_flight(numpy_policy(agent.actor), task)
        torch.set_rng_state(rng_state)
    solved = stage_criterion(cfg, final_errors, success, crashed, table2)
    extra = {} if table2 is None else {f"table2_{k}": table2[k] for k in TABLE2_TARGETS}
    return {"eval_return_mean": float(returns.mean()), "eval_return_std": float(returns.std()),
            **extra,
            "eval_final_error_mean": float(final_errors.mean()),
            "eval_final_error_max": float(final_errors.max()),
            "eval_success_rate": float(success.mean()), "eval_crash_rate": float(crashed.mean()),
            "solved": int(solved)}


@reads_config
def stage_criterion(cfg: DictConfig, final_errors: np.ndarray, success: np.ndarray, crashed: np.ndarray,
                    table2: dict | None = None) -> bool:
    """The stage criterion on one evaluation (``train.criterion``), no crash in any form:
    ``final_error`` (Stage 1): every rollout ends within ``train.success_final_error``;
    ``held_goals`` (Stage 3): at least ``train.success_rate`` of the rollouts reached the goal
    ball and held it over the last dwell time; ``table2`` (Stage 2): the Table II flight from
    (0, 0, 0) beats all three of the paper's numbers (:func:`quad_mj.eval.evaluation.beats_table2`)."""
    if crashed.any():
        return False
    name = criterion_of(cfg)
    if name == "table2":
        return bool(table2 is not None and beats_table2(table2)["all"])
    if name == "held_goals":
        return bool(success.mean() >= float(cfg.train.success_rate or 0.9))
    return bool((final_errors < cfg.train.success_final_error).all())


def evaluation_score(result: dict, cfg: DictConfig) -> tuple:
    """How evaluations rank for the best policy: by held goals (less crashes) first when the
    criterion counts them, then by how close the goals are held (the mean final error); for the
    Table II criterion by how many of its numbers are beaten; then by mean return."""
    name = criterion_of(cfg)
    if name == "held_goals":
        return (result["eval_success_rate"] - result["eval_crash_rate"], -result["eval_final_error_mean"],
                result["eval_return_mean"])
    if name == "table2" and "table2_final_error" in result:
        beaten = beats_table2({k: result[f"table2_{k}"] for k in TABLE2_TARGETS} | {"crashed": False})
        return (sum(beaten[k] for k in TABLE2_TARGETS), result["eval_return_mean"])
    return (result["eval_return_mean"],)
