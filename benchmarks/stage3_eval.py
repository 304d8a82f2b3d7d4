"""Stage 3 (goal3d) criterion: reach and hold 100 random goals, next to the baseline controller.

    python benchmarks/stage3_eval.py RUN_DIR [--episodes 100] [--seed 1] [--json out.json]

The run's best policy (and the cascaded controller, on the same starts and goals) flies
``episodes`` (start, goal) pairs drawn from the task's samplers for ``seed`` (1 by default;
training used seed 0 and its evaluations seed 12345). A goal is reached and held when the
drone is within 0.10 m of it for the whole last second of the 10 s flight; a crash is any
out-of-bounds or diverged state. The criterion: >= 90 % reached and held, no crash.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from quad_mj.control import CascadedController
from quad_mj.evaluation import goal_reaching
from quad_mj.rl import checkpoint as ckpt


def summarize(name: str, result: dict) -> str:
    distances = [np.linalg.norm(f["goal"] - f["position"][0]) for f in result["flights"]]
    return (f"| {name} | {result['success_rate']:.0%} | {result['crash_rate']:.0%} | "
            f"{result['final_error_median']:.3f} | {result['final_error_max']:.3f} | "
            f"{np.median(distances):.2f} / {np.max(distances):.2f} |")


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    task = ckpt.run_task(args.run)
    agent = goal_reaching(ckpt.load_policy(args.run, task), task, args.episodes, seed=args.seed)
    baseline = goal_reaching(CascadedController(task), task, args.episodes, seed=args.seed)
    best = ckpt.safe_torch_load(args.run / ckpt.BEST_POLICY)["evaluation"]
    print(f"{args.episodes} goals of task {task.name!r}, seed {args.seed}; best policy of {args.run} "
          f"(found after {best.get('wall_time', float('nan')):.0f} s, {best.get('env_steps', 0):,} decisions)\n")
    print("| policy | reached and held | crashed | final error median (m) | max (m) | "
          "start-goal distance median / max (m) |")
    print("|---|---:|---:|---:|---:|---:|")
    print(summarize("agent", agent))
    print(summarize("cascaded controller", baseline))
    met = agent["success_rate"] >= 0.9 and agent["crash_rate"] == 0.0
    print(f"\ncriterion (>= 90 % reached and held, no crash): {'MET' if met else 'not met'}")
    out = {"run": str(args.run), "criterion_met": met,
           **{f"agent_{k}": v for k, v in agent.items() if k != "flights"},
           **{f"baseline_{k}": v for k, v in baseline.items() if k != "flights"}}
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main()
