"""Collection backends on this machine: env steps/s and updates/s of the training loop.

    .venv/bin/python benchmarks/bench_scaling.py                      # ~20 s per setting
    .venv/bin/python benchmarks/bench_scaling.py --seconds 60 --backends inprocess,multisync env.num_envs=64

Each setting runs the off-policy loop of ``quad-mj train`` (TD3 by default, the ``fast``
profile: 32 drones, 256 frames per batch, 16 updates of batch 256 per batch, 64x64 networks)
for ``--seconds`` after two untimed warm-up batches: collect a batch through
``quad_mj.rl.train.make_collector`` (the weights go to the workers before each batch), put it
in the replay buffer, do ``utd_ratio * frames`` gradient updates (none with ``--no-updates``:
collection only). Reported per setting:

* ``steps/s``: env steps collected per second of the whole loop (collection + updates);
* ``updates/s``: gradient updates per second of the whole loop;
* ``collect steps/s``: env steps per second spent waiting for the collector (for sync
  backends the collection alone; for ``multiasync`` the workers also step during the updates,
  so this is higher than the collection alone);
* ``ms/update``: wall time of one gradient update (it grows when workers compete for cores);
* ``setup s`` / ``shutdown s``: building the collector (worker start-up) and closing it;

and the ratios of ``steps/s`` and ``updates/s`` to ``inprocess``. Extra ``key=value`` arguments
override the config (as for ``quad-mj train``). Check ``uptime`` first: the numbers are only
meaningful on an otherwise idle machine.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import torch


def bench(backend: str, overrides: list[str], seconds: float, workers: int, updates_on: bool = True) -> dict:
    from torchrl.data import LazyTensorStorage, ReplayBuffer

    from quad_mj.rl.agents import make_agent
    from quad_mj.rl.collectors import make_collector
    from quad_mj.rl.config import load_config, train_task
    from quad_mj.rl.train_env import TrainEnvFactory
    from quad_mj.rl.updates import OffPolicyLearner

    torch.set_num_threads(max(1, int(os.environ.get("QUAD_MJ_TORCH_THREADS", 1))))   # as quad-mj train
    cfg = load_config(["profile=fast", "algo=td3", "task=hover", *overrides,
                       f"collector.backend={backend}", f"collector.workers={workers}"])
    torch.manual_seed(cfg.seed)
    task = train_task(cfg)
    agent = make_agent(cfg.algo.name, task.observation_dim, task.action_dim, cfg)
    learner = OffPolicyLearner(agent, cfg)
    buffer = ReplayBuffer(storage=LazyTensorStorage(int(cfg.replay.size)), batch_size=int(cfg.optim.batch_size))
    fpb = int(cfg.collector.frames_per_batch)

    t0 = time.perf_counter()
    collector = make_collector(cfg, TrainEnvFactory(cfg, task), agent.collector_policy, fpb, 0)
    iterator = iter(collector)
    for _ in range(2):                                   # warm-up: worker start, buffer > batch
        buffer.extend(next(iterator).reshape(-1))
    setup = time.perf_counter() - t0

    frames = updates = 0
    fractional, collect_time, update_time = 0.0, 0.0, 0.0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        t = time.perf_counter()
        data = next(iterator)
        collect_time += time.perf_counter() - t
        n = data.numel()
        frames += n
        buffer.extend(data.reshape(-1))
        fractional += cfg.optim.utd_ratio * n if updates_on else 0.0
        k, fractional = int(fractional), fractional - int(fractional)
        t = time.perf_counter()
        learner.sample_and_update(buffer, k)
        updates += k
        update_time += time.perf_counter() - t
    wall = time.perf_counter() - start
    t = time.perf_counter()
    collector.shutdown()
    shutdown = time.perf_counter() - t
    return {"backend": backend, "workers": 1 if backend == "inprocess" else workers,
            "drones": int(cfg.env.num_envs), "frames_per_batch": fpb, "seconds": round(wall, 1),
            "env_steps": frames, "updates": updates, "steps_per_s": frames / wall,
            "updates_per_s": updates / wall, "collect_steps_per_s": frames / max(collect_time, 1e-9),
            "ms_per_update": 1e3 * update_time / updates if updates else float("nan"),
            "setup_s": setup, "shutdown_s": shutdown}


def table(rows: list[dict]) -> str:
    base = next((r for r in rows if r["backend"] == "inprocess"), None)
    head = ("| backend | workers | steps/s | updates/s | collect steps/s | ms/update | steps/s ratio "
            "| updates/s ratio | setup s | shutdown s |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        ratio_s = f"{r['steps_per_s'] / base['steps_per_s']:.2f}" if base else "-"
        ratio_u = f"{r['updates_per_s'] / base['updates_per_s']:.2f}" if base and base["updates_per_s"] else "-"
        lines.append(f"| {r['backend']} | {r['workers']} | {r['steps_per_s']:,.0f} | {r['updates_per_s']:,.1f} | "
                     f"{r['collect_steps_per_s']:,.0f} | {r['ms_per_update']:.2f} | {ratio_s} | {ratio_u} | "
                     f"{r['setup_s']:.1f} | "
                     f"{r['shutdown_s']:.1f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=20.0, help="timed loop per setting (default 20)")
    parser.add_argument("--backends", default="inprocess,multisync,distributed",
                        help="comma-separated (inprocess,multisync,multiasync,distributed,ray)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--no-updates", action="store_true", help="collection only: no gradient updates")
    parser.add_argument("--json", default=None, help="also write the rows to this JSON file")
    parser.add_argument("overrides", nargs="*", help="config overrides key=value")
    args = parser.parse_args()
    torch.set_num_threads(max(1, int(os.environ.get("QUAD_MJ_TORCH_THREADS", 1))))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"bench_scaling: {os.cpu_count()} CPUs, load average {load:.2f} at start; "
          f"{args.seconds:.0f} s per setting; overrides {args.overrides or 'none'}")
    rows = []
    for backend in [b.strip() for b in args.backends.split(",") if b.strip()]:
        row = bench(backend, args.overrides, args.seconds, args.workers, updates_on=not args.no_updates)
        rows.append(row)
        print(f"  {backend}: {row['steps_per_s']:,.0f} steps/s, {row['updates_per_s']:,.1f} updates/s "
              f"({row['env_steps']} steps, {row['updates']} updates in {row['seconds']} s)", flush=True)
    load_end = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    r0 = rows[0]
    print(f"\n{r0['drones']} drones in all, {r0['frames_per_batch']} frames per batch"
          f"{', collection only' if args.no_updates else ''}; "
          f"load average {load:.2f} -> {load_end:.2f}\n")
    print(table(rows))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"load_start": load, "load_end": load_end, "rows": rows}, f, indent=2)


if __name__ == "__main__":
    main()
