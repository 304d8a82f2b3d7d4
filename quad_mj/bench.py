"""``quad-mj bench``: env steps/s of every front end, as ratios to MuJoCo's own stepping.

All rows are measured in one process and one run, on the same compiled model. The baseline of
a row with batch N is ``mujoco.rollout`` of N states on 2 threads, 1 step per call with the
state carried (what an RL loop must do), measured in the same run. Usage::

    quad-mj bench [min_s=1.0] [repeats=3] [sizes=1,64,256,1024] [out=bench.md]
"""

from __future__ import annotations

import os
import platform
import statistics
import time
from typing import Callable

import numpy as np


def measure(fn: Callable[[], None], steps_per_call: int, min_s: float, repeats: int) -> float:
    """Median env steps/s over ``repeats`` runs of at least ``min_s`` each, after a warm-up."""
    t_end = time.perf_counter() + min(0.3, min_s)
    while time.perf_counter() < t_end:
        fn()
    rates = []
    for _ in range(repeats):
        calls, t0 = 0, time.perf_counter()
        while True:
            fn()
            calls += 1
            dt = time.perf_counter() - t0
            if dt >= min_s:
                break
        rates.append(calls * steps_per_call / dt)
    return statistics.median(rates)


def _rollout_baseline(model, n: int, min_s: float, repeats: int) -> float:
    import mujoco
    from mujoco import rollout

    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    nstate = mujoco.mj_stateSize(model, spec)
    s0 = np.zeros(nstate)
    mujoco.mj_getState(model, data, s0, spec)
    state = np.tile(s0, (n, 1))
    out = np.zeros((n, 1, nstate))
    ctrl = np.full((n, 1, model.nu), model.key_ctrl[0, 0])
    with rollout.Rollout(nthread=2) as pool:
        models, datas = [model] * n, [mujoco.MjData(model) for _ in range(2)]

        def call():
            pool.rollout(models, datas, state, ctrl, nstep=1, state=out, skip_checks=True)
            state[:] = out[:, 0, :]
        return measure(call, n, min_s, repeats)


def run(min_s: float = 1.0, repeats: int = 3, sizes=(1, 64, 256, 1024)) -> list[dict]:
    import gymnasium as gym
    import mujoco
    import torch

    import quad_mj
    from quad_mj import suite
    from quad_mj.envs.gym_env import GYM_IDS, QuadVectorEnv

    torch.set_num_threads(1)
    rows: list[dict] = []
    model = quad_mj.Simulator().model
    baselines = {n: _rollout_baseline(model, n, min_s, repeats) for n in sorted(set(sizes) | {1})}

    def add(name, n, rate, note=""):
        rows.append({"what": name, "N": n, "steps_per_s": rate, "ratio": rate / baselines[n], "note": note})
        print(f"  {name:<55} N={n:<5} {rate:>12,.0f} steps/s  x{rate / baselines[n]:.2f}", flush=True)

    print("quad-mj bench (ratio = steps/s / mujoco.rollout at the same N, 2 threads, 1 step/call)")
    for n in sorted(baselines):
        add("mujoco.rollout, 2 threads, 1 step/call (baseline)", n, baselines[n])

    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    add("raw mj_step, loop in C (nstep=100)", 1,
        measure(lambda: mujoco.mj_step(model, data, 100), 100, min_s, repeats))
    mujoco.mj_resetDataKeyframe(model, data, 0)

    def py_loop():
        for _ in range(100):
            mujoco.mj_step(model, data)
    add("raw mj_step, Python loop", 1, measure(py_loop, 100, min_s, repeats))

    sim = quad_mj.Simulator()
    rpm = np.full(4, sim.airframe.hover_rpm)

    def sim_loop():
        for _ in range(100):
            sim.step_rpm(rpm)
    add("Simulator.step_rpm (RPM lag + gyro, 1 drone)", 1, measure(sim_loop, 100, min_s, repeats))

    env = suite.load("quadcopter", "goal3d", task_kwargs={"random": 0})
    env.reset()
    a = np.zeros(4)

    def dm_loop():
        for _ in range(100):
            if env.step(a).last():
                env.reset()
    add("dm_control env (goal3d)", 1, measure(dm_loop, 100, min_s, repeats))

    genv = gym.make(GYM_IDS["goal3d"])
    genv.reset(seed=0)
    ga = np.zeros(4, dtype=np.float32)

    def gym_loop():
        for _ in range(100):
            _, _, term, trunc, _ = genv.step(ga)
            if term or trunc:
                genv.reset()
    add("gymnasium env (goal3d, gym.make with wrappers)", 1, measure(gym_loop, 100, min_s, repeats))

    for n in sizes:
        venv = QuadVectorEnv("goal3d", n)
        venv.reset(seed=0)
        acts = np.random.default_rng(0).uniform(-0.1, 0.1, (n, 4))
        add("batched env (QuadVectorEnv, goal3d, autoreset)", n,
            measure(lambda: venv.step(acts), n, min_s, repeats))

    for n in sizes[-1:]:
        tenv = quad_mj.make_torchrl_env("goal3d", n, seed=0)
        td = tenv.reset()
        td["action"] = torch.zeros(n, 4)

        def torch_loop():
            nonlocal td
            out, td = tenv.step_and_maybe_reset(td)
            td["action"] = torch.zeros(n, 4)
        add("TorchRL env (step_and_maybe_reset)", n, measure(torch_loop, n, min_s, repeats))
    return rows


def to_markdown(rows: list[dict]) -> str:
    import mujoco

    head = [f"- date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; {platform.machine()}; "
            f"{os.cpu_count()} CPU cores; Python {platform.python_version()}; mujoco {mujoco.__version__}",
            "- ratio: steps/s divided by `mujoco.rollout` (2 threads, 1 step per call, state carried) "
            "at the same N, same model, same run", "",
            "| what | N | env steps/s | ratio |", "|---|---:|---:|---:|"]
    body = [f"| {r['what']} | {r['N']} | {r['steps_per_s']:,.0f} | {r['ratio']:.2f} |" for r in rows]
    return "\n".join(head + body) + "\n"


def main(args: list[str]) -> int:
    from quad_mj.cli import parse_overrides

    pairs, _ = parse_overrides(args)
    unknown = set(pairs) - {"min_s", "repeats", "sizes", "out"}
    if unknown:
        raise ValueError(f"unknown bench option(s) {sorted(unknown)}; use min_s=, repeats=, sizes=, out=")
    sizes = tuple(int(s) for s in pairs.get("sizes", "1,64,256,1024").split(","))
    rows = run(float(pairs.get("min_s", 1.0)), int(pairs.get("repeats", 3)), sizes)
    table = to_markdown(rows)
    print()
    print(table)
    if "out" in pairs:
        with open(pairs["out"], "w") as f:
            f.write(table)
        print(f"wrote {pairs['out']}")
    return 0
