"""Throughput of the physics core next to raw MuJoCo on the same model, in the same run.

    .venv/bin/python benchmarks/bench_physics.py [--quick]

Two tables (markdown):

1. one drone: ``Simulator.step_rpm`` (and with a ``state()`` read per step) against
   ``mujoco.mj_step`` on ``sim.model`` with a fresh MjData, once as a Python loop (one call per
   physics step) and once as ``mj_step(m, d, nstep=K)`` (the loop in C);
2. N drones: ``BatchSimulator.step_rpm`` at N = 1, 64, 256, 1024 against
   ``mujoco.batch.Batch(model, N, nthread).step()`` on the same model and thread count.

One control step is Ts = 5 ms = one physics step at the default 5 ms Euler, so steps/s compare
directly. Every row: warm-up, then ``repeats`` timed blocks taken round-robin over all rows, and
the median. Ratios are to the raw MuJoCo ceiling of the same table; absolute numbers move with
the machine (on the 2-core dev VM by up to ~40 % from run to run for the threaded batches).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from typing import Callable

import mujoco
import numpy as np
from mujoco import batch as mj_batch

from quad_mj.sim.airframe import Airframe
from quad_mj.sim.physics import BatchSimulator, Simulator


def timed(fn: Callable[[], None], per_call: int):
    """A (run, steps-per-call) pair: calling run() once does per_call steps."""
    return fn, per_call


def measure(rows: dict[str, tuple[Callable[[], None], int]], repeats: int, seconds: float
            ) -> dict[str, float]:
    """Median steps/s of each row; blocks sized to ``seconds``, round-robin over the rows."""
    plan = {}
    for name, (fn, per_call) in rows.items():
        t0 = time.perf_counter()
        k = 0
        while k < 5 or time.perf_counter() - t0 < 0.1:           # warm-up and calibration
            fn()
            k += 1
        calls = max(1, int(seconds / ((time.perf_counter() - t0) / k)))
        plan[name] = (fn, per_call, calls, [])
    for _ in range(repeats):
        for fn, per_call, calls, rates in plan.values():
            t0 = time.perf_counter()
            for _ in range(calls):
                fn()
            rates.append(calls * per_call / (time.perf_counter() - t0))
    return {name: statistics.median(p[3]) for name, p in plan.items()}


def single_drone(af: Airframe, repeats: int, seconds: float) -> str:
    rows = {}
    rng = np.random.default_rng(0)
    cmd = af.hover_rpm * (1.0 + 0.001 * rng.standard_normal(4))
    sims = {}
    for motor_model in ("rpm", "thrust"):
        sim = Simulator(af, motor_model=motor_model)
        sim.reset()
        sims[motor_model] = sim

        def step(sim=sim):
            sim.step_rpm(cmd)

        def step_and_read(sim=sim):
            sim.step_rpm(cmd)
            sim.state()

        rows[f"Simulator.step_rpm, motor_model='{motor_model}'"] = timed(step, 1)
        rows[f"Simulator.step_rpm + state(), motor_model='{motor_model}'"] = timed(step_and_read, 1)
    model = sims["rpm"].model
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mj_step = mujoco.mj_step

    def raw_loop(n=100):
        for _ in range(n):
            mj_step(model, data)

    def raw_nstep(n=1000):
        mj_step(model, data, n)

    rows["raw mujoco.mj_step, Python loop"] = timed(raw_loop, 100)
    rows["raw mujoco.mj_step(m, d, nstep=1000), loop in C"] = timed(raw_nstep, 1000)

    rates = measure(rows, repeats, seconds)
    base = rates["raw mujoco.mj_step, Python loop"]
    ceiling = rates["raw mujoco.mj_step(m, d, nstep=1000), loop in C"]
    lines = ["| one drone, 5 ms Euler | steps/s | vs raw Python loop | vs mj_step nstep (C) |",
             "|---|---:|---:|---:|"]
    for name, r in rates.items():
        lines.append(f"| {name} | {r:,.0f} | {r / base:.3f} | {r / ceiling:.3f} |")
    return "\n".join(lines)


def batched(af: Airframe, sizes, repeats: int, seconds: float) -> str:
    rows = {}
    meta = {}
    rng = np.random.default_rng(0)
    for n in sizes:
        sim = BatchSimulator(af, n)
        cmd = af.hover_rpm * (1.0 + 0.001 * rng.standard_normal((n, 4)))
        nthread = getattr(sim.batch, "nthread", 1)     # one drone: a plain MjData, stepped in this thread
        raw = mj_batch.Batch(sim.model, n, nthread=nthread)
        raw.reset(None, keyframe=0)                              # hover: act = ctrl = m g / 4

        def step(sim=sim, cmd=cmd):
            sim.step_rpm(cmd)

        def raw_step(raw=raw):
            raw.step()

        rows[("sim", n)] = timed(step, n)
        rows[("raw", n)] = timed(raw_step, n)
        meta[n] = nthread
    rates = measure(rows, repeats, seconds)
    lines = ["| N drones | nthread | BatchSimulator.step_rpm drone-steps/s | "
             "mujoco.batch.Batch.step drone-steps/s | ratio |", "|---:|---:|---:|---:|---:|"]
    for n in sizes:
        s, r = rates[("sim", n)], rates[("raw", n)]
        lines.append(f"| {n} | {meta[n] or os.cpu_count()} | {s:,.0f} | {r:,.0f} | {s / r:.3f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="shorter timed blocks")
    args = parser.parse_args()
    repeats, seconds = (3, 0.1) if args.quick else (7, 0.4)
    af = Airframe()
    print(f"# quad_mj physics throughput (mujoco {mujoco.__version__}, {os.cpu_count()} CPUs, "
          f"median of {repeats})\n")
    print(single_drone(af, repeats, seconds))
    print()
    print(batched(af, (1, 64, 256, 1024), repeats, seconds))


if __name__ == "__main__":
    main()
