"""Stage 2 (pitch) against the paper's Table II: every run of a campaign flown from (0, 0, 0).

    python benchmarks/stage2_table.py runs/stage2 [--json stage2.json] [--plot stage2_flights.png]

For each run under CAMPAIGN (``warm/`` and ``scratch/`` from experiments/recipes/stage2_fast.sh,
or any run directories below it), its best policy (the training protocol's best evaluation
return) flies Table II's flight: from rest at (0, 0, 0) to (1, 0, 1) m for 20 s. Prints one row
per run, a summary per (init, algo), and the full Table II of the best SAC agent (the SAC run
with the highest best evaluation return during training, so the pick does not look at this
flight) next to the paper's best SAC and the cascaded baseline controller.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from quad_mj.eval.control import CascadedController
from quad_mj.eval.evaluation import TABLE2_TARGETS, beats_table2, nominal_pitch_flight
from quad_mj.eval.metrics import PAPER_SAC_STAGE2, format_table
from quad_mj.rl import checkpoint as ckpt
from quad_mj.tasks.task import get_task


def run_dirs(campaign: Path) -> list[Path]:
    """The pitch runs under ``campaign`` (any depth)."""
    runs = sorted(p.parent for p in campaign.rglob(ckpt.BEST_POLICY))
    return [r for r in runs if ckpt.run_config(r)["task"] == "pitch"]


def evaluate_run(run: Path, seconds: float) -> dict:
    cfg = ckpt.run_config(run)
    task = ckpt.run_task(run)
    best = ckpt.safe_torch_load(run / ckpt.BEST_POLICY)
    summary = json.loads((run / "summary.json").read_text()) if (run / "summary.json").is_file() else {}
    metrics = nominal_pitch_flight(ckpt.load_policy(run, task), task, seconds)
    return {"run": str(run), "init": "warm" if cfg.get("init_from") else "scratch",
            "algo": cfg["algo"]["name"], "seed": cfg["seed"],
            "best_eval_return": float(best["evaluation"].get("eval_return_mean", float("nan"))),
            "best_at_wall_time": float(best["evaluation"].get("wall_time", float("nan"))),
            "best_at_env_steps": int(best["evaluation"].get("env_steps", 0)),
            "action_repeat": task.action_repeat,
            "trained_wall_time": summary.get("wall_time"), "metrics": metrics,
            "beats": beats_table2(metrics)}


def plot_flights(picks: dict, seconds: float, out: Path) -> None:
    """x(t), z(t) and the distance to the goal of Table II's flight, one line per policy."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from quad_mj.eval.evaluation import fly

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for name, source in picks.items():
        if isinstance(source, str):
            task = ckpt.run_task(source)
            policy = ckpt.load_policy(source, task)
        else:
            task, policy = "pitch", source
        f = fly(policy, task, 1, start=(0.0, 0.0, 0.0), horizon=seconds)[0]
        t, p = f["time"], f["position"]
        axes[0].plot(t, p[:, 0], label=name)
        axes[1].plot(t, p[:, 2], label=name)
        axes[2].semilogy(t, np.maximum(np.linalg.norm(p - f["goal"], axis=1), 1e-4), label=name)
    for ax, label in zip(axes, ("x (m)", "z (m)", "distance to goal (m)")):
        ax.set_xlabel("time (s)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[2].axhline(TABLE2_TARGETS["final_error"], color="k", ls=":", lw=1, label="paper's final error")
    radius = get_task("pitch").goal_radius
    axes[2].axhline(radius, color="grey", ls="--", lw=1, label=f"goal ball {radius:g} m")
    axes[2].legend(fontsize=7)
    fig.suptitle("Table II flight: (0, 0, 0) to (1, 0, 1) m")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)


def fmt(v, spec=".3f"):
    return "never" if v is None else format(v, spec)


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("campaign", type=Path)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--plot", type=Path, default=None, help="PNG of the flights of the best SAC, "
                        "the closest run beating Table II and the baseline")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    rows = [evaluate_run(r, args.seconds) for r in run_dirs(args.campaign)]
    if not rows:
        raise SystemExit(f"no runs with {ckpt.BEST_POLICY} under {args.campaign}")
    rows.sort(key=lambda r: (r["init"], r["algo"], r["seed"]))

    print(f"Table II flight, {args.seconds:g} s; paper's best SAC: final error "
          f"{TABLE2_TARGETS['final_error']} m, reach 0.10 m at {TABLE2_TARGETS['t_reach_0_10']} s, "
          f"RMSE 3D {TABLE2_TARGETS['rmse_3d']} m\n")
    print("| init | algo | seed | best policy at: wall time (s) | decisions | final error (m) | "
          "reach 0.10 m (s) | RMSE 3D (m) | beats all three |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---|")
    for r in rows:
        m = r["metrics"]
        print(f"| {r['init']} | {r['algo']} | {r['seed']} | {r['best_at_wall_time']:.0f} | "
              f"{r['best_at_env_steps']:,} | {m['final_error']:.3f} | {fmt(m['t_reach_0_10'])} | "
              f"{m['rmse_3d']:.3f} | {'yes' if r['beats']['all'] else 'no'} |")
    print("\n| init | algo | runs beating Table II | median final error (m) |")
    print("|---|---|---:|---:|")
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["init"], r["algo"]), []).append(r)
    for (init, algo), members in sorted(groups.items()):
        errs = sorted(r["metrics"]["final_error"] for r in members)
        print(f"| {init} | {algo} | {sum(r['beats']['all'] for r in members)} / {len(members)} | "
              f"{errs[len(errs) // 2]:.3f} |")

    sac = [r for r in rows if r["algo"] == "sac"]
    best = max(sac, key=lambda r: r["best_eval_return"]) if sac else None
    baseline = nominal_pitch_flight(CascadedController(get_task("pitch")), "pitch", args.seconds)
    if best is not None:
        print(f"\nBest SAC agent (highest training evaluation return): {best['run']}, "
              f"best policy found after {best['best_at_wall_time']:.0f} s of training\n")
        print(format_table(best["metrics"], [PAPER_SAC_STAGE2, baseline],
                           names=("SAC (this run)", "paper, best SAC", "cascaded controller")))
    if args.plot:
        picks = {"cascaded controller": CascadedController(get_task("pitch"))}
        if best is not None:
            picks[f"best SAC ({best['init']}, seed {best['seed']})"] = best["run"]
        beating = [r for r in rows if r["beats"]["all"]]
        if beating:
            top = min(beating, key=lambda r: r["metrics"]["final_error"])
            picks[f"closest run beating Table II ({top['algo']}, {top['init']}, seed {top['seed']})"] = top["run"]
        plot_flights(picks, args.seconds, args.plot)
        print(f"wrote {args.plot}")
    result = {"rows": rows, "best_sac": best and best["run"], "baseline": baseline}
    if args.json:
        args.json.write_text(json.dumps(result, indent=2, default=str))
        print(f"\nwrote {args.json}")
    return result


if __name__ == "__main__":
    main()
