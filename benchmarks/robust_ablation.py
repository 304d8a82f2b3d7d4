"""Which sim-to-real condition costs a policy the most: the held-out robustness suite flown in
full and with one family of its conditions switched off at a time
(:func:`quad_mj.tasks.sim2real.leave_one_out`), the same 100 draws each time.

    python benchmarks/robust_ablation.py RUN_DIR            # a trained policy (its best_policy.pt)
    python benchmarks/robust_ablation.py pid_integral 0.5   # a built-in policy at alpha_T 0.5
    python benchmarks/robust_ablation.py RUN_DIR --alone    # one family on at a time instead

Per row: goals held, crashed, the median final error, and over the flights that did not crash
the median steady offset (the norm of the mean error over the last second) and the median
wander about that mean (RMS), which tell a bias the policy leaves from the jitter noise causes.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np

from quad_mj.eval.evaluation import BASELINE_NAMES, fly, make_policy
from quad_mj.rl.checkpoint import load_policy, run_airframe, run_task
from quad_mj.rl.evaluate import ROBUST_SEED
from quad_mj.tasks.sim2real import NOMINAL, ROBUST_SUITE, SensorModel, leave_one_out
from quad_mj.tasks.task import get_task

LAST_SECOND = 200   # control periods


def suite_row(flights: list[dict]) -> dict:
    flown = [f for f in flights if not f["crashed"]]
    tail = [f["position"][-LAST_SECOND:] - f["goal"] for f in flown]
    return {"held": np.mean([f["success"] for f in flights]), "crashed": np.mean([f["crashed"] for f in flights]),
            "final": np.median([np.linalg.norm(f["position"][-1] - f["goal"]) for f in flights]),
            "offset": np.median([np.linalg.norm(t.mean(0)) for t in tail]) if tail else float("nan"),
            "wander": np.median([np.sqrt(((t - t.mean(0)) ** 2).sum(1).mean()) for t in tail]) if tail else float("nan")}


def one_at_a_time(conditions) -> dict:
    """The nominal plant with one family of ``conditions`` on, by family name."""
    sensors = conditions.sensors
    return {"plant": dataclasses.replace(NOMINAL, plant=conditions.plant),
            "sensor noise": dataclasses.replace(NOMINAL, sensors=SensorModel(noise=sensors.noise)),
            "sensor bias": dataclasses.replace(NOMINAL, sensors=SensorModel(bias=sensors.bias)),
            "latencies": dataclasses.replace(NOMINAL, sensors=SensorModel(latency=sensors.latency),
                                             action_latency=conditions.action_latency),
            "motor noise": dataclasses.replace(NOMINAL, motor_noise=conditions.motor_noise,
                                               motor_noise_hold=conditions.motor_noise_hold),
            "wind": dataclasses.replace(NOMINAL, wind=conditions.wind)}


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__)
        return 2
    alone = "--alone" in argv
    argv = [a for a in argv if a != "--alone"]
    who = argv[0]
    builtin = who in BASELINE_NAMES or who == "pid_integral"
    if not builtin and not Path(who).is_dir():
        raise SystemExit(f"{who!r} is neither a run directory nor a built-in policy (pid, pid_integral)")
    base = get_task("goal3d") if builtin else run_task(who, "goal3d")
    airframe = None if builtin else run_airframe(who)          # a run flies its own airframe
    if builtin and len(argv) > 1:
        base = base.with_options(alpha_thrust=float(argv[1]))
    print(f"{who}: robustness suite, seed {ROBUST_SEED}, 100 flights per row")
    rows = one_at_a_time(ROBUST_SUITE) if alone else leave_one_out(ROBUST_SUITE)
    print(f"{'only on' if alone else 'switched off':16s} {'held':>5s} {'crashed':>7s} {'final':>7s} {'offset':>7s} {'wander':>7s}")
    for name, conditions in {("(all)" if alone else "(none)"): ROBUST_SUITE, **rows}.items():
        task = base.with_options(sim2real=conditions)
        policy, reset = make_policy(who, task) if builtin else (load_policy(who, task), None)
        r = suite_row(fly(policy, task, 100, seed=ROBUST_SEED, reset_policy=reset, airframe=airframe))
        print(f"{name:16s} {r['held']:5.0%} {r['crashed']:7.0%} {r['final']:7.3f} {r['offset']:7.3f} {r['wander']:7.3f}",
              flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
