"""How much a trained actor uses its position-error integral, and where its suite offsets lie
(docs/sim2real.md, "What still costs the goals").

    python benchmarks/integral_use.py RUN [RUN ...]

For each run whose observation holds ``error_integral``: the finite-difference answer of the
deterministic actor, at the all-zero observation, to each axis of the position error and of its
integral, and their ratio on the channel that acts on that axis (thrust for z, pitch torque for x,
roll torque for y): the integral gain [1/s] the actor uses, which ``train.init_integral_gain``
starts at k. With ``RUN/robust_suite/metrics.json``, also the median |final error| per axis over
the flights that did not crash.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from quad_mj.rl.checkpoint import load_policy, run_task, spans

AXIS_CHANNEL = {0: 2, 1: 1, 2: 0}
"""Position axis -> the action channel that moves the drone along it (thrust, roll, pitch, yaw)."""
STEP = 0.02


def integral_gains(policy, layout) -> np.ndarray:
    """(3,) the actor's integral-to-error answer ratio on each axis's channel [1/s]."""
    columns = spans(layout)
    if "error_integral" not in columns:
        raise SystemExit("integral_use: this run does not observe env.error_integral")
    zero = np.zeros((1, layout.size))
    base = policy(zero)[0]

    def answer(name: str, axis: int) -> np.ndarray:
        nudged = zero.copy()
        nudged[0, columns[name][axis]] = STEP
        return (policy(nudged)[0] - base) / STEP

    return np.array([answer("error_integral", a)[AXIS_CHANNEL[a]] / answer("position_error", a)[AXIS_CHANNEL[a]]
                     for a in range(3)])


def suite_offsets(run: Path) -> np.ndarray | None:
    """(3,) median |final position - goal| per axis [m] over the suite's flights that did not crash."""
    path = run / "robust_suite" / "metrics.json"
    if not path.exists():
        return None
    flights = [f for f in json.loads(path.read_text())["episodes"] if not f["crashed"]]
    error = np.array([np.subtract(f["final_position"], f["goal"]) for f in flights])
    return np.median(np.abs(error), axis=0)


def main(argv: list[str]) -> int:
    if not argv:
        raise SystemExit(__doc__)
    print("| run | integral gain used x / y / z [1/s] | suite median abs final error x / y / z |")
    print("|---|---|---|")
    for name in argv:
        run = Path(name)
        task = run_task(run)
        gains = integral_gains(load_policy(run, task), task.observation_layout)
        offsets = suite_offsets(run)
        where = " / ".join(f"{100 * v:.1f}" for v in offsets) + " cm" if offsets is not None else "no suite"
        print(f"| {run} | {' / '.join(f'{g:.2f}' for g in gains)} | {where} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
