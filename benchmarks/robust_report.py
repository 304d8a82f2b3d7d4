"""A results file from the run directories of a robust schedule: ``profile=crazyflie_robust``
(docs/results/crazyflie.json), ``profile=crazyflie_wide`` (docs/results/crazyflie_wide.json) or
``profile=robust3d_fast`` (docs/results/robust3d_fast.json).

    bash experiments/recipes/crazyflie_robust.sh runs/cf_robust 1 2 3 4 5     # train, suite, crosscheck
    python benchmarks/robust_report.py runs/cf_robust --recipe crazyflie_robust --json docs/results/crazyflie.json
    for S in 2 3 4 5; do PROFILE=robust3d_fast bash experiments/recipes/robust3d_ramp.sh runs/robust3d_fast/s$S $S; done
    python benchmarks/robust_report.py runs/robust3d_fast --recipe robust3d_fast --json docs/results/robust3d_fast.json
    python docs/results/render.py

Each ``RUNS/sS`` is one training seed S: its ``phases.json`` and each phase's ``summary.json``
give the phases' stop reasons, wall times and decisions; ``robust_suite/metrics.json`` the
robustness suite (held, crashed, median final error); ``nominal_suite/metrics.json``, where
present, the nominal suite; ``l2f/metrics.json`` and ``l2f_hover/metrics.json``, where present,
the L2F crosscheck from L2F's starts and from hover motors. The file's notes, machine and date are
kept from the file given with ``--json`` unless ``--machine`` is given; the numbers are always the
runs'.
"""

from __future__ import annotations

import argparse
import datetime
import json
import statistics
import sys
from pathlib import Path

TARGET = {"held_pct": 90, "crashed_pct": 0, "final_error_median_m": 0.03}
"""The robust suite's target, for either airframe (docs/sim2real.md, docs/crazyflie.md): >= 90 %
held, no crash, median <= 3 cm."""
RECIPES = {
    "crazyflie_robust": {
        "title": "The Crazyflie: profile=crazyflie_robust on its training seeds, its robustness suite and the L2F "
                 "crosscheck",
        "train": lambda runs, seeds: f"bash experiments/recipes/crazyflie_robust.sh {runs} {' '.join(map(str, seeds))}",
        "what": "training wall time per seed, all phases; the suite and the crosschecks add about 10 s each"},
    "crazyflie_wide": {
        "title": "The Crazyflie from wide starts: profile=crazyflie_wide on its training seeds, its robustness suite "
                 "and the L2F crosscheck",
        "train": lambda runs, seeds: (f"PROFILE=crazyflie_wide CROSSCHECK_SEEDS=1,2,3 bash experiments/recipes/crazyflie_robust.sh {runs} "
                                      f"{' '.join(map(str, seeds))}"),
        "what": "training wall time per seed, all phases; the suite and the crosschecks add about 20 s each"},
    "robust3d_fast": {
        "title": "The Table I airframe in 15 minutes: profile=robust3d_fast on its training seeds, its robustness "
                 "suite and the nominal suite",
        "train": lambda runs, seeds: f"PROFILE=robust3d_fast bash experiments/recipes/robust3d_ramp.sh {runs}/sS S",
        "what": "training wall time per seed, all phases; the two suites add about a minute"},
}
"""The recipe of each schedule: the results file's title, its training command, what its wall time is."""
CROSSCHECKS = (("l2f", "l2f"), ("l2f_seed1", "l2f"), ("l2f_seed2", "l2f"), ("l2f_seed3", "l2f"), ("l2f_hover", "hover"))
"""(directory in a seed's run, start_motors) of the crosschecks the recipe flies: L2F's starts of
sampler seed 0 (``l2f``) and, where flown, of seeds 1-3, and the hover-motor starts."""


def _pct(rate: float) -> int:
    return round(100 * float(rate))


def suite_of(metrics: dict) -> dict:
    """Held, crashed (percent) and the median final error [m] of a ``quad-mj eval`` metrics.json."""
    errors = [e["final_error"] for e in metrics["episodes"]]
    return {"held_pct": _pct(metrics["aggregate"]["success_rate"]), "crashed_pct": _pct(metrics["aggregate"]["crash_rate"]),
            "final_error_median_m": round(statistics.median(errors), 4)}


def meets(suite: dict) -> bool:
    return (suite["held_pct"] >= TARGET["held_pct"] and suite["crashed_pct"] <= TARGET["crashed_pct"]
            and suite["final_error_median_m"] <= TARGET["final_error_median_m"])


def crosscheck_of(metrics: dict, start_motors: str) -> dict:
    """One row of ``data.crosscheck`` from a ``quad-mj crosscheck`` metrics.json."""
    def part(aggregate: dict) -> dict:
        return {"held_pct": _pct(aggregate["success_rate"]), "crashed_pct": _pct(aggregate["crash_rate"]),
                "final_error_median_m": round(float(aggregate["final_error_median"]), 4)}
    row = {"l2f": part(metrics["aggregate"]), "dt_s": metrics["crosscheck"]["dt"], "start_motors": start_motors,
           "sampler_seed": int(metrics["crosscheck"]["seed"])}
    if "quad_mj" in metrics:
        row["quad_mj_same_starts"] = part(metrics["quad_mj"]["aggregate"])
        row["same_outcome_pct"] = _pct(metrics["quad_mj"]["same_outcome_rate"])
    return row


def seed_row(run: Path) -> dict:
    """One training seed: its phases, the suite, whether it meets the target, its crosschecks."""
    seed = int(run.name.lstrip("s"))
    state = json.loads((run / "phases.json").read_text())
    if state.get("stop_reason") is None or state.get("current") is not None:
        raise SystemExit(f"{run}: the schedule has not finished (phases.json); run its command again")
    phases = []
    for p in state["phases"]:
        summary = json.loads((Path(p["dir"]) if Path(p["dir"]).is_dir() else run / p["name"]).joinpath(
            "summary.json").read_text())
        phases.append({"name": p["name"], "stop_reason": summary["stop_reason"],
                       "wall_time_s": round(summary["wall_time"]), "decisions": int(summary["env_steps"])})
    suite_file = run / "robust_suite" / "metrics.json"
    if not suite_file.is_file():
        raise SystemExit(f"{run}: no robust_suite/metrics.json; run quad-mj eval checkpoint={run} suite=robust "
                         f"out={run}/robust_suite")
    suite = suite_of(json.loads(suite_file.read_text()))
    row = {"seed": seed, "phases": phases, "suite": suite, "meets_target": meets(suite),
           "training_s": sum(p["wall_time_s"] for p in phases), "decisions": sum(p["decisions"] for p in phases)}
    nominal_file = run / "nominal_suite" / "metrics.json"
    if nominal_file.is_file():
        nominal = json.loads(nominal_file.read_text())
        row["nominal_suite"] = suite_of(nominal) | {
            "final_error_max_m": round(max(e["final_error"] for e in nominal["episodes"]), 4)}
    checks = [crosscheck_of(json.loads((run / d / "metrics.json").read_text()), motors)
              for d, motors in CROSSCHECKS if (run / d / "metrics.json").is_file()]
    if checks:
        row["crosscheck"] = checks
    return row


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    parser.add_argument("runs", type=Path, help="the directory holding one sS run directory per training seed")
    parser.add_argument("--recipe", choices=sorted(RECIPES), required=True,
                        help="the schedule the runs trained: its profile's name")
    parser.add_argument("--json", type=Path, required=True,
                        help="the results file to write (docs/results/crazyflie.json, docs/results/robust3d_fast.json)")
    parser.add_argument("--machine", help="what the runs ran on, and what ran beside them")
    args = parser.parse_args(argv)
    runs = sorted((p for p in args.runs.glob("s*") if (p / "phases.json").is_file()),
                  key=lambda p: int(p.name.lstrip("s")))
    if not runs:
        raise SystemExit(f"{args.runs}: no sS run directories with a phases.json")
    rows = [seed_row(r) for r in runs]
    old = json.loads(args.json.read_text()) if args.json.is_file() else {}
    seeds = [r["seed"] for r in rows]
    recipe = RECIPES[args.recipe]
    out = {
        "title": old.get("title", recipe["title"]),
        "command": [recipe["train"](args.runs, seeds),
                    f"python benchmarks/robust_report.py {args.runs} --recipe {args.recipe} --json {args.json}"],
        "seeds": seeds,
        "wall_time": {"per_seed_s": [r["training_s"] for r in rows], "what": recipe["what"]},
        "decisions": {"per_seed": [r["decisions"] for r in rows]},
        "machine": args.machine or old.get("machine"),
        "date": old.get("date") if args.machine is None and old.get("date") else datetime.date.today().isoformat(),
        "notes": old.get("notes", []),
        "data": {"seeds": rows, "target": TARGET},
    }
    if out["machine"] is None:
        raise SystemExit("give --machine: what the runs ran on and what ran beside them")
    args.json.write_text(json.dumps(out, indent=2) + "\n")
    met = sum(r["meets_target"] for r in rows)
    print(f"wrote {args.json}: target met on {met} of {len(rows)} seeds")
    return 0


if __name__ == "__main__":
    sys.exit(main())
