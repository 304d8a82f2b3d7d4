"""A trained policy flown on the robustness suite at other decision rates than its own, and how
much its thrust command chatters (docs/sim2real.md, "The decision rate and the motor noise").

    python benchmarks/decision_rate.py RUN_DIR [REPEATS=10,5,2]

Per decision length (``env.action_repeat`` x 5 ms), on the suite's 100 draws: goals held, crashed
and the median final error, in full and with the motor noise switched off; and the chatter, the
median over the held flights of the mean |change| of the thrust output from one decision to the
next over the last second. The policy is the run's best, not retrained: what changes is only how
often it is asked.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np

from quad_mj.eval.evaluation import fly
from quad_mj.rl.checkpoint import load_policy, run_airframe, run_task
from quad_mj.rl.evaluate import ROBUST_SEED
from quad_mj.tasks.sim2real import ROBUST_SUITE
from robust_ablation import LAST_SECOND, suite_row      # the sibling benchmark's suite summary


def thrust_chatter(flights: list[dict], repeat: int) -> float:
    """Median over the held flights of the mean |a_T(k+1) - a_T(k)| per decision, last second."""
    held = [f for f in flights if f["success"]]
    if not held:
        return float("nan")
    return float(np.median([np.abs(np.diff(f["action"][-LAST_SECOND:, 0])).sum() / (LAST_SECOND / repeat)
                            for f in held]))


def main(argv: list[str]) -> int:
    if not argv or not Path(argv[0]).is_dir():
        print(__doc__)
        return 2
    run = argv[0]
    repeats = [int(r) for r in (argv[1] if len(argv) > 1 else "10,5,2").split(",")]
    base = run_task(run, "goal3d")
    print(f"{run}: robustness suite, seed {ROBUST_SEED}, 100 flights per row; trained at "
          f"{base.action_repeat * 5} ms decisions")
    print(f"{'decision':>8s} {'conditions':18s} {'held':>5s} {'crashed':>7s} {'final':>7s} {'chatter':>7s}")
    for repeat in repeats:
        for name, conditions in (("the suite", ROBUST_SUITE),
                                 ("no motor noise", dataclasses.replace(ROBUST_SUITE, motor_noise=0.0))):
            task = base.with_options(sim2real=conditions, action_repeat=repeat)
            flights = fly(load_policy(run, task), task, 100, seed=ROBUST_SEED, airframe=run_airframe(run))
            r = suite_row(flights)
            print(f"{repeat * 5:6d}ms {name:18s} {r['held']:5.0%} {r['crashed']:7.0%} {r['final']:7.3f} "
                  f"{thrust_chatter(flights, repeat):7.2f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
