"""Which plant draws a policy's torque bound cannot hold level: the steady roll, pitch and yaw
torque each drawn plant needs with the nominal mixer (:func:`quad_mj.tasks.sim2real.holding_command`:
a centre-of-mass offset and a rotor mismatch), as a share of the task's torque scale, over the
held-out robustness suite's 100 draws and over 20000 draws of the sim2real preset.

    python benchmarks/holding_torque.py                  # against the recipe's bound [1.0, 0.8, 0.8, 0.3]
    python benchmarks/holding_torque.py 1.0,0.4,0.4,0.3  # another network.action_limit
    python benchmarks/holding_torque.py RUN_DIR          # a run's bound and its suite's crashes

A drone whose share exceeds the bound on an axis cannot be held level by any policy with that
bound; one just below it has no torque left to turn with.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from quad_mj.sim.airframe import Airframe
from quad_mj.envs.conditions import plant_draw_of
from quad_mj.envs.core import QuadTaskCore
from quad_mj.rl.evaluate import ROBUST_SEED
from quad_mj.tasks.sim2real import ROBUST_SUITE, SIM2REAL_PLANT, torque_share_to_hold
from quad_mj.tasks.task import get_task

RECIPE_BOUND = (1.0, 0.8, 0.8, 0.3)
"""``network.action_limit`` of experiments/recipes/robust3d_ramp.sh."""


def suite_draws() -> list[dict]:
    """The robustness suite's 100 plant draws, as its flights get them (the core of seed ROBUST_SEED)."""
    core = QuadTaskCore(get_task("goal3d").with_options(sim2real=ROBUST_SUITE), 100, seed=ROBUST_SEED)
    core.reset()
    return [plant_draw_of(row) for row in core.conditions.plant_state]


def main(argv: list[str]) -> int:
    run = Path(argv[0]) if argv and Path(argv[0]).is_dir() else None
    if run is not None:
        bound = np.asarray(OmegaConf.load(run / "config.yaml").network.action_limit, dtype=float)
    else:
        bound = np.array([float(v) for v in argv[0].split(",")] if argv else RECIPE_BOUND)
    task, frame = get_task("goal3d"), Airframe()
    suite = torque_share_to_hold(frame, suite_draws(), task.tau_scale)
    rng = np.random.default_rng(0)
    preset = torque_share_to_hold(frame, [SIM2REAL_PLANT.sample(rng) for _ in range(20000)], task.tau_scale)
    for name, share in (("suite (100 draws)", suite), ("preset (20000 draws)", preset)):
        print(f"{name}: share of the torque scale needed to hold level, quantiles 50/90/99/100 %")
        for axis, label in enumerate(("roll", "pitch", "yaw")):
            q = np.quantile(share[:, axis], [0.5, 0.9, 0.99, 1.0])
            print(f"  {label:5s} {'  '.join(f'{v:.3f}' for v in q)}   beyond the bound {bound[axis + 1]:g}: "
                  f"{(share[:, axis] > bound[axis + 1]).mean():.1%}")
    order = np.argsort(-(suite / bound[1:]).max(1))
    crashed = None
    if run is not None:
        episodes = json.loads((run / "robust_suite" / "metrics.json").read_text())["episodes"]
        crashed = [e["crashed"] for e in episodes]
    print("suite draws nearest their bound (need / bound, per axis)" + (f", {run}: crashed?" if run else ""))
    for k in order[:8]:
        print(f"  draw {k:2d}: {'  '.join(f'{v:.2f}' for v in suite[k] / bound[1:])}"
              + (f"   {'crashed' if crashed[k] else '-'}" if crashed else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
