"""One cell of the algorithm x stage matrix: the stage criterion of a finished run, on held-out seeds.

    python benchmarks/matrix_cell.py RUN_DIR [--seed 777]

Writes RUN_DIR/criterion.json. The run's best policy (best_policy.pt) is checked on what no
training run draws (training seeds are 0-4, in-training evaluations use 12345):

* Stage 1 (hover): 5 rollouts of seed 777 all end within 0.05 m of the goal, no crash;
* Stage 2 (pitch): the Table II flight from (0, 0, 0) beats the paper's final error (0.054 m),
  time to 0.10 m (13.305 s) and 3D RMSE (0.562 m) (a fixed start: the same for every run);
* Stage 3 (goal3d): >= 90 % of 100 goals of seed 777 reached and held, no crash.

Time and decisions to the criterion are the training's own (``solved_at`` of summary.json:
the first in-training evaluation that met it), counted only when the held-out check passes.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

from quad_mj.eval.evaluation import beats_table2, fly, goal_reaching, nominal_pitch_flight
from quad_mj.rl.checkpoint import load_policy, run_airframe, run_config, run_task

STAGES = {"hover": 1, "pitch": 2, "goal3d": 3}


def check(run: Path, seed: int = 777) -> dict:
    cfg = run_config(run)
    task = run_task(run)
    policy = load_policy(run, task)
    airframe = run_airframe(run)
    stage = STAGES[cfg["task"]]
    if stage == 1:
        flights = fly(policy, task, 5, seed=seed, airframe=airframe)
        final = np.array([np.linalg.norm(f["position"][-1] - f["goal"]) for f in flights])
        crashed = any(f["crashed"] for f in flights)
        held_out = {"final_errors": final.tolist(), "crashed": crashed}
        met = bool((final < 0.05).all() and not crashed)
    elif stage == 2:
        metrics = nominal_pitch_flight(policy, task)
        final = np.array([metrics["final_error"]])
        verdict = beats_table2(metrics)
        held_out = {"final_error": metrics["final_error"], "t_reach_0_10": metrics["t_reach_0_10"],
                    "rmse_3d": metrics["rmse_3d"], "beats": verdict}
        met = bool(verdict["all"])
    else:
        result = goal_reaching(policy, task, 100, seed=seed)
        final = np.array([np.linalg.norm(f["position"][-1] - f["goal"]) for f in result["flights"]])
        held_out = {k: result[k] for k in ("success_rate", "crash_rate", "final_error_median", "final_error_max")}
        met = bool(result["success_rate"] >= 0.9 and result["crash_rate"] == 0)
    summary = json.loads((run / "summary.json").read_text())
    solved = summary.get("solved_at") if met else None
    out = {"algo": cfg["algo"]["name"], "task": cfg["task"], "stage": stage, "seed": cfg["seed"],
           "held_out_seed": seed if stage != 2 else None, "met": met, "held_out": held_out,
           "time_to_criterion_s": solved["wall_time"] if solved else None,
           "decisions_to_criterion": solved["env_steps"] if solved else None,
           "trained_s": summary["wall_time"], "stop_reason": summary["stop_reason"],
           "final_error_median": float(np.median(final)), "final_error_max": float(final.max()),
           "load_average": summary.get("load_average"), "load_at_check": list(os.getloadavg())}
    (run / "criterion.json").write_text(json.dumps(out, indent=2))
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--seed", type=int, default=777)
    args = parser.parse_args()
    out = check(args.run, args.seed)
    print(f"{args.run}: stage {out['stage']} {out['algo']} seed {out['seed']}: criterion "
          f"{'met' if out['met'] else 'NOT met'}; time to it {out['time_to_criterion_s']} s; "
          f"final error median {out['final_error_median']:.3f} m")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
