"""``quad-mj plot RUN_DIR...``: training curves (:mod:`quad_mj.viz.plots`)."""

from __future__ import annotations

from quad_mj.cli.args import Option, Spec, UsageError

SPEC = Spec(
    "plot", "Training curves of one or more runs (or sweeps) as one PNG, in the style of the paper's Figs. 2-3.",
    options=(
        Option("out", "the PNG to write", default_text="training_curves.png in the first run directory"),
        Option("labels", "one label per argument, comma-separated (default: grouped by algo and task)"),
        Option("smooth", "trailing moving average over this many rows", kind=int, minimum=1,
               default_text="about a fiftieth of the run"),
        Option("x", "the x axis", default="episodes", choices=("episodes", "env_steps", "wall_time")),
        Option("y", "the y axis", default="return", choices=("return", "final_error")),
        Option("title", "the figure title"),
    ),
    positionals="RUN_DIR...",
    examples=("quad-mj plot runs/td3_hover_fast_s0 runs/sac_hover_fast_s0 out=hover.png",
              "quad-mj plot sweeps/td3_vs_sac x=env_steps"),
)


def main(args: list[str]) -> int:
    from quad_mj.viz.plots import plot_training

    p = SPEC.parse(args)
    if not p.positionals:
        raise UsageError(f"no run directory given; {SPEC.usage()}")
    labels = [s.strip() for s in p["labels"].split(",")] if p["labels"] else None
    out = plot_training(list(p.positionals), p["out"], labels=labels, smooth=p["smooth"], x=p["x"],
                        title=p["title"], y=p["y"])
    print(f"wrote {out}")
    return 0
