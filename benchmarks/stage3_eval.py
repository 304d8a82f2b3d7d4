"""Stage 3 (goal3d) criterion: reach and hold 100 random goals, next to the baseline controller.

    python benchmarks/stage3_eval.py RUN_DIR [--episodes 100] [--seed 1000] [--json out.json] [--plot out.png]

The run's best policy (and the cascaded controller, on the same starts and goals) flies
``episodes`` (start, goal) pairs drawn from the task's samplers for ``seed`` (1000 by default:
no training run uses it; a run of seed s draws its training episodes for s and its evaluations
for 12345). A goal is reached and held when the
drone is within 0.10 m of it for the whole last second of the 10 s flight; a crash is any
out-of-bounds or diverged state. The criterion: >= 90 % reached and held, no crash.
``--plot`` draws every flight's distance to its goal over time (agent and controller) and the
top view of the first flights.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from quad_mj.eval.control import CascadedController
from quad_mj.eval.evaluation import goal_reaching
from quad_mj.rl import checkpoint as ckpt


def summarize(name: str, result: dict) -> str:
    distances = [np.linalg.norm(f["goal"] - f["position"][0]) for f in result["flights"]]
    return (f"| {name} | {result['success_rate']:.0%} | {result['crash_rate']:.0%} | "
            f"{result['final_error_median']:.3f} | {result['final_error_max']:.3f} | "
            f"{np.median(distances):.2f} / {np.max(distances):.2f} |")


def plot_flights(agent: dict, baseline: dict, out: Path, title: str, radius: float = 0.10,
                 top_view: int = 12) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, top) = plt.subplots(1, 2, figsize=(12.0, 5.0), constrained_layout=True,
                                  gridspec_kw={"width_ratios": [1.4, 1.0]})
    for result, color, name in ((baseline, "tab:orange", "cascaded controller"), (agent, "tab:blue", "agent")):
        for i, f in enumerate(result["flights"]):
            d = np.linalg.norm(f["position"] - f["goal"], axis=1)
            ax.plot(f["time"], np.maximum(d, 1e-4), color=color, lw=0.6, alpha=0.35,
                    label=f"{name}: {result['success_rate']:.0%} held" if i == 0 else None)
    ax.axhline(radius, color="k", ls="--", lw=1.0, label=f"goal ball {radius:g} m")
    ax.axvspan(agent["flights"][0]["time"][-1] - 1.0, agent["flights"][0]["time"][-1], color="0.85",
               zorder=0, label="last second (must stay inside)")
    ax.set_yscale("log")
    ax.set_ylim(1e-4, 10)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("distance to goal (m)")
    ax.set_title(f"{len(agent['flights'])} random goals")
    ax.legend(loc="lower left", fontsize=8)
    ax.grid(alpha=0.3)
    for i, (fa, fb) in enumerate(zip(agent["flights"][:top_view], baseline["flights"][:top_view])):
        top.plot(fb["position"][:, 0], fb["position"][:, 1], color="tab:orange", lw=1.0, alpha=0.8,
                 label="controller" if i == 0 else None)
        top.plot(fa["position"][:, 0], fa["position"][:, 1], color="tab:blue", lw=1.0,
                 label="agent" if i == 0 else None)
        top.plot(*fa["position"][0, :2], "k.", ms=4, label="start" if i == 0 else None)
        top.plot(*fa["goal"][:2], "r*", ms=8, label="goal" if i == 0 else None)
    top.set_aspect("equal")
    top.set_xlabel("X (m)")
    top.set_ylabel("Y (m)")
    top.set_title(f"top view, first {top_view} flights")
    top.legend(loc="best", fontsize=8)
    top.grid(alpha=0.3)
    fig.suptitle(title)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=1000)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--plot", type=Path, default=None, help="write a figure of the flights")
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
    if args.plot:
        path = plot_flights(agent, baseline, args.plot, f"goal3d, best policy of {args.run.name} "
                            f"(found after {best.get('wall_time', float('nan')):.0f} s of training), seed {args.seed}",
                            task.goal_radius)
        print(f"wrote {path}")
    return out


if __name__ == "__main__":
    main()
