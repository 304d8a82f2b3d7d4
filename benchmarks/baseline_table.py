"""Table II for the cascaded baseline controller (docs/results.md, "Baseline controller").

    .venv/bin/python benchmarks/baseline_table.py                  # the tables, as Markdown
    .venv/bin/python benchmarks/baseline_table.py --json out.json  # and every number as JSON

1. Pitch (Stage 2) from the nominal start (0, 0, 0) to (1, 0, 1), 20 s: Table II beside the
   paper's best SAC agent; and the same flight over 30 s, the duration the paper's row implies
   (path length / mean speed = 3.058 / 0.102 = 30 s), for the mean speed.
2. For hover, pitch and goal3d: the aggregate over ``--episodes`` starts (and goals) drawn from
   the task's samplers exactly as the env draws its first episodes for ``--seed``
   (:func:`quad_mj.eval.rollouts.sample_starts`), each flown for ``--seconds``.

3. ``--sweep``: the pitch-stage pole sweep behind the default poles (four poles at -w, the
   tilt-rate limit at the torque's angular acceleration): failures (final error > 0.10 m or
   out of bounds) over 40 starts (seed 1), with the nominal airframe and with +50 % inertia
   in the plant the controller does not know of.

Success = the env's success (dwelt ``task.dwell_time`` in the ``task.goal_radius`` ball);
crashed = out of bounds or diverged.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from quad_mj.sim.airframe import Airframe
from quad_mj.eval.control import CascadedController
from quad_mj.eval.metrics import PAPER_SAC_STAGE2, aggregate, format_table, table2_metrics
from quad_mj.eval.rollouts import dwelt_in_goal, episodes, fly_batch, fly_to_goal, sample_starts
from quad_mj.tasks.task import get_task


def episode_metrics(ep: dict, task) -> dict:
    m = table2_metrics(ep["time"], ep["position"], ep["goal"], crashed=ep["crashed"])
    m["crashed"] = ep["crashed"]
    m["success"] = (not ep["crashed"]) and dwelt_in_goal(ep["distance"], task.goal_radius,
                                                        task.dwell_steps)
    return m


def nominal_pitch(seconds: float) -> dict:
    task = get_task("pitch")
    ep = fly_to_goal(CascadedController(task), task, (0.0, 0.0, 0.0), (1.0, 0.0, 1.0), seconds)
    return episode_metrics(ep, task)


def task_aggregate(name: str, num: int, seed: int, seconds: float) -> tuple[dict, list[dict]]:
    task = get_task(name)
    starts, goals = sample_starts(task, num, seed)
    rec = fly_batch(CascadedController(task), task, starts, goals, seconds)
    per_episode = [episode_metrics(ep, task) for ep in episodes(rec)]
    agg = aggregate(per_episode)
    agg["max_final_error"] = max(m["final_error"] for m in per_episode)
    reach = [m["t_reach_0_10"] for m in per_episode if m["t_reach_0_10"] is not None]
    agg["max_t_reach_0_10"] = max(reach) if reach else None
    return agg, per_episode


def pitch_pole_sweep(omegas=(1.0, 1.1, 1.2, 1.3, 1.4, 1.6, 1.8), num=40, seed=1,
                     seconds=20.0) -> list[dict]:
    task = get_task("pitch")
    starts, goals = sample_starts(task, num, seed)
    heavy = Airframe(inertia=tuple(1.5 * j for j in Airframe().inertia))
    rows = []
    for w in omegas:
        c = CascadedController(task, xy_poles=(-w,) * 4)
        row = {"omega": w}
        for label, airframe in (("nominal", None), ("inertia_x1.5", heavy)):
            rec = fly_batch(c, task, starts, goals, seconds, airframe=airframe)
            ms = [episode_metrics(ep, task) for ep in episodes(rec)]
            row[f"failures_{label}"] = sum(m["crashed"] or m["final_error"] > 0.10 for m in ms)
            reach = [m["t_reach_0_10"] for m in ms if m["t_reach_0_10"] is not None]
            row[f"mean_reach_{label}"] = float(np.mean(reach)) if reach else None
        rows.append(row)
    return rows


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--json", help="also write every number to this JSON file")
    parser.add_argument("--sweep", action="store_true", help="also run the pitch pole sweep")
    args = parser.parse_args(argv)

    t0 = time.perf_counter()
    results = {"args": vars(args), "paper_sac_stage2": PAPER_SAC_STAGE2}
    results["pitch_nominal"] = nominal_pitch(args.seconds)
    results["pitch_nominal_30s"] = nominal_pitch(30.0)
    print(f"## Pitch, nominal start (0, 0, 0) -> (1, 0, 1), {args.seconds:g} s\n")
    print(format_table(results["pitch_nominal"], PAPER_SAC_STAGE2,
                       names=("cascaded controller", "paper, best SAC")))
    print(f"\nSame flight over 30 s: mean speed {results['pitch_nominal_30s']['mean_speed']:.3f} m/s, "
          f"path length {results['pitch_nominal_30s']['path_length']:.3f} m, final error "
          f"{results['pitch_nominal_30s']['final_error']:.2e} m\n")
    names = ("pitch", "hover", "goal3d")
    for name in names:
        agg, per_episode = task_aggregate(name, args.episodes, args.seed, args.seconds)
        results[f"{name}_aggregate"] = agg
        results[f"{name}_episodes"] = per_episode
    aggs = [results[f"{name}_aggregate"] for name in names]
    print(f"## Mean over {args.episodes} starts of each task's distribution (seed {args.seed}), "
          f"{args.seconds:g} s\n")
    print(format_table(aggs[0], aggs[1:], names=names))
    print()
    for name, agg in zip(names, aggs):
        latest = agg["max_t_reach_0_10"]
        print(f"- {name}: worst final error {agg['max_final_error']:.2e} m; latest 0.10 m reach "
              f"{'never' if latest is None else f'{latest:.3f} s'}")
    print()
    for name in ("hover", "pitch", "goal3d"):
        c = CascadedController(name)
        print(f"gains {name}: {c.gains}; cascade k_xy {np.round(c.k_xy, 4).tolist()} "
              f"(5th pole {c.extra_pole_xy.real:.3f}), k_z {np.round(c.k_z, 4).tolist()} "
              f"(3rd pole {c.extra_pole_z.real:.3f})")
    if args.sweep:
        results["pitch_pole_sweep"] = pitch_pole_sweep()
        print("\n## Pitch pole sweep: failures / 40 starts (seed 1), mean 0.10 m reach time\n")
        print("| poles | nominal: failures | nominal: reach (s) | +50 % inertia: failures | "
              "+50 % inertia: reach (s) |")
        print("|---|---:|---:|---:|---:|")
        for r in results["pitch_pole_sweep"]:
            print(f"| 4 x -{r['omega']:g} | {r['failures_nominal']} | {r['mean_reach_nominal']:.2f} | "
                  f"{r['failures_inertia_x1.5']} | {r['mean_reach_inertia_x1.5']:.2f} |")
    print(f"\n(wall time {time.perf_counter() - t0:.1f} s)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1, default=str)
    return results


if __name__ == "__main__":
    main()
