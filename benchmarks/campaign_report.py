"""Summarize a training campaign (e.g. experiments/recipes/stage1_fast.sh) as a markdown table.

    python benchmarks/campaign_report.py runs/stage1_fast [--plot docs/img/stage1_curves.png]

One row per run (algo, seed): whether and when it met the stage criterion (episodes, env steps,
wall time), its last evaluation, and where it stopped; then per algorithm the median time to
the criterion over the seeds that met it.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
from pathlib import Path

import yaml


def load(run: Path) -> dict | None:
    if not (run / "summary.json").is_file():
        return None
    summary = json.loads((run / "summary.json").read_text())
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    evals = list(csv.DictReader(open(run / "eval.csv"))) if (run / "eval.csv").is_file() else []
    return {"run": run.name, "algo": cfg["algo"]["name"], "seed": cfg["seed"], "task": cfg["task"],
            "summary": summary, "evals": evals}


def fmt(value, spec=",.0f"):
    return "-" if value is None else format(value, spec)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("campaign")
    parser.add_argument("--plot", default=None)
    args = parser.parse_args()
    runs = [r for r in (load(p) for p in sorted(Path(args.campaign).iterdir()) if p.is_dir()) if r]
    print("| algo | seed | criterion met at: episodes | env steps | wall time (s) | last eval: final error mean / max (m) | crash rate | stopped |")
    print("|---|---:|---:|---:|---:|---|---:|---|")
    by_algo: dict[str, list] = {}
    for r in sorted(runs, key=lambda r: (r["algo"], r["seed"])):
        s, solved = r["summary"], r["summary"]["solved_at"]
        last = r["evals"][-1] if r["evals"] else {}
        err = (f"{float(last['eval_final_error_mean']):.3f} / {float(last['eval_final_error_max']):.3f}"
               if last else "-")
        print(f"| {r['algo']} | {r['seed']} | {fmt(solved and solved['episodes'])} | "
              f"{fmt(solved and solved['env_steps'])} | {fmt(solved and solved['wall_time'], '.0f')} | {err} | "
              f"{fmt(last and float(last['eval_crash_rate']), '.0%')} | {s['stop_reason']} after "
              f"{s['episodes']} episodes, {s['wall_time']:.0f} s |")
        by_algo.setdefault(r["algo"], []).append(solved)
    print()
    print("| algo | seeds meeting the criterion | median wall time to it (s) | median env steps to it |")
    print("|---|---:|---:|---:|")
    for algo, solved in sorted(by_algo.items()):
        ok = [s for s in solved if s]
        med_t = statistics.median(s["wall_time"] for s in ok) if ok else None
        med_n = statistics.median(s["env_steps"] for s in ok) if ok else None
        print(f"| {algo} | {len(ok)} / {len(solved)} | {fmt(med_t, '.0f')} | {fmt(med_n)} |")
    if args.plot:
        from quad_mj.viz.plots import plot_training
        print(f"\nwrote {plot_training([Path(args.campaign)], args.plot)}")


if __name__ == "__main__":
    main()
