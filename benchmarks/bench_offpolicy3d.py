"""Gradient updates per second of the Stage 3 off-policy learners (the ``fast3d`` profile's
per-algorithm block: [128, 128] actor, [256, 256] LayerNorm critics (SAC: [128, 128] without
LayerNorm) that see the privileged state, observation normalization, 3-step returns, batch 256),
by torch thread count, with variants of the recipe. The trainer's learner
(:class:`quad_mj.rl.updates.OffPolicyLearner`) on a replay buffer of 100k random transitions; the
variants in interleaved rounds, the median of three reported.

    .venv/bin/python benchmarks/bench_offpolicy3d.py                    # every variant, 1 and 2 threads
    .venv/bin/python benchmarks/bench_offpolicy3d.py td3,sac 1,2
"""

from __future__ import annotations

import statistics
import sys
import time

import torch

from quad_mj.rl.agents import make_agent
from quad_mj.rl.config import load_config, train_task
from reference_learners import stage3_replay
from quad_mj.rl.updates import OffPolicyLearner

VARIANTS = {
    "ddpg": ["algo=ddpg"],
    "td3": ["algo=td3"],
    "sac": ["algo=sac"],
    "td3 policy_delay 1": ["algo=td3", "algo.policy_delay=1"],
    "td3 critics 128x128": ["algo=td3", "network.critic_hidden_sizes=[128,128]"],
    "ddpg critics 128x128": ["algo=ddpg", "network.critic_hidden_sizes=[128,128]"],
    "sac critics 128x128 LayerNorm": ["algo=sac", "network.critic_layer_norm=true"],
    "td3 batch 1024": ["algo=td3", "optim.batch_size=1024"],
    "ddpg critics 128x128 no LayerNorm": ["algo=ddpg", "network.critic_hidden_sizes=[128,128]", "network.critic_layer_norm=false"],
    "sac critics 256x256 LayerNorm": ["algo=sac", "network.critic_hidden_sizes=[256,256]", "network.critic_layer_norm=true"],
}
UPDATES_PER_CALL = 32


def main(argv: list[str]) -> int:
    names = argv[0].split(",") if argv else list(VARIANTS)
    threads = [int(t) for t in argv[1].split(",")] if len(argv) > 1 else [1, 2]
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        raise SystemExit(f"unknown variant(s) {unknown}; known: {', '.join(VARIANTS)}")
    learners = {}
    for name in names:
        cfg = load_config([*VARIANTS[name], "task=goal3d", "profile=fast3d"])
        task = train_task(cfg)
        agent = make_agent(cfg.algo.name, task.observation_dim, task.action_dim, cfg)
        learners[name] = (OffPolicyLearner(agent, cfg), stage3_replay(task.observation_dim, task.action_dim, n_steps=int(cfg.optim.n_steps)),
                          int(cfg.optim.batch_size))
    rates: dict[tuple[str, int], list[float]] = {}
    for t in threads:
        torch.set_num_threads(t)
        for learner, buffer, _ in learners.values():
            learner.sample_and_update(buffer, 8)          # warm-up
        for _ in range(3):
            for name, (learner, buffer, _) in learners.items():
                start = time.perf_counter()
                learner.sample_and_update(buffer, UPDATES_PER_CALL)
                rates.setdefault((name, t), []).append(UPDATES_PER_CALL / (time.perf_counter() - start))
    print("| variant | threads | updates/s | samples/s | vs 1 thread |")
    print("|---|---:|---:|---:|---:|")
    for (name, t), v in rates.items():
        rate, one = statistics.median(v), statistics.median(rates.get((name, 1), v))
        print(f"| {name} | {t} | {rate:.1f} | {rate * learners[name][2]:,.0f} | {rate / one:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
