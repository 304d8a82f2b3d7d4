"""The speed levers of the off-policy learners, one at a time: what each of the learner's
speed-ups gives (taken out one by one), what ``torch.compile``, bfloat16 hidden layers
(``optim.autocast=bf16``) and a second thread add, and how far each is from the update's FLOP
limit (at the float32 matmul rate).

    python benchmarks/bench_levers.py                                  # ddpg, td3, sac; ~4 min on 2 cores
    python benchmarks/bench_levers.py --algos td3 --no-compile
    python benchmarks/bench_levers.py --json docs/results/learner_levers.json --machine "2-core x86_64, nothing else running"
    python benchmarks/bench_levers.py --profile fast --json docs/results/learner_levers_fast.json   # Stage 1's 64x64

Each learner is :class:`quad_mj.rl.updates.OffPolicyLearner` with the ``fast3d`` profile's
per-algorithm block (``quad-mj train algo=A task=goal3d profile=fast3d``; ``--profile fast``: Stage 1's
64x64 networks, ``task=hover profile=fast``) on 100k random
transitions (:func:`reference_learners.stage3_replay`). The variants of one algorithm run in
interleaved rounds (A, B, C, A, B, C, ...), the median of ``--rounds`` reported, each against the
learner as the trainer runs it (``ratio``) and against its FLOP limit (``x_limit``: the time of an
update over the time its matmul FLOPs take at the measured rate of a matmul of its batch and
widest layer, :func:`reference_learners.flop_limit`). Threads: every row runs at ``--threads``
(default 1) but the ``2 threads`` row. ``+ torch.compile`` reports its warm-up (compiling, cold
or from Inductor's on-disk cache) separately: its rate is after it.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import shlex
import statistics
import sys
import time

import torch
from torchrl import torchrl_logger

from quad_mj.rl.agents import make_agent
from quad_mj.rl.config import load_config, train_task
from quad_mj.rl.updates import OffPolicyLearner
from reference_learners import widest_layer, flop_limit, stage3_replay

VARIANTS = {
    "as the trainer runs it": ([], {}),
    "- fused Adam (DirectAdam with it)": (["optim.fused_adam=false"], {}),
    "- batched replay sampling": ([], {"batched_sampling": False}),
    "- foreach target update": ([], {"foreach_targets": False}),
    "- DirectAdam (backward, each opt.step)": ([], {"direct_adam": False}),
    "TorchRL's loss modules (vmap twin critics)": (["optim.learner=torchrl"], {}),
    "+ torch.compile (Inductor)": (["optim.compile=true"], {}),
    "+ bfloat16 hidden layers (optim.autocast=bf16)": (["optim.autocast=bf16"], {}),
    "2 threads": ([], {}),
}
"""name -> (config overrides, OffPolicyLearner options) over the algorithm's recipe."""
PROFILES = {"fast3d": "goal3d", "fast": "hover"}
"""--profile -> its task: fast3d's Stage 3 per-algorithm block, or Stage 1's 64x64 networks."""
UPDATES_PER_CALL = 32


def build(algo: str, overrides, options, profile: str = "fast3d"):
    cfg = load_config([f"algo={algo}", f"task={PROFILES[profile]}", f"profile={profile}", *overrides])
    task = train_task(cfg)
    agent = make_agent(algo, task.observation_dim, task.action_dim, cfg)
    learner = OffPolicyLearner(agent, cfg, **options)
    return cfg, learner, stage3_replay(task.observation_dim, task.action_dim, n_steps=int(cfg.optim.n_steps))


def measure(algo: str, names, rounds: int, threads: int, profile: str = "fast3d") -> list[dict]:
    built, warm = {}, {}
    for name in names:
        overrides, options = VARIANTS[name]
        try:
            built[name] = build(algo, overrides, options, profile)
        except ValueError as err:          # e.g. TD3's asymmetric critic needs the native learner
            print(f"  {algo}: {name}: not measured ({err})", flush=True)
            continue
        torch.set_num_threads(2 if name == "2 threads" else threads)
        cfg, learner, buffer = built[name]
        t = time.perf_counter()
        learner.sample_and_update(buffer, 8)
        warm[name] = time.perf_counter() - t
    rates: dict[str, list[float]] = {n: [] for n in built}
    for _ in range(rounds):
        for name, (_, learner, buffer) in built.items():
            torch.set_num_threads(2 if name == "2 threads" else threads)
            t = time.perf_counter()
            learner.sample_and_update(buffer, UPDATES_PER_CALL)
            rates[name].append(UPDATES_PER_CALL / (time.perf_counter() - t))
    torch.set_num_threads(threads)
    # the same networks and batch in every row: the FLOPs of the trainer's learner (FlopCounterMode
    # cannot trace TorchRL's TensorDict modules), the matmul rate at each row's thread count
    cfg, learner, buffer = built[names[0]]
    limit_of = {}
    for t in sorted({threads, 2}):
        torch.set_num_threads(t)
        limit_of[t] = flop_limit(lambda: learner.sample_and_update(buffer, 2), 2, int(cfg.optim.batch_size),
                                 widest_layer(cfg), min_s=0.3)
    torch.set_num_threads(threads)
    limits = {name: limit_of[2 if name == "2 threads" else threads] for name in built}
    base = statistics.median(rates[names[0]])
    rows = []
    for name in built:
        rate = statistics.median(rates[name])
        us = 1e6 / rate
        rows.append({"algo": algo, "profile": profile, "variant": name, "threads": 2 if name == "2 threads" else threads,
                     "updates_per_s": round(rate, 1), "us_per_update": round(us), "ratio": round(rate / base, 3),
                     "mflop_per_update": round(limits[name]["mflop"], 1),
                     "matmul_gflops": round(limits[name]["matmul_gflops"], 1),
                     "x_limit": round(us / limits[name]["limit_us"], 2), "warm_up_s": round(warm[name], 1)})
        r = rows[-1]
        print(f"  {algo:<5} {name:<44} {rate:7.1f} updates/s  {us:7,.0f} us  x{r['ratio']:.2f}  "
              f"x{r['x_limit']:.1f} of the FLOP limit  (warm-up {warm[name]:.1f} s)", flush=True)
    return rows


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--algos", default="ddpg,td3,sac", help="comma-separated: ddpg, td3, sac (default all)")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds; the median is reported (default 3)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads of every row but '2 threads' (default 1)")
    ap.add_argument("--no-compile", action="store_true", help="leave out the torch.compile row (its warm-up is long)")
    ap.add_argument("--profile", default="fast3d", choices=sorted(PROFILES),
                    help="fast3d (default): the Stage 3 per-algorithm block; fast: Stage 1's 64x64 networks")
    ap.add_argument("--json", help="write the rows as a docs/results file")
    ap.add_argument("--machine", default=None, help="the machine and what else ran on it, for --json")
    a = ap.parse_args(argv)
    algos = a.algos.split(",")
    bad = [x for x in algos if x not in ("ddpg", "td3", "sac")]
    if bad:
        ap.error(f"unknown --algos {bad}: choose from ddpg, td3, sac")
    names = [n for n in VARIANTS if not (a.no_compile and "compile" in n)]
    torchrl_logger.setLevel(logging.WARNING)
    load = os.getloadavg()
    print(f"bench_levers: load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} at the start", flush=True)
    started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    rows = []
    for algo in algos:
        rows += measure(algo, names, a.rounds, a.threads, a.profile)
    if a.json:
        stage = "Stage 3" if a.profile == "fast3d" else "Stage 1"
        out = {"title": f"The {stage} off-policy learners' speed levers, one at a time, and their FLOP limit",
               "command": [("python benchmarks/bench_levers.py " + shlex.join(argv)).strip()],
               "seeds": None, "wall_time": None, "decisions": None,
               "machine": a.machine or f"{os.cpu_count()}-core {platform.machine()}",
               "date": started,
               "notes": [f"Each row: OffPolicyLearner with profile={a.profile} (task={PROFILES[a.profile]}) on 100k "
                         "random transitions, "
                         "interleaved rounds, the median reported; ratio: over the row 'as the trainer runs it'; "
                         "x_limit: the time of an update over its matmul FLOPs at the measured (float32) matmul "
                         "rate; the bfloat16 row multiplies faster than that rate, so its x_limit may be below 1.",
                         f"Load average {load[0]:.2f} at the start.",
                         "warm-up of '+ torch.compile': compiling, cold or from Inductor's on-disk cache "
                         "(cold: 10 s to 50 s, benchmarks/bench_updates.py --compile).",
                         "seeds, wall_time, decisions: a micro-benchmark on random replay data, no training run."],
               "data": {"rows": rows}}
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
            f.write("\n")
        print(f"wrote {a.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
