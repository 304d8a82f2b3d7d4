"""Gradient updates per second: today's TorchRL path, a hand-written PyTorch update, the fast path.

    .venv/bin/python benchmarks/bench_updates.py                       # ~4 min, 1 torch thread
    .venv/bin/python benchmarks/bench_updates.py --threads 2 --algos td3,ppo --rounds 9
    .venv/bin/python benchmarks/bench_updates.py --compile all         # + every torch.compile variant (long)
    .venv/bin/python benchmarks/bench_updates.py --check               # fast path == today's, one update each

DDPG, TD3 and SAC run the ``fast_pitch`` recipe (64x64 ReLU MLPs, batch 256, obs 16, action 2,
lr 1e-3); PPO the ``fast3d`` recipe (128x128, obs 20, action 4, one iteration = GAE + 10 epochs
over 8192 frames in minibatches of 1024). Candidates, all in this one process, measured in
interleaved rounds (A, B, C, A, B, C, ...; the median of ``--rounds`` is reported):

* ``today``: the trainer's former ``off_policy_update(agent, buffer.sample(), ...)`` (its code
  is copied below, as ``ppo_update``'s) on a
  ``ReplayBuffer(LazyTensorStorage)`` holding 100k transitions with every entry the collector
  writes (observation, action, next/observation, next/reward, next/done, next/terminated and
  the dozen others); PPO: ``ppo_update`` on a ``[128, 64]`` batch with the collector's
  entries;
* ``hand``: a hand-written CleanRL-style update of the same networks and batch (plain
  ``nn.Sequential`` MLPs, Adam, explicit target nets), sampling its own batch from contiguous
  tensors; ``hand+compile``: the same under ``torch.compile``. This is the yardstick: every
  ratio is to ``hand`` of the same algorithm;
* ``fast``: :mod:`quad_mj.rl.updates` as the trainer calls it (``OffPolicyLearner.
  sample_and_update(buffer, 64)``, ``PPOLearner.update(data)``), and the steps that lead to it
  from ``today`` (``+ ...`` rows: each adds one speed-up to the row above; ``fast - X`` rows:
  the fast path without X).

Off-policy rows count 64 updates per call (one collector batch of the fast_pitch recipe:
``utd_ratio`` 0.25 x 256 frames). ``--compile`` adds torch.compile variants and reports their
warm-up (first calls) and the cost of a recompile when the batch size changes. Check
``uptime`` first, or read the load printed in the header: the machine is shared.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import time

import torch

from quad_mj.envs.core import PRIVILEGED_DIM
from reference_learners import (HandBuffer, HandPPO, HandSAC, HandTD3, collector_like, hand_ppo_inputs,
                                  ppo_data)
from reference_learners import torchrl_off_policy_update as off_policy_update
from reference_learners import torchrl_ppo_update as ppo_update

OFF_POLICY = ("ddpg", "td3", "sac")
UPDATES_PER_CALL = 64
COMPILE_SETS = {
    "none": [],
    "some": ["hand+compile", "fast+compile", "torchrl+compile", "torchrl+dynamo"],
    "all": ["hand+compile", "fast+compile", "fast+compile(max-autotune-no-cudagraphs)", "fast+dynamo",
            "fast+aot_eager", "torchrl+compile", "torchrl+dynamo"],
}


# ---- measuring --------------------------------------------------------------------------------

def machine_load() -> str:
    try:
        top = subprocess.run(["top", "-bn1"], capture_output=True, text=True, timeout=10).stdout.splitlines()
        busy = [ln for ln in top[7:12] if ln.strip()]
        return f"{os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f} | top: " + \
            " ; ".join(" ".join(ln.split()[i] for i in (8, 11)) for ln in busy if len(ln.split()) > 11)
    except Exception:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())


def warm(name, fn, calls=2) -> float:
    t = time.perf_counter()
    for _ in range(calls):
        fn()
    return time.perf_counter() - t


def interleaved(cands: dict, rounds: int) -> dict[str, float]:
    """Median calls/s of each candidate over ``rounds`` rounds, candidates interleaved."""
    times = {k: [] for k in cands}
    for _ in range(rounds):
        for k, fn in cands.items():
            t = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t)
    return {k: 1.0 / statistics.median(v) for k, v in times.items()}


def off_policy_candidates(algo, args, buffer, hand_data, warmup: dict):
    from quad_mj.rl.agents import make_agent
    from quad_mj.rl.config import load_config
    from quad_mj.rl.updates import OffPolicyLearner

    cfg = load_config([f"algo={algo}", "task=pitch", "profile=fast_pitch"])
    obs, act = buffer.storage._storage["observation"].shape[-1], buffer.storage._storage["action"].shape[-1]
    n = UPDATES_PER_CALL
    cands = {}

    agent = make_agent(algo, obs, act, cfg)
    counter = [0]

    def today():
        for _ in range(n):
            off_policy_update(agent, buffer.sample(), cfg, counter[0])
            counter[0] += 1
    cands["today"] = today

    hb = HandBuffer(hand_data, int(cfg.optim.batch_size))

    def hand_of(compiled):
        h = HandSAC(obs, act, cfg) if algo == "sac" else HandTD3(obs, act, cfg, ddpg=algo == "ddpg")
        if compiled:
            h.compile()

        def run():
            for _ in range(n):
                h.update(*hb.sample())
        return run
    cands["hand"] = hand_of(False)

    def learner_run(**opts):
        lrn = OffPolicyLearner(make_agent(algo, obs, act, cfg), cfg, **opts)

        def run():
            lrn.sample_and_update(buffer, n)
        run.learner = lrn
        return run
    cands["fast"] = learner_run()
    ladder = {"+ batched sampling": dict(learner="torchrl", fused_adam=False, foreach_targets=False),
              "+ foreach targets": dict(learner="torchrl", fused_adam=False),
              "+ fused Adam (= TorchRL loss, fast rest)": dict(learner="torchrl"),
              "+ native loss (= fast)": None,
              "fast - batched sampling": dict(batched_sampling=False),
              "fast - fused Adam": dict(fused_adam=False),
              "fast - foreach targets": dict(foreach_targets=False)}
    if args.ladder:
        for k, o in ladder.items():
            if o is not None:
                cands[k] = learner_run(**o)
    compile_variants = {"hand+compile": None, "fast+compile": dict(compile=True),
                        "fast+compile(max-autotune-no-cudagraphs)": dict(compile="max-autotune-no-cudagraphs"),
                        "fast+dynamo": dict(compile="eager"), "fast+aot_eager": dict(compile="aot_eager"),
                        "torchrl+compile": dict(learner="torchrl", compile=True),
                        "torchrl+dynamo": dict(learner="torchrl", compile="eager")}
    for k in COMPILE_SETS[args.compile]:
        cands[k] = hand_of(True) if k == "hand+compile" else learner_run(**compile_variants[k])

    for k, fn in cands.items():     # warm-up: compiles, optimizer states, caches
        warmup[(algo, k)] = warm(k, fn)
    if "fast+compile" in cands and args.recompile:
        warmup[(algo, "recompile")] = recompile_cost(cands["fast+compile"].learner, buffer)
    return cands


def recompile_cost(lrn, buffer) -> dict:
    """At a new batch size (``dynamic=False``: a new graph per size): seconds of the first 4
    updates (both TD3 variants compile), then ms per update over 32 more."""
    out, keep = {}, lrn.batch_size
    for bs in (128, 512, keep):
        lrn.batch_size = bs
        t = time.perf_counter()
        lrn.sample_and_update(buffer, 4)
        first = time.perf_counter() - t
        t = time.perf_counter()
        lrn.sample_and_update(buffer, 32)
        out[bs] = (first, (time.perf_counter() - t) / 32)
    lrn.batch_size = keep
    return out


def ppo_candidates(args, warmup: dict):
    from quad_mj.rl.agents import action_limit, make_agent
    from quad_mj.rl.config import load_config
    from quad_mj.rl.updates import PPOLearner

    cfg = load_config(["algo=ppo", "task=goal3d", "profile=fast3d"])
    obs, act = 20, 4
    gen = torch.Generator().manual_seed(1)
    agent = make_agent("ppo", obs, act, cfg)
    data = ppo_data(agent, int(cfg.env.num_envs), int(cfg.algo.steps_per_env), obs, gen)
    cands = {"today": lambda: ppo_update(agent, data.clone(), cfg)}

    hand_in = hand_ppo_inputs(data, action_limit(act, cfg))

    def hand_of(compiled):
        h = HandPPO(obs, act, cfg, PRIVILEGED_DIM if "state" in data.keys() else None)
        step = torch.compile(h.minibatch) if compiled else h.minibatch
        return lambda: h.update(*hand_in, step=step)
    cands["hand"] = hand_of(False)

    def learner_run(**opts):
        lrn = PPOLearner(make_agent("ppo", obs, act, cfg), cfg, **opts)
        return lambda: lrn.update(data.clone())
    cands["fast"] = learner_run()
    if args.ladder:
        cands["+ minibatch views (TorchRL loss)"] = learner_run(learner="torchrl", fused_adam=False)
        cands["+ fused Adam"] = learner_run(learner="torchrl")
        cands["+ native loss (= fast)"] = cands["fast"]
        cands["fast - fused Adam"] = learner_run(fused_adam=False)
    variants = {"fast+compile": dict(compile=True),
                "fast+compile(max-autotune-no-cudagraphs)": dict(compile="max-autotune-no-cudagraphs"),
                "fast+dynamo": dict(compile="eager"), "fast+aot_eager": dict(compile="aot_eager"),
                "torchrl+compile": dict(learner="torchrl", compile=True),
                "torchrl+dynamo": dict(learner="torchrl", compile="eager")}
    for k in COMPILE_SETS[args.compile]:
        cands[k] = hand_of(True) if k == "hand+compile" else learner_run(**variants[k])
    cands = {k: v for k, v in cands.items() if k != "+ native loss (= fast)"}
    for k, fn in cands.items():
        warmup[("ppo", k)] = warm(k, fn, calls=1)
    return cands, int(cfg.algo.epochs) * -(-data.numel() // int(cfg.algo.minibatch_size))


# ---- correctness ------------------------------------------------------------------------------

def check() -> None:
    """One update of the fast path from the same parameters, batch and seed as today's:
    the largest parameter difference (also for TD3's critic-only step and for PPO's first
    minibatch step); tests/test_updates.py holds the same comparison."""
    from quad_mj.rl.agents import make_agent
    from quad_mj.rl.config import load_config
    from quad_mj.rl.updates import OffPolicyLearner, PPOLearner

    def diff(a, b):
        sa, sb = a.loss.state_dict(), b.loss.state_dict()
        return max(float((sa[k].float() - sb[k].float()).abs().max()) for k in sa)

    gen = torch.Generator().manual_seed(0)
    for algo in OFF_POLICY:
        for learner in ("native", "torchrl"):
            cfg = load_config([f"algo={algo}", "task=pitch", "profile=fast_pitch"])
            torch.manual_seed(0)
            a, b = make_agent(algo, 16, 2, cfg), make_agent(algo, 16, 2, cfg)
            b.loss.load_state_dict(a.loss.state_dict())
            lrn = OffPolicyLearner(b, cfg, learner=learner)
            row = []
            for i in range(2):
                batch = collector_like(256, 16, 2, gen).select("observation", "action", "next")
                torch.manual_seed(10 + i)
                off_policy_update(a, batch.clone(), cfg, i)
                torch.manual_seed(10 + i)
                lrn.update(batch.clone())
                row.append(diff(a, b))
            print(f"check {algo:4s} {learner:7s}: max |param difference| after update 1: {row[0]:.1e}, "
                  f"after update 2: {row[1]:.1e}")
    for learner in ("native", "torchrl"):
        cfg = load_config(["algo=ppo", "task=goal3d", "profile=fast3d", "algo.epochs=1", "algo.minibatch_size=8192"])
        torch.manual_seed(0)
        a, b = make_agent("ppo", 20, 4, cfg), make_agent("ppo", 20, 4, cfg)
        b.loss.load_state_dict(a.loss.state_dict())
        data = ppo_data(a, 128, 64, 20, gen)
        torch.manual_seed(3)
        ppo_update(a, data.clone(), cfg)
        torch.manual_seed(3)
        PPOLearner(b, cfg, learner=learner).update(data.clone())
        print(f"check ppo  {learner:7s}: max |param difference| after one minibatch step: {diff(a, b):.1e}")


# ---- main -------------------------------------------------------------------------------------

def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1, as quad-mj train)")
    p.add_argument("--algos", default="ddpg,td3,sac,ppo")
    p.add_argument("--rounds", type=int, default=7, help="interleaved rounds; medians are reported")
    p.add_argument("--compile", choices=sorted(COMPILE_SETS), default="some",
                   help="torch.compile variants: none, some (default) or all")
    p.add_argument("--no-ladder", dest="ladder", action="store_false", help="skip the step-by-step rows")
    p.add_argument("--no-recompile", dest="recompile", action="store_false",
                   help="skip timing a recompile at a new batch size")
    p.add_argument("--check", action="store_true", help="only the correctness check")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    if args.check:
        check()
        return 0
    from torchrl.data import LazyTensorStorage, ReplayBuffer

    algos = [a.strip() for a in args.algos.split(",") if a.strip()]
    print(f"bench_updates: torch {torch.__version__}, {args.threads} thread(s), {os.cpu_count()} CPUs; "
          f"load at start: {machine_load()}")
    warmup, results = {}, {}
    t0 = time.time()
    if any(a in OFF_POLICY for a in algos):
        gen = torch.Generator().manual_seed(0)
        data = collector_like(100_000, 16, 2, gen)
        buffer = ReplayBuffer(storage=LazyTensorStorage(1_000_000), batch_size=256)   # replay.size of the recipe
        buffer.extend(data)
        for algo in [a for a in algos if a in OFF_POLICY]:
            torch.manual_seed(0)
            cands = off_policy_candidates(algo, args, buffer, data, warmup)
            rates = interleaved(cands, args.rounds)
            results[algo] = {k: v * UPDATES_PER_CALL for k, v in rates.items()}
    minibatches = None
    if "ppo" in algos:
        torch.manual_seed(0)
        cands, minibatches = ppo_candidates(args, warmup)
        results["ppo"] = interleaved(cands, args.rounds)
    load_end = machine_load()

    print(f"\nmedian of {args.rounds} interleaved rounds; ratio = rate / hand-written eager rate of the same algorithm")
    for algo, rates in results.items():
        unit = "updates/s" if algo != "ppo" else "iterations/s"
        hand = rates["hand"]
        print(f"\n{algo.upper():5s} {'':44s} {unit:>13s} {'x hand':>7s} {'ms/update':>10s}"
              + ("  minibatch-updates/s" if algo == "ppo" else ""))
        for k, v in rates.items():
            per = 1e3 / v if algo != "ppo" else 1e3 / v / minibatches
            extra = f"  {v * minibatches:12.0f}" if algo == "ppo" else ""
            print(f"      {k:44s} {v:13.1f} {v / hand:7.2f} {per:10.2f}{extra}")
    caches = "off (cold compiles)" if os.environ.get("TORCHINDUCTOR_FORCE_DISABLE_CACHES") == "1" else \
        "on (a compile seen before in this cache dir is a cache hit)"
    compiled = {key: v for key, v in warmup.items() if any(w in key[1] for w in ("compile", "dynamo", "aot"))}
    if compiled:
        print(f"\nwarm-up: first two calls of 64 updates (PPO: first iteration), seconds; Inductor caches {caches}:")
    for (algo, k), v in compiled.items():
        if k == "recompile":
            print(f"  {algo:5s} fast+compile, batch size changed to " + ", ".join(
                f"{bs}: first 4 updates {a:.1f} s, then {1e3 * b:.2f} ms/update" for bs, (a, b) in v.items()))
        else:
            print(f"  {algo:5s} {k:44s} {v:7.1f}")
    print(f"\nload at end: {load_end}; total {time.time() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
