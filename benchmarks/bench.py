"""``quad-mj bench``: how close each layer runs to its own baseline, measured in one run.

    quad-mj bench [sections=env,single,learner,training] [min_s=0.5] [repeats=5] [sizes=32,128,1024]
                  [repeat=10] [threads=1,2] [training_s=30] [out=bench.md]
    python benchmarks/bench.py ...            (the same, from a checkout)

Every number is a ratio to a baseline measured in the same process, round-robin with it (one
timed block of each in turn, the median of ``repeats`` blocks), never an absolute time:

* ``env``: the batched env (``QuadVectorEnv``, goal3d, ``action_repeat`` k, autoreset) in
  decisions/s at N drones, against ``mujoco.rollout`` of the same model, N states and
  ``nstep=k`` per call (state carried, a persistent pool of the same thread count).
* ``single``: one drone, one control period per step: the gymnasium env (unwrapped and through
  ``gym.make``) and dm_control, against raw ``mj_step`` and a bare gymnasium ``MujocoEnv`` on the
  project's exported MJCF (``do_simulation``, observation = qpos and qvel, a one-line reward),
  each wrapped like the row it is compared with.
* ``learner``: gradient updates/s of each algorithm's update as the trainer runs it, against a
  hand-written PyTorch update of the same networks and batch (:mod:`benchmarks.reference_learners`);
  the Stage 3 off-policy learners (``profile=fast3d``, wider LayerNorm critics) against their FLOP
  limit. Every learner row also gives the time of one gradient step in us and its ratio to the
  FLOP limit: the step's matmul FLOPs (``torch.utils.flop_counter``) at the rate of a matmul of
  the step's batch and width measured here.
* ``training``: whole training runs of the Stage 2 (TD3 ``fast_pitch``) and Stage 3 (PPO
  ``fast3d``) recipes for ``training_s`` seconds each: decisions/s against ``mujoco.rollout``
  (N = 128, nstep = 10, 2 threads) measured in the same run, before and after each training
  run (the mean of the two: a 2-core machine's speed drifts over minutes).
"""

from __future__ import annotations

import json
import logging
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path
from typing import Callable

import gymnasium as gym
import mujoco
import numpy as np
import torch
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
from gymnasium.wrappers import OrderEnforcing, PassiveEnvChecker, TimeLimit
from mujoco import rollout
from torchrl import torchrl_logger

from quad_mj import suite
from quad_mj.cli.args import UsageError
from quad_mj.envs.gym_env import GYM_IDS, QuadEnv, QuadVectorEnv
from quad_mj.sim.model import build_model, to_xml
from quad_mj.rl.config import load_config
from reference_learners import collector_policy_rows, learner_rows, stage3_learner_rows, timed_rate
from quad_mj.rl.train import train

SECTIONS = ("env", "single", "learner", "training")


def interleaved(fns: dict[str, Callable[[], None]], per_call: dict[str, int], min_s: float,
                repeats: int) -> dict[str, float]:
    """Median rate (units per second) of each function: ``repeats`` rounds, each timing every
    function for at least ``min_s`` in turn, after a warm-up."""
    for fn in fns.values():
        t_end = time.perf_counter() + min(0.2, min_s)
        while time.perf_counter() < t_end:
            fn()
    rates = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            rates[name].append(timed_rate(fn, per_call[name], min_s))
    return {name: statistics.median(r) for name, r in rates.items()}


# ---- baselines ---------------------------------------------------------------------------------

def hover_state(model: mujoco.MjModel) -> np.ndarray:
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    state = np.zeros(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    return state


class RolloutBaseline:
    """``mujoco.rollout`` of N states for ``nstep`` steps per call, the state carried over."""

    def __init__(self, model: mujoco.MjModel, n: int, nstep: int, nthread: int):
        self.pool = rollout.Rollout(nthread=nthread)
        self.models, self.datas = [model] * n, [mujoco.MjData(model) for _ in range(nthread)]
        self.state = np.tile(hover_state(model), (n, 1))
        self.out = np.zeros((n, nstep, self.state.shape[1]))
        self.sensors = np.zeros((n, nstep, model.nsensordata))
        self.ctrl = np.full((n, nstep, model.nu), model.key_ctrl[0, 0])
        self.nstep = nstep

    def __call__(self) -> None:
        self.pool.rollout(self.models, self.datas, self.state, self.ctrl, nstep=self.nstep, state=self.out,
                          sensordata=self.sensors, skip_checks=True)
        self.state[:] = self.out[:, -1]

    def close(self) -> None:
        self.pool.close()


class BareQuadMujocoEnv(MujocoEnv):
    """A bare gymnasium MujocoEnv on the exported MJCF: the yardstick of a single-env step."""

    metadata = {"render_modes": [], "render_fps": 200}

    def __init__(self, xml_path: str):
        obs_space = gym.spaces.Box(-np.inf, np.inf, (13,), np.float64)
        super().__init__(xml_path, frame_skip=1, observation_space=obs_space)
        self.action_space = gym.spaces.Box(1500.0, 9000.0, (4,), np.float64)

    def step(self, action):
        self.do_simulation(action, self.frame_skip)
        obs = np.concatenate([self.data.qpos, self.data.qvel])
        return obs, -float(np.linalg.norm(self.data.qpos[0:3] - (0.0, 0.0, 1.0))), False, False, {}

    def reset_model(self):
        self.set_state(self.init_qpos, self.init_qvel)
        return np.concatenate([self.data.qpos, self.data.qvel])


def gym_wrapped(env: gym.Env, max_steps: int = 2000) -> gym.Env:
    """The wrappers ``gym.make`` puts around an env (time limit, order enforcing, checker)."""
    return TimeLimit(OrderEnforcing(PassiveEnvChecker(env)), max_steps)


# ---- sections ----------------------------------------------------------------------------------

def env_section(sizes, repeat: int, threads, min_s: float, repeats: int) -> list[dict]:
    model = build_model()
    rows = []
    for n in sizes:
        for nthread in threads:
            base = RolloutBaseline(model, n, repeat, nthread)
            venv = QuadVectorEnv("goal3d", n, action_repeat=repeat, nthread=nthread)
            venv.reset(seed=0)
            actions = np.random.default_rng(0).uniform(-0.1, 0.1, (n, 4))
            r = interleaved({"base": base, "env": lambda: venv.step(actions)}, {"base": n, "env": n}, min_s, repeats)
            base.close()
            rows.append({"section": "env", "what": f"QuadVectorEnv goal3d, k={repeat}", "N": n, "threads": nthread,
                         "rate": r["env"], "unit": "decisions/s", "baseline": f"mujoco.rollout nstep={repeat}",
                         "baseline_rate": r["base"], "ratio": r["env"] / r["base"]})
            _print(rows[-1])
    return rows


def single_section(min_s: float, repeats: int) -> list[dict]:
    model = build_model()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    with tempfile.TemporaryDirectory() as tmp:
        xml = Path(tmp) / "quadcopter.xml"
        xml.write_text(to_xml())
        bare = BareQuadMujocoEnv(str(xml))
        bare_wrapped = gym_wrapped(BareQuadMujocoEnv(str(xml)))
    hover = np.full(4, model.key_ctrl[0, 0])
    for e in (bare, bare_wrapped):
        e.reset(seed=0)
    quad = QuadEnv("goal3d")
    quad.reset(seed=0)
    made = gym.make(GYM_IDS["goal3d"])
    made.reset(seed=0)
    dm = suite.load("quadcopter", "goal3d", task_kwargs={"random": 0})
    dm.reset()
    a = np.zeros(4)

    def loop(step, reset):
        def run():
            for _ in range(100):
                out = step()
                if reset is not None and (out[2] or out[3]):
                    reset()
        return run

    def dm_loop():
        for _ in range(100):
            if dm.step(a).last():
                dm.reset()

    def raw():
        for _ in range(100):
            mujoco.mj_step(model, data)

    fns = {"mj_step": raw, "bare": loop(lambda: bare.step(hover), None),
           "bare_wrapped": loop(lambda: bare_wrapped.step(hover), lambda: bare_wrapped.reset()),
           "quad": loop(lambda: quad.step(a), lambda: quad.reset()),
           "made": loop(lambda: made.step(a), lambda: made.reset()), "dm": dm_loop}
    r = interleaved(fns, dict.fromkeys(fns, 100), min_s, repeats)
    rows = []
    for name, what, base in (("bare", "bare gymnasium MujocoEnv (unwrapped)", "mj_step"),
                             ("quad", "QuadEnv goal3d (unwrapped)", "bare"),
                             ("made", "gym.make('quad_mj/Goal3D-v0')", "bare_wrapped"),
                             ("dm", "dm_control goal3d", "bare"),
                             ("quad", "QuadEnv goal3d (unwrapped)", "mj_step")):
        base_name = {"mj_step": "raw mj_step (Python loop)", "bare": "bare MujocoEnv (unwrapped)",
                     "bare_wrapped": "bare MujocoEnv (gym.make wrappers)"}[base]
        rows.append({"section": "single", "what": what, "N": 1, "threads": 1, "rate": r[name], "unit": "steps/s",
                     "baseline": base_name, "baseline_rate": r[base], "ratio": r[name] / r[base]})
        _print(rows[-1])
    return rows


def learner_section(min_s: float, repeats: int) -> list[dict]:
    rows = []
    for row in learner_rows(min_s, repeats) + stage3_learner_rows(min_s, repeats) + \
            collector_policy_rows(min_s, repeats):
        rows.append({"section": "learner", **row})
        _print(rows[-1])
    return rows


def training_section(seconds: float, min_s: float, repeats: int) -> list[dict]:
    model = build_model()
    rows = []

    def baseline_rate() -> float:
        base = RolloutBaseline(model, 128, 10, 2)
        rate = interleaved({"base": base}, {"base": 128}, min_s, repeats)["base"]
        base.close()
        return rate

    for algo, task, profile in (("td3", "pitch", "fast_pitch"), ("ppo", "goal3d", "fast3d")):
        before = baseline_rate()      # the machine's speed drifts: the baseline before and after the run
        with tempfile.TemporaryDirectory() as tmp:
            cfg = load_config([f"algo={algo}", f"task={task}", f"profile={profile}", "seed=0", f"out={tmp}/run",
                               f"train.max_minutes={seconds / 60}", "train.progress=false", "eval.record=false",
                               "train.stop_on_success=false", "logger.tensorboard=false", "train.quiet=true"])
            summary = train(cfg)
        after = baseline_rate()
        base_rate = (before + after) / 2
        rate = summary["env_steps"] / max(summary["wall_time"], 1e-9)
        eval_s = summary.get("eval_wall_time", 0.0)
        learning_rate = summary["env_steps"] / max(summary["wall_time"] - eval_s, 1e-9)
        for what, r, note in (
                (f"{algo} {task} profile={profile}", rate,
                 f"{summary['env_steps']:,} decisions, {summary['updates']:,} updates in {summary['wall_time']:.0f} s"),
                (f"{algo} {task} profile={profile}, evaluations excluded", learning_rate,
                 f"the same run less its {eval_s:.1f} s of in-training evaluations and their checkpoints")):
            rows.append({"section": "training", "what": what, "N": cfg.env.num_envs,
                         "threads": torch.get_num_threads(), "rate": r, "unit": "decisions/s",
                         "baseline": "mujoco.rollout N=128 nstep=10, 2 threads", "baseline_rate": base_rate,
                         "ratio": r / base_rate,
                         "note": f"{note}; baseline {before:,.0f} before the run, {after:,.0f} after it, the mean used"})
            _print(rows[-1])
    return rows


# ---- report ------------------------------------------------------------------------------------

def _print(row: dict) -> None:
    print(f"  [{row['section']}] {row['what']:<48} N={row['N']:<5} thr={row['threads']} "
          f"{row['rate']:>12,.0f} {row['unit']:<12} x{row['ratio']:.2f} of {row['baseline']}"
          + (f"  {row['us_per_update']:,.0f} us/update, x{row['x_limit']:.1f} of its FLOP limit"
             if "us_per_update" in row else ""), flush=True)


def to_markdown(rows: list[dict]) -> str:
    head = [f"- date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; {platform.machine()}; "
            f"{os.cpu_count()} CPU cores; Python {platform.python_version()}; mujoco {mujoco.__version__}; "
            f"torch {torch.__version__}",
            "- ratio: the row's rate over its baseline's, measured round-robin in the same run", "",
            "- us/update: one gradient step's wall time; x FLOP limit: that over the time its matmul FLOPs "
            "take at this machine's measured matmul rate (1 = compute-bound, the rest is overhead)", "",
            "| section | what | N | threads | rate | baseline | ratio | us/update | x FLOP limit |",
            "|---|---|---:|---:|---:|---|---:|---:|---:|"]
    body = [f"| {r['section']} | {r['what']} | {r['N']} | {r['threads']} | {r['rate']:,.0f} {r['unit']} | "
            f"{r['baseline']} ({r['baseline_rate']:,.0f}) | {r['ratio']:.2f} | "
            + (f"{r['us_per_update']:,.0f} | {r['x_limit']:.1f} |" if "us_per_update" in r else " | |")
            for r in rows]
    notes = [f"- {r['what']}: {r['note']}" for r in rows if r.get("note")]
    return "\n".join(head + body + ([""] + notes if notes else [])) + "\n"


def main(args: list[str]) -> int:
    from quad_mj.cli.bench import SPEC       # the options, their defaults and --help: one declaration

    o = SPEC.parse(args).values
    sections = o["sections"].split(",")
    bad = [s for s in sections if s not in SECTIONS]
    if bad:
        raise UsageError(f"unknown bench section(s) {bad}; known: {', '.join(SECTIONS)}")
    min_s, repeats = o["min_s"], o["repeats"]
    torch.set_num_threads(1)
    torchrl_logger.setLevel(logging.WARNING)     # the buffers' INFO lines are not results
    rows: list[dict] = []
    started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    print("quad-mj bench (ratios to baselines measured round-robin in this run)")
    if "env" in sections:
        rows += env_section([int(s) for s in o["sizes"].split(",")], o["repeat"],
                            [int(t) for t in o["threads"].split(",")], min_s, repeats)
    if "single" in sections:
        rows += single_section(min_s, repeats)
    if "learner" in sections:
        rows += learner_section(min_s, repeats)
    if "training" in sections:
        rows += training_section(o["training_s"], min_s, repeats)
    table = to_markdown(rows)
    print()
    print(table)
    if o["out"]:
        Path(o["out"]).write_text(table)
        print(f"wrote {o['out']}")
    if o["json"]:
        Path(o["json"]).write_text(json.dumps(results_file(rows, args, o["machine"], started), indent=1) + "\n")
        print(f"wrote {o['json']}")
    return 0


def results_file(rows: list[dict], args: list[str], machine: str | None, started: str) -> dict:
    """The rows as a docs/results file (docs/results/render.py's REQUIRED keys)."""
    kept = [a for a in args if not a.startswith(("json=", "machine=", "out="))]
    load = os.getloadavg()
    return {"title": "quad-mj bench: each layer's speed as a ratio to its baseline, measured in the same run",
            "command": ["quad-mj bench" + "".join(f" {a}" for a in kept)],
            "seeds": None, "wall_time": None, "decisions": None,
            "machine": machine or (f"{platform.machine()}, {os.cpu_count()} CPU cores; Python "
                                   f"{platform.python_version()}, mujoco {mujoco.__version__}, torch {torch.__version__}"),
            "date": started,
            "notes": ["Each rate is a ratio to the baseline named in its row, measured round-robin in the same run.",
                      "us_per_update / x_limit (learner rows): one gradient step's time and its ratio to the step's "
                      "matmul FLOPs at the matmul rate measured in the run.",
                      f"Load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} at the end of the run.",
                      "seeds, wall_time, decisions: a benchmark, not a training result (the training rows say "
                      "their decisions in their note)."],
            "data": {"rows": [{("n" if k == "N" else k): (round(v, 3) if isinstance(v, float) else v)
                               for k, v in r.items()} for r in rows]}}


if __name__ == "__main__":
    import sys

    sys.exit(main(sys.argv[1:]))
