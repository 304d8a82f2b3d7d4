"""In-training evaluations in a worker process (``eval.background=true``).

An evaluation stops the learner while it flies its rollouts (5 every 20 episodes in Stage 1's
``fast`` profile, 100 goals in Stage 3's). With ``eval.background=true`` a worker process, started
with the run, flies them on its own core while training goes on:

* at an evaluation point the trainer sends the actor's weights (and its observation statistics)
  to the worker and trains on; a point that comes while the worker is still flying the last one is
  skipped, so the evaluations keep the pace the worker can hold;
* until the worker is ready (it imports and builds its task for a few seconds), the trainer
  evaluates in its own process, as without it, so a run that solves in seconds loses nothing;
* when the result comes back, the trainer logs it under the episodes and decisions at which the
  weights were taken, and keeps those weights as the best policy when the evaluation is the best;
* ``solved_at`` takes the wall time at which the result was known, so time to the criterion
  includes the evaluation's own flight time, as it does in the trainer's process.

The checkpoint is written when the weights are sent; a run killed before the result comes back
resumes without that evaluation. Training itself is unchanged, to the bit: the worker draws nothing from the trainer's random
streams. Which points are evaluated depends on how fast the worker flies, so the evaluations (and
with ``train.stop_on_success`` the decision at which a run stops) may differ between two runs.
The worker flies with one MuJoCo thread and one torch thread (:data:`WORKER_THREADS`).
"""

from __future__ import annotations

import multiprocessing as mp
import traceback
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

WORKER_THREADS = 1
"""MuJoCo and torch threads of the worker: the core the trainer's learner leaves free."""


def actor_snapshot(actor: torch.nn.Module) -> dict[str, np.ndarray]:
    """The actor's state (parameters and buffers) as numpy copies: what the worker loads, and
    what ``best_policy.pt`` keeps if that evaluation is the best."""
    return {k: v.detach().cpu().numpy().copy() for k, v in actor.state_dict().items()}


def snapshot_state_dict(snapshot: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
    return {k: torch.from_numpy(v) for k, v in snapshot.items()}


def _serve(cfg_dict: dict, run_dir: str, conn) -> None:
    """The worker: build the task and the actor once, then fly each snapshot it receives."""
    try:
        torch.set_num_threads(WORKER_THREADS)
        from quad_mj.envs.core import privileged_dim
        from quad_mj.rl.agents import make_agent
        from quad_mj.rl.config import train_task
        from quad_mj.rl.evaluate import evaluate_agent

        cfg = OmegaConf.create(cfg_dict)
        cfg.eval.threads = WORKER_THREADS
        task = train_task(cfg)
        agent = make_agent(cfg.algo.name, task.observation_dim, task.action_dim, cfg,
                           state_dim=privileged_dim(task, bool(cfg.network.critic_memory)))
        conn.send(("ready", None))
        while True:
            message = conn.recv()
            if message is None:
                return
            episodes, snapshot = message
            agent.actor.load_state_dict(snapshot_state_dict(snapshot))
            conn.send(("result", evaluate_agent(agent, task, cfg, Path(run_dir), episodes)))
    except (EOFError, KeyboardInterrupt, BrokenPipeError):
        return
    except BaseException:            # anything else: the trainer raises it with this traceback
        try:
            conn.send(("error", traceback.format_exc()))
        except (BrokenPipeError, OSError):
            pass


class BackgroundEvaluator:
    """The trainer's side of the worker: ``submit`` a snapshot when idle, ``poll`` for its result."""

    def __init__(self, cfg: DictConfig, run_dir: Path):
        ctx = mp.get_context("spawn")          # a fresh interpreter: no forked torch or MuJoCo state
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, name="quad-mj-eval",
                                 args=(OmegaConf.to_container(cfg, resolve=True), str(run_dir), child), daemon=True)
        self._proc.start()
        child.close()
        self._ready = False
        self.pending: dict | None = None       # what the evaluation in flight was taken at

    def ready(self) -> bool:
        """Whether the worker has built its task and actor (it imports for a few seconds first);
        until then the trainer evaluates in its own process."""
        if not self._ready and self.pending is None and self._conn.poll(0):
            kind, payload = self._conn.recv()
            if kind == "error":
                raise RuntimeError("the evaluation worker (eval.background=true) failed:\n" + payload)
            self._ready = kind == "ready"
        return self._ready

    def busy(self) -> bool:
        return self.pending is not None

    def submit(self, actor: torch.nn.Module, counters: dict) -> None:
        snapshot = actor_snapshot(actor)
        self._conn.send((counters["episodes"], snapshot))
        self.pending = {"episodes": counters["episodes"], "env_steps": counters["env_steps"],
                        "updates": counters["updates"], "actor": snapshot}

    def poll(self, timeout: float = 0.0) -> tuple[dict, dict] | None:
        """``(result, pending)`` of the evaluation in flight once it is done, else None;
        ``timeout`` seconds to wait (None: until it is done)."""
        while self.pending is not None:
            if not self._conn.poll(timeout):
                if not self._proc.is_alive():
                    raise RuntimeError(f"the evaluation worker (eval.background=true) exited with code "
                                       f"{self._proc.exitcode} without a result; set eval.background=false "
                                       "to evaluate in the trainer's process")
                return None
            kind, payload = self._conn.recv()
            if kind == "error":
                raise RuntimeError("the evaluation worker (eval.background=true) failed:\n" + payload)
            if kind == "ready":
                self._ready = True
                continue
            done, self.pending = self.pending, None
            return payload, done
        return None

    def close(self) -> None:
        """Stop the worker: at once if it is still starting (a short run does not wait for its
        imports), else after it reads the stop message."""
        try:
            self.ready()
        except (RuntimeError, EOFError, OSError):    # it failed or died: nothing to wait for
            pass
        if self._ready:
            try:
                self._conn.send(None)
            except (BrokenPipeError, OSError):
                pass
            self._proc.join(timeout=10)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(timeout=5)
        self._conn.close()
