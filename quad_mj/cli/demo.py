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

from quad_mj.cli.args import Option, Spec


STAGE_PROFILES = {"hover": "fast", "pitch": "fast_pitch", "goal3d": "fast3d"}


SPEC = Spec(
    "demo", "The main job on an embedded default: train (PPO on Stage 3 by default) until the stage criterion "
            "or a time cap, evaluate the best policy on held-out goals, write .rrd recordings and figures.",
    options=(
        Option("out", "where everything lands", default="demo_run"),
        Option("algo", "the algorithm", default="ppo", choices=("ddpg", "td3", "sac", "ppo")),
        Option("task", "the stage (each trains with its stage's profile)", default="goal3d",
               choices=tuple(STAGE_PROFILES)),
        Option("minutes", "training time cap [min]", default=3.0, kind=float, minimum=0.0),
        Option("seed", "the training seed", default=0, kind=int, minimum=0),
        Option("episodes", "evaluation flights (seed 777, held out)", default=10, kind=int, minimum=1),
    ),
    examples=("quad-mj demo", "quad-mj demo task=hover algo=td3 out=demo_hover"),
)


def main(args: list[str]) -> int:
    from quad_mj.cli.evaluate import main as eval_main
    from quad_mj.rl.config import load_config
    from quad_mj.rl.train import train
    from quad_mj.viz import plots, replay

    pairs = SPEC.parse(args).values
    out = Path(pairs["out"])
    algo, task = pairs["algo"], pairs["task"]
    profile = STAGE_PROFILES[task]
    run_dir = out / f"{algo}_{task}"
    overrides = [f"algo={algo}", f"task={task}", f"profile={profile}", f"seed={pairs['seed']}",
                 f"out={run_dir}", f"train.max_minutes={pairs['minutes']:g}",
                 "train.stop_on_success=true"]
    if (run_dir / "checkpoint.pt").is_file():
        overrides.append("resume=true")
    print(f"[1/3] training {algo} on {task} ({profile} profile) -> {run_dir}")
    summary = train(load_config(overrides))

    eval_dir = out / "eval"
    episodes = pairs["episodes"]
    print(f"\n[2/3] evaluating the best policy over {episodes} episodes (seed 777, held out) -> {eval_dir}")
    eval_main([f"checkpoint={run_dir}", f"task={task}", f"episodes={episodes}", "seed=777", f"out={eval_dir}"])

    print("\n[3/3] figures")
    written = [str(plots.plot_training([run_dir], out / "training_curves.png"))]
    recordings = sorted(eval_dir.glob("*.rrd"))
    if recordings:
        written += replay.write_report(recordings[0], out / "flight_report")["figures"]
    print("\nquad-mj demo done:")
    solved = summary["solved_at"]
    when = (f"solved in {solved['wall_time']:.0f} s, {solved['env_steps']:,} decisions" if solved
            else f"not solved: stopped after {summary['wall_time']:.0f} s ({summary['stop_reason']})")
    print(f"  run directory   {run_dir}  ({when})")
    print(f"  metrics         {eval_dir / 'metrics.json'}")
    for rrd in sorted(eval_dir.glob("*.rrd")):
        print(f"  recording       {rrd}")
    for path in written:
        print(f"  figure          {path}")
    return 0
