"""``quad-mj demo``: the main job on an embedded default, end to end.

1. a short training run: by default PPO on Stage 3 (goal3d, full-3D goal reaching, the
   ``fast3d`` profile), stopped at the stage criterion (>= 90 % of 100 goals held, no crash:
   about 1.5 minutes on a quiet 2-core machine, docs/results.md) or after ``minutes``;
2. an evaluation of its best policy through ``quad-mj eval`` (Table II metrics, .rrd records);
3. the figures: training curves and the replay report of the first evaluation flight.

    quad-mj demo [out=demo_run] [algo=ppo] [task=goal3d] [minutes=3] [seed=0] [episodes=10]

Each task trains with its stage's profile (hover: ``fast``, pitch: ``fast_pitch``, goal3d:
``fast3d``). Everything lands under ``out``; the paths are printed at the end.

"""

from __future__ import annotations

from pathlib import Path

from quad_mj.cli.args import parse_overrides
from quad_mj.rl.config import load_config
from quad_mj.cli.evaluate import main as eval_main
from quad_mj.rl.train import train
from quad_mj.viz import plots, replay


STAGE_PROFILES = {"hover": "fast", "pitch": "fast_pitch", "goal3d": "fast3d"}


def main(args: list[str]) -> int:
    pairs, _ = parse_overrides(args)
    known = {"out", "algo", "task", "minutes", "seed", "episodes"}
    if set(pairs) - known:
        raise ValueError(f"unknown demo option(s) {sorted(set(pairs) - known)}; known: {sorted(known)}")
    out = Path(pairs.get("out", "demo_run"))
    algo, task = pairs.get("algo", "ppo"), pairs.get("task", "goal3d")
    if task not in STAGE_PROFILES:
        raise ValueError(f"demo: unknown task {task!r}; known: {', '.join(STAGE_PROFILES)}")
    profile = STAGE_PROFILES[task]
    run_dir = out / f"{algo}_{task}"
    overrides = [f"algo={algo}", f"task={task}", f"profile={profile}", f"seed={pairs.get('seed', 0)}",
                 f"out={run_dir}", f"train.max_minutes={pairs.get('minutes', 3)}",
                 "train.stop_on_success=true"]
    if (run_dir / "checkpoint.pt").is_file():
        overrides.append("resume=true")
    print(f"[1/3] training {algo} on {task} ({profile} profile) -> {run_dir}")
    summary = train(load_config(overrides))

    eval_dir = out / "eval"
    episodes = pairs.get("episodes", 10)
    print(f"\n[2/3] evaluating the best policy over {episodes} episodes (seed 777, held out) -> {eval_dir}")
    eval_main([f"checkpoint={run_dir}", f"task={task}", f"episodes={episodes}", "seed=777", f"out={eval_dir}"])

    print("\n[3/3] figures")
    written = [str(plots.plot_training([run_dir], out / "training_curves.png"))]
    recordings = sorted(eval_dir.glob("*.rrd"))
    if recordings:
        written += replay.write_report(recordings[0], out / "flight_report")["figures"]
    print("\nquad-mj demo done:")
    print(f"  run directory   {run_dir}  (solved at: {summary['solved_at']})")
    print(f"  metrics         {eval_dir / 'metrics.json'}")
    for rrd in sorted(eval_dir.glob("*.rrd")):
        print(f"  recording       {rrd}")
    for path in written:
        print(f"  figure          {path}")
    return 0
