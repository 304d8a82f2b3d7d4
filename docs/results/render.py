"""The results tables of the docs, rendered from the JSON files beside this script.

    python docs/results/render.py            # rewrite every results block of docs/**/*.md and README.md
    python docs/results/render.py --check    # write nothing; exit 1 listing the blocks that differ

A page holds a results block as

    <!-- results:NAME -->
    ...generated: do not edit...
    <!-- /results:NAME -->

and NAME is one of :data:`BLOCKS`. Each block is made from one or more files ``docs/results/*.json``
(:data:`SOURCES`); every file records the command lines that produced its numbers, the seeds, the
wall time, the decisions (environment steps), the machine and the date (:data:`REQUIRED`), with a
``notes`` list saying why a field is null. The block ends with that record, so a page shows the
current results and where they came from; how they came about over time is docs/results-log.md and
CHANGELOG.md. To change a number, change its JSON file and run this script.
tests/test_docs_results.py runs the check.

Figures are not drawn here: a file's ``figures`` name each PNG and the script that draws it.
The script needs only the standard library.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
from functools import lru_cache
from pathlib import Path
from typing import Callable

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
REQUIRED = ("title", "command", "seeds", "wall_time", "decisions", "machine", "date", "notes", "data")
"""The keys every results file holds (null where unknown, and then a note says so)."""

OPEN = re.compile(r"<!-- results:([a-z0-9_-]+) -->")
BLOCK = re.compile(r"(<!-- results:([a-z0-9_-]+) -->)\n(.*?)(<!-- /results:\2 -->)", re.S)
ALGO_NAMES = {"ddpg": "DDPG", "td3": "TD3", "sac": "SAC", "ppo": "PPO"}
SUPERSCRIPTS = "¹²³⁴⁵⁶⁷⁸⁹"
TABLE2_ROWS = (
    ("RMSE X (m)", "rmse_x"), ("RMSE Y (m)", "rmse_y"), ("RMSE Z (m)", "rmse_z"), ("RMSE 3D (m)", "rmse_3d"),
    ("MAE X (m)", "mae_x"), ("MAE Y (m)", "mae_y"), ("MAE Z (m)", "mae_z"), ("MAE 3D (m)", "mae_3d"),
    ("Steady-state RMS, last 1 s (m)", "ss_rms"), ("Steady-state mean, last 1 s (m)", "ss_mean"),
    ("First enter 0.5 m band (s)", "t_enter_0_5"), ("Settle time, stay within 0.05 m (s)", "t_settle_0_05"),
    ("Reach goal 0.10 m (s)", "t_reach_0_10"), ("Path length (m)", "path_length"),
    ("Mean speed (m/s)", "mean_speed"), ("Peak speed (m/s)", "peak_speed"),
    ("Final position (x, y, z) (m)", "final_position"), ("Final position error (m)", "final_error"),
    ("Success rate", "success_rate"), ("Crash rate", "crash_rate"), ("Episodes", "num_episodes"),
)
"""Table II's rows as quad_mj.eval.metrics.format_table prints them (label, key)."""


# ---- the files -----------------------------------------------------------------------------------

@lru_cache(maxsize=None)
def load(name: str) -> dict:
    """``docs/results/NAME.json``."""
    return json.loads((HERE / f"{name}.json").read_text())


def result_files() -> list[Path]:
    return sorted(HERE.glob("*.json"))


def missing_keys(record: dict) -> list[str]:
    """The :data:`REQUIRED` keys a results file lacks."""
    return [k for k in REQUIRED if k not in record]


# ---- formatting ----------------------------------------------------------------------------------

def table(head: list[str], rows: list[list[str]], align: str) -> str:
    """A Markdown table; ``align`` has one letter per column, l or r."""
    rule = ["---" if a == "l" else "---:" for a in align]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(rule) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def num(x: float, digits: int = 3) -> str:
    return f"{x:.{digits}f}"


def pct(x) -> str:
    return "-" if x is None else f"{x:g} %"


def metres(x, digits: int = 3) -> str:
    return "-" if x is None else f"{x:.{digits}f} m"


def cm(x, digits: int = 1) -> str:
    return "-" if x is None else f"{x * 100:.{digits}f} cm"


def mm(x, digits: int = 1) -> str:
    return "-" if x is None else f"{x * 1000:.{digits}f} mm"


def cm_short(x) -> str:
    """Centimetres to at most two decimals, trailing zeros dropped: 2.97 cm, 2.8 cm."""
    return "-" if x is None else f"{round(x * 100, 2):g} cm"


def seconds(x) -> str:
    return "-" if x is None else f"{x:.0f} s"


def kilo(x) -> str:
    return "-" if x is None else f"{x / 1e3:,.0f}k"


def mega(x, digits: int = 1) -> str:
    return "-" if x is None else f"{x / 1e6:.{digits}f}M"


def rate(x) -> str:
    return f"{x:,.0f}" if x >= 10 else f"{x:g}"


def span(values: list[float], fmt: Callable) -> str:
    lo, hi = min(values), max(values)
    return fmt(lo) if lo == hi else f"{fmt(lo).split(' ')[0]}-{fmt(hi)}"


def seed_list(seeds) -> str:
    """0, 1, 2, 3, 4 -> '0-4'; 0, 1, 3 -> '0, 1, 3'."""
    seeds = sorted(seeds)
    if len(seeds) > 2 and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}-{seeds[-1]}"
    return ", ".join(map(str, seeds))


def seeds_text(seeds) -> str | None:
    if seeds is None:
        return None
    if isinstance(seeds, dict):
        return "; ".join(f"{k.replace('_', ' ')} {seed_list(v)}" for k, v in seeds.items())
    return seed_list(seeds)


def link(page: Path, name: str) -> str:
    path = os.path.relpath(HERE / f"{name}.json", page.parent).replace(os.sep, "/")
    return f"[{name}.json]({path})"


def day_text(date: str) -> str:
    """A record's date as the page shows it: the days, without times of day (the JSON keeps them)."""
    return re.sub(r"\s*\d{1,2}:\d{2}(?:\s*-\s*\d{1,2}:\d{2})?\s*UTC", "", str(date))


def machine_text(machine: str) -> str:
    """A record's machine as the page shows it: the machine itself; what else ran on it and the
    load stay in the JSON."""
    head = str(machine).split(";")[0].strip()
    return head + (" (what else ran: in the file)" if ";" in str(machine) or "load" in str(machine) else "")


def source(page: Path, *names: str) -> str:
    """The record a block ends with: the files, their commands, seeds, machine and date."""
    parts = []
    for name in names:
        record = load(name)
        text = link(page, name)
        if record["command"]:
            text += ": " + "; ".join(f"`{c}`" for c in record["command"])
        else:
            text += " (no command line recorded: the file's notes say how it was measured)"
        facts = []
        seeds = seeds_text(record["seeds"])
        if seeds:
            single = isinstance(record["seeds"], list) and len(record["seeds"]) == 1
            facts.append(f"seed{'' if single else 's'} {seeds}")
        if record["machine"]:
            facts.append(machine_text(record["machine"]))
        if record["date"]:
            facts.append(day_text(record["date"]))
        parts.append(text + (". " + "; ".join(facts) + "." if facts else "."))
    return "*Source:* " + " ".join(parts)


def metric_cell(value, digits: int = 3) -> str:
    if value is None:
        return "never"
    if isinstance(value, list):
        return "(" + ", ".join(num(v, digits) for v in value) + ")"
    if isinstance(value, int) and not isinstance(value, bool):
        return str(value)
    return num(value, digits)


def metrics_table(columns: list[str], metrics: list[dict]) -> str:
    rows = [[label] + [metric_cell(m[key]) for m in metrics]
            for label, key in TABLE2_ROWS if any(key in m for m in metrics)]
    return table(["Metric"] + columns, rows, "l" + "r" * len(columns))


# ---- the blocks ----------------------------------------------------------------------------------

def stage_titles() -> dict[str, str]:
    return {s["task"]: s["title"] for s in load("matrix")["data"]["stages"]}


def cell_time(c: dict) -> str:
    if c.get("time_median_range_s"):
        return span(c["time_median_range_s"], seconds)
    return seconds(c["time_median_s"])


def cell_decisions(c: dict) -> str:
    if c.get("decisions_median_range"):
        lo, hi = c["decisions_median_range"]
        return f"{lo / 1e3:,.0f}-{kilo(hi)}"
    return kilo(c["decisions_median"])


def cell_final_error(c: dict) -> str:
    if c.get("final_error_median_range_m") and c["final_error_median_m"] is None:
        lo, hi = c["final_error_median_range_m"]
        return f"{num(lo)}-{num(hi)} / {metres(c['final_error_max_m'])}"
    return f"{num(c['final_error_median_m'])} / {metres(c['final_error_max_m'])}"


def cell_load(c: dict) -> str:
    load_ = c["load"]
    return "; ".join(f"{x:.1f}" for x in load_) if isinstance(load_, list) else f"{load_:.1f}"


def block_matrix(page: Path) -> str:
    titles = stage_titles()
    rows, notes = [], []
    for c in load("matrix")["data"]["cells"]:
        mark = ""
        if c.get("footnote"):
            notes.append(c["footnote"])
            mark = " " + SUPERSCRIPTS[len(notes) - 1]
        met = f"{len(c['seeds_met'])}/{len(c['seeds'])} ({', '.join(map(str, c['seeds_met']))}){mark}"
        rows.append([titles[c["task"]], ALGO_NAMES[c["algo"]], met, cell_time(c), cell_decisions(c),
                     cell_final_error(c), cell_load(c)])
    text = table(["stage", "algorithm", "seeds meeting the criterion", "median time to it",
                  "median decisions to it", "final error median / max", "load (1-min avg)"], rows, "llrrrrr")
    text += "\n\n" + "\n".join(f"{SUPERSCRIPTS[i]} {n}" for i, n in enumerate(notes))
    return text + "\n\n" + source(page, "matrix")


def block_matrix_seeds(page: Path) -> str:
    titles = stage_titles()
    spread, rows = [], []
    for c in load("matrix")["data"]["cells"]:
        name = f"{titles[c['task']]}, {ALGO_NAMES[c['algo']]}"
        if c.get("time_range_s"):
            extra = ""
            for v in c.get("variants", []):
                extra = (f"; with `{v['override']}`: {len(v['seeds_met'])}/5, median {seconds(v['time_median_s'])}, "
                         f"{span(v['time_range_s'], seconds)}")
            spread.append([name, span(c["time_range_s"], lambda x: f"{x:g} s") + extra])
        grouped = set()
        for g in c.get("groups", []):
            grouped |= set(g["seeds"])
            rows.append([name, ", ".join(map(str, g["seeds"])), "in training", f"median {seconds(g['time_median_s'])}",
                         f"median {kilo(g['decisions_median'])}",
                         f"Table II final error median {metres(g['final_error_median_m'])}"])
        for s in c.get("per_seed") or []:
            if s["seed"] in grouped:
                continue
            if c["task"] == "pitch":
                held = f"Table II final error {metres(s['final_error_m'])}" if s.get("final_error_m") else "-"
            else:
                held = f"{pct(s['held_pct'])} / {pct(s['crashed_pct'])} / {cm(s['final_error_median_m'])}"
            if not s["met"]:
                met = "no"
            else:
                met = "in training" if s["met_in_training"] else "held-out check only"
            rows.append([name, str(s["seed"]), met, seconds(s["time_s"]), kilo(s["decisions"]), held])
    text = table(["cell", "time to the criterion over the seeds"], spread, "lr")
    text += "\n\n" + table(["cell", "seed", "criterion met", "time to it", "decisions to it",
                            "held-out: held / crashed / final error median"], rows, "lrlrrr")
    return text + "\n\n" + source(page, "matrix")


def block_offpolicy_ablation(page: Path) -> str:
    rows = []
    for r in load("offpolicy_ablation")["data"]["rows"]:
        held = f"{pct(r['held_pct'])} / {pct(r['crashed_pct'])} / {cm(r['final_error_median_m'])}"
        held += " (met)" if r["met_held_out"] else ""
        training = ("not met" if r["criterion_in_training_s"] is None else
                    f"{seconds(r['criterion_in_training_s'])}, {kilo(r['criterion_in_training_decisions'])}")
        rows.append([f"`{r['variant']}`", str(r["seed"]), held, training,
                     f"{kilo(r['decisions'])}, {r['updates'] / 1e3:.1f}k", f"{r['load']:.1f}"])
    text = table(["variant", "seed", "held-out: held / crashed / median final error", "criterion in training",
                  "decisions, updates in the budget", "load"], rows, "lrlrrr")
    return text + "\n\n" + source(page, "offpolicy_ablation")


def block_table2(page: Path) -> str:
    d = load("table2")["data"]
    return metrics_table(d["columns"], d["metrics"]) + "\n\n" + source(page, "table2")


def block_baseline_table2(page: Path) -> str:
    d = load("baseline")["data"]["table2"]
    return metrics_table(d["columns"], d["metrics"]) + "\n\n" + source(page, "baseline")


def block_baseline_aggregate(page: Path) -> str:
    data = load("baseline")["data"]
    d, worst = data["aggregate"], data["exact"]["worst_case"]
    text = metrics_table(d["columns"], d["metrics"])
    text += ("\n\nWorst cases over the 20: " + "; ".join(
        f"{task} final error {w['final_error_m']:g} m, latest 0.10 m reach {w['latest_reach_0_10_s']:.2f} s"
        for task, w in worst.items()) + ". Every flight reached every band. The goal3d final position is the "
        "mean of random goals and means nothing on its own.")
    return text + "\n\n" + source(page, "baseline")


def block_baseline_poles(page: Path) -> str:
    sweep = load("baseline")["data"]["pole_sweep"]
    rows = []
    for r in sweep["rows"]:
        cells = [f"4 × {r['pole']:.1f}", str(r["nominal_failures"]), f"{r['nominal_reach_s']:.2f}",
                 str(r["inertia_failures"]), f"{r['inertia_reach_s']:.2f}"]
        if r["pole"] == sweep["chosen"]:
            cells = [f"**{c}**" for c in cells]
        rows.append(cells)
    text = table(["poles (rad/s)", "nominal: failures", "nominal: reach 0.10 m (s)", "+50 % inertia: failures",
                  "+50 % inertia: reach 0.10 m (s)"], rows, "lrrrr")
    return text + "\n\n" + source(page, "baseline")


def block_precision(page: Path) -> str:
    rows = [[str(r["seed"]), f"{seconds(r['criterion_s'])}, {mega(r['criterion_decisions'], 2)} decisions",
             pct(r["held_pct"]), pct(r["crashed_pct"]), mm(r["final_error_median_m"]), mm(r["final_error_max_m"])]
            for r in load("precision")["data"]["rows"]]
    text = table(["seed", "criterion met at", "held", "crashed", "median final error", "max final error"],
                 rows, "rlrrrr")
    stopped = load("precision")["data"]["stopped_at_criterion"]
    text += (f"\n\nStopped at the criterion instead (the matrix's Stage 3 PPO, seeds {seed_list(stopped['seeds'])}): "
             f"median final error {span(stopped['final_error_median_range_m'], cm)}.")
    return text + "\n\n" + source(page, "precision")


def schedule_seeds(d: dict) -> str:
    """The per-seed table of a robust schedule's results file (benchmarks/robust_report.py): each
    phase's wall time (the first with its stop reason), the decisions, the suite, the target."""
    target = d["target"]
    names = [p["name"] for p in d["seeds"][0]["phases"]]
    nominal_suite = any("nominal_suite" in r for r in d["seeds"])
    rows = []
    for r in d["seeds"]:
        phase = {p["name"]: p for p in r["phases"]}
        s = r["suite"]
        cells = [str(r["seed"]), f"{seconds(phase[names[0]]['wall_time_s'])} ({phase[names[0]]['stop_reason']})"]
        cells += [seconds(phase[n]["wall_time_s"]) if n in phase else "-" for n in names[1:]]
        cells += [mega(r["decisions"], 2), pct(s["held_pct"]), pct(s["crashed_pct"]), cm(s["final_error_median_m"])]
        if nominal_suite:
            nom = r.get("nominal_suite")
            cells.append(f"{pct(nom['held_pct'])}, {mm(nom['final_error_median_m'])}" if nom else "-")
        rows.append(cells + ["yes" if r["meets_target"] else "no"])
    head = ["seed", *(f"{n} phase" for n in names), "decisions", "held", "crashed", "median final error"]
    head += ["nominal suite: held, median"] if nominal_suite else []
    text = table(head + ["meets the target"], rows, "l" + "r" * (len(names) + 4) + "l" * (1 + nominal_suite))
    met = sum(r["meets_target"] for r in d["seeds"])
    return (text + f"\n\nThe target: {pct(target['held_pct'])} held, no crash, median final error at most "
            f"{cm(target['final_error_median_m'])}; met on {met} of {len(d['seeds'])} seeds.")


def block_robust3d_fast(page: Path) -> str:
    return schedule_seeds(load("robust3d_fast")["data"]) + "\n\n" + source(page, "robust3d_fast")


def block_crazyflie(page: Path, name: str = "crazyflie") -> str:
    d = load(name)["data"]
    text = schedule_seeds(d) + "\n\n"

    def outcome(part: dict) -> str:
        return f"{pct(part['held_pct'])} / {pct(part['crashed_pct'])} / {cm(part['final_error_median_m'])}"

    checks = [(r["seed"], c) for r in d["seeds"] for c in r.get("crosscheck", [])]
    if checks:
        sampler = any(c.get("sampler_seed", 0) for _, c in checks)   # more than seed 0 of L2F's sampler
        rows = [[str(seed), c["start_motors"], *([str(c.get("sampler_seed", 0))] if sampler else []), outcome(c["l2f"]),
                 outcome(c["quad_mj_same_starts"]) if "quad_mj_same_starts" in c else "-",
                 pct(c["same_outcome_pct"]) if "same_outcome_pct" in c else "-"] for seed, c in checks]
        text += "Each seed's policy in L2F, from 100 of L2F's starts (held / crashed / median final error):\n\n"
        text += table(["seed", "L2F's starts, motors", *(["L2F's sampler seed"] if sampler else []), "in L2F",
                       "in quad_mj, the same starts", "same outcome"], rows, "ll" + "l" * sampler + "rrr")
    return text + "\n\n" + source(page, name)


def block_crazyflie_wide(page: Path) -> str:
    return block_crazyflie(page, "crazyflie_wide")


def suite_cells(s: dict) -> list[str]:
    return [pct(s["held_pct"]), pct(s["crashed_pct"]), metres(s["final_error_median_m"]),
            " / ".join(pct(x) for x in s["held_by_mass_pct"]), " / ".join(pct(x) for x in s["held_pushed_pct"])]


def block_robust_suite(page: Path) -> str:
    d = load("robust")["data"]
    rows = [[r["label"]] + suite_cells(r["suite"]) for r in d["references"]]
    for phase in d["recipe"]["phases"]:
        for s in d["recipe"]["seeds"]:
            label = f"recipe, {phase['label']}, seed {s['seed']}"
            cells = suite_cells(s["phases"][phase["name"]]["suite"])
            if phase["dir"] == "OUT":
                label, cells = f"**{label}**", [f"**{c}**" for c in cells[:3]] + cells[3:]
            rows.append([label] + cells)
    text = table(["policy", "held", "crashed", "median final error", "held, by mass < 0.9 / 0.9-1.1 / > 1.1",
                  "held, pushed no / yes"], rows, "lrrrll")
    return text + "\n\n" + source(page, "robust")


def block_robust_recipe(page: Path) -> str:
    d = load("robust")["data"]
    final = d["recipe"]["phases"][-1]["name"]
    rows = []
    for s in d["recipe"]["seeds"]:
        p = s["phases"][final]
        rows.append([str(s["seed"]), pct(p["suite"]["held_pct"]), pct(p["suite"]["crashed_pct"]),
                     cm_short(p["suite"]["final_error_median_m"]),
                     f"{pct(p['fresh']['held_pct'])} / {pct(p['fresh']['crashed_pct'])} / "
                     f"{cm_short(p['fresh']['final_error_median_m'])}",
                     f"{pct(s['nominal_suite']['held_pct'])}, {mm(s['nominal_suite']['final_error_median_m'])}"])
    pid = next(r for r in d["references"] if r["label"] == "pid_integral, α_T 0.5")
    rows.append(["baseline `pid_integral`, α_T 0.5", pct(pid["suite"]["held_pct"]), pct(pid["suite"]["crashed_pct"]),
                 cm_short(pid["suite"]["final_error_median_m"]),
                 f"{pct(pid['fresh']['held_pct'])} / {pct(pid['fresh']['crashed_pct'])} / "
                 f"{cm_short(pid['fresh']['final_error_median_m'])}", "-"])
    text = table(["training seed", "suite: held", "crashed", "median final error",
                  "fresh draws: held / crashed / median", "nominal suite: held, median"], rows, "lrrrll")
    return text + "\n\n" + source(page, "robust")


def block_robust_ablation(page: Path) -> str:
    rows = [[r["off"], pct(r["held_pct"]), pct(r["crashed_pct"]), cm(r["final_error_median_m"]),
             cm(r["offset_m"]), cm(r["wander_m"])] for r in load("robust_ablation")["data"]["rows"]]
    text = table(["switched off", "held", "crashed", "median final error", "offset", "wander"], rows, "lrrrrr")
    return text + "\n\n" + source(page, "robust_ablation")


def block_speed(page: Path) -> str:
    rows = [[r["section"], r["what"], str(r["n"]), str(r["threads"]), f"{rate(r['rate'])} {r['unit']}",
             f"{r['baseline']} ({rate(r['baseline_rate'])})", f"{r['ratio']:.2f}",
             f"{r['us_per_update']:,.0f}" if "us_per_update" in r else "",
             f"{r['x_limit']:.1f}" if "x_limit" in r else ""]
            for r in load("speed")["data"]["rows"]]
    text = table(["section", "what", "N", "threads", "rate", "baseline", "ratio", "us/update", "x FLOP limit"],
                 rows, "llrrrlrrr")
    return text + "\n\n" + source(page, "speed")


def block_physics_speed(page: Path) -> str:
    d = load("physics_speed")["data"]
    one = table(["one drone, 5 ms Euler", "steps/s", "vs raw Python loop", "vs mj_step nstep (C)"],
                [[r["what"], rate(r["steps_per_s"]), num(r["vs_python_loop"]), num(r["vs_nstep"])]
                 for r in d["one_drone"]], "lrrr")
    batch = table(["N drones", "nthread", "BatchSimulator.step_rpm drone-steps/s", "mujoco.batch.Batch.step drone-steps/s",
                   "ratio"],
                  [[str(r["n"]), str(r["nthread"]), rate(r["batch_simulator"]), rate(r["mujoco_batch"]), num(r["ratio"])]
                   for r in d["batch"]], "rrrrr")
    return one + "\n\n" + batch + "\n\n" + source(page, "physics_speed")


def block_physics_accuracy_speed(page: Path) -> str:
    rows = [[r["model"], r["timestep"], r["integrator"], rate(r["steps_per_s_n1"]), rate(r["drone_steps_per_s_n1024"])]
            for r in load("physics_accuracy_speed")["data"]["rows"]]
    text = table(["motor model", "timestep", "integrator", "steps/s, N=1", "drone-steps/s, N=1024"], rows, "lrlrr")
    return text + "\n\n" + source(page, "physics_accuracy_speed")


def block_offpolicy_speed(page: Path) -> str:
    """The latest round of offpolicy_speed.json (the earlier rounds stay in the file, their story in
    the results log)."""
    rows = []
    for r in load("offpolicy_speed")["data"]["rounds"][-1]["rows"]:
        samples = "-" if r["samples_2"] is None else f"{r['samples_2'] / 1e3:.1f}k"
        rows.append([r["variant"], f"{r['updates_1']:g}", f"{r['updates_2']:g}", samples])
    text = table(["variant", "updates/s, 1 thread", "2 threads", "samples/s, 2 threads"], rows, "lrrr")
    return text + "\n\n" + source(page, "offpolicy_speed")


def block_time_split(page: Path) -> str:
    """Each profile of time_split.json: the share of its samples per part of a step, and, for a
    ``--native`` profile, what the update's samples were doing."""
    out = []
    for p in load("time_split")["data"]["profiles"]:
        total = p["samples"]
        native = p.get("native_frames")
        head = ["part", "share of wall time"] + (["matmul", "thread sync", "dispatch and the rest"] if native else [])
        rows = []
        for part, n in p["parts"].items():
            row = [part, f"{100 * n / total:.1f} %"]
            if native:
                c = p["native"].get(part)
                keys = ("matmul arithmetic", "thread synchronization", "dispatch, autograd, elementwise, allocation")
                row += [f"{100 * c.get(k, 0) / n:.0f} %" for k in keys] if c else ["", "", ""]
            rows.append(row)
        out.append(f"**{p['label']}** (`{p['command']}`; {total:,} samples over {p['seconds']:g} s from its "
                   f"{p['start_s']:g}th second{', native frames' if native else ''}):\n\n" + table(head, rows, "lr" + ("rrr" if native else "")))
    return "\n\n".join(out) + "\n\n" + source(page, "time_split")


def block_learner_levers(page: Path) -> str:
    parts = []
    for name in ("learner_levers_fast", "learner_levers"):     # Stage 1's 64x64 networks, then Stage 3's block
        if not (HERE / f"{name}.json").is_file():
            continue
        doc = load(name)
        rows = [[ALGO_NAMES[r["algo"]], r["variant"], str(r["threads"]), f"{r['updates_per_s']:g}",
                 f"{r['us_per_update']:,}", f"{r['ratio']:.2f}", f"{r['x_limit']:.1f}",
                 f"{r['warm_up_s']:g} s" if "compile" in r["variant"] else ""]
                for r in doc["data"]["rows"]]
        text = f"**{doc['title']}**\n\n" + table(["learner", "variant", "threads", "updates/s", "us/update",
                                                   "vs the trainer's", "x FLOP limit", "warm-up"], rows, "llrrrrrr")
        parts.append(text + "\n\n" + source(page, name))
    return "\n\n".join(parts)


def block_paper_cost(page: Path) -> str:
    d = load("training_costs")["data"]["paper_updates"]
    rows = [[ALGO_NAMES[r["algo"]], f"{r['update_ms']} ms", f"about {r['minutes_per_100_episodes']} min"]
            for r in d["rows"]]
    text = table(["algorithm", "one update ([256, 256], batch 256, one thread)", "100 episodes at one update per step"],
                 rows, "lrr")
    text += (f"\n\nAt that rate Stage 1's 5k episodes take SAC about {d['stage1_days_sac']:g} days and Stage 2's 18k "
             f"about {d['stage2_days_sac']:g} days.")
    return text + "\n\n" + source(page, "training_costs")


def block_checkpoint_cost(page: Path) -> str:
    rows = [[f"{c['transitions']:,}", f"{c['seconds']:g} s", f"{c['megabytes']:g} MB"]
            for c in load("training_costs")["data"]["checkpoints"]]
    text = table(["transitions in the replay buffer", "time to write", "size"], rows, "rrr")
    return text + "\n\n" + source(page, "training_costs")


def block_summary(page: Path) -> str:
    titles = stage_titles()
    cells = load("matrix")["data"]["cells"]
    rows = []
    for stage in load("matrix")["data"]["stages"]:
        mine = [c for c in cells if c["task"] == stage["task"]]
        mine.sort(key=lambda c: (-len(c["seeds_met"]), c["time_median_s"] or (c.get("time_median_range_s") or [0])[0]))
        text = ", ".join(f"{ALGO_NAMES[c['algo']]} {len(c['seeds_met'])}/{len(c['seeds'])} ({cell_time(c)})"
                         for c in mine)
        rows.append([f"{titles[stage['task']]}, 5 seeds per algorithm", stage["criterion"], text])
    prec = load("precision")["data"]["rows"]
    rows.append(["Stage 3 precision: PPO trained 5 minutes", "100 held-out goals",
                 f"{span([r['held_pct'] for r in prec], pct)} held, median final error "
                 f"{span([r['final_error_median_m'] for r in prec], mm)} (seeds {seed_list(r['seed'] for r in prec)})"])
    robust = load("robust")["data"]
    final = robust["recipe"]["phases"][-1]["name"]
    seeds = robust["recipe"]["seeds"]
    suite = [s["phases"][final]["suite"] for s in seeds]
    fresh = [s["phases"][final]["fresh"] for s in seeds]
    target = robust["suite"]["target"]
    rows.append([f"Robust policy: `{robust['recipe']['script']}`",
                 f"the robustness suite, 100 perturbed flights (target {pct(target['held_pct'])} held, no crash, "
                 f"median <= {cm(target['final_error_median_m'], 0)})",
                 f"{span([s['held_pct'] for s in suite], pct)} held, {span([s['crashed_pct'] for s in suite], pct)} "
                 f"crashed, median {span([s['final_error_median_m'] for s in suite], cm)} (training seeds "
                 f"{seed_list(s['seed'] for s in seeds)}); 100 fresh draws: {span([f['held_pct'] for f in fresh], pct)} "
                 f"held, {span([f['crashed_pct'] for f in fresh], pct)} crashed"])
    fast = load("robust3d_fast")["data"]["seeds"]
    rows.append([f"Robust policy in {max(s['training_s'] for s in fast) / 60:.0f} minutes: `profile=robust3d_fast`",
                 "the same suite and target",
                 f"{sum(s['meets_target'] for s in fast)}/{len(fast)} training seeds meet it: "
                 f"{span([s['suite']['held_pct'] for s in fast], pct)} held, "
                 f"{span([s['suite']['crashed_pct'] for s in fast], pct)} crashed, median "
                 f"{span([s['suite']['final_error_median_m'] for s in fast], cm)} (seeds {seed_list(s['seed'] for s in fast)})"])
    pid = next(r for r in robust["references"] if r["label"] == "pid_integral, α_T 0.5")
    rows.append(["Baseline controller with integral action (`policy=pid_integral`, α_T 0.5)", "the same suite",
                 f"{pct(pid['suite']['held_pct'])} held, {pct(pid['suite']['crashed_pct'])} crashed"])
    text = table(["what", "criterion", "result: seeds meeting it (median time to it)"], rows, "lll")
    return text + "\n\n*Source:* " + ", ".join(link(page, n) for n in SOURCES["summary"]) + \
        ": each file holds the commands, seeds, wall times, machine and date of its numbers."


BLOCKS: dict[str, Callable[[Path], str]] = {
    "summary": block_summary,
    "matrix": block_matrix,
    "matrix-seeds": block_matrix_seeds,
    "offpolicy-ablation": block_offpolicy_ablation,
    "table2": block_table2,
    "baseline-table2": block_baseline_table2,
    "baseline-aggregate": block_baseline_aggregate,
    "baseline-poles": block_baseline_poles,
    "precision": block_precision,
    "robust-suite": block_robust_suite,
    "robust-recipe": block_robust_recipe,
    "robust-ablation": block_robust_ablation,
    "bench": block_speed,
    "physics_speed": block_physics_speed,
    "physics_accuracy_speed": block_physics_accuracy_speed,
    "offpolicy-speed": block_offpolicy_speed,
    "paper-cost": block_paper_cost,
    "checkpoint-cost": block_checkpoint_cost,
    "crazyflie": block_crazyflie,
    "crazyflie-wide": block_crazyflie_wide,
    "robust3d-fast": block_robust3d_fast,
    "time-split": block_time_split,
    "learner-levers": block_learner_levers,
}
"""Block name -> its renderer (the page it goes into, for relative links -> Markdown)."""

SOURCES = {
    "summary": ("matrix", "precision", "robust", "robust3d_fast"), "matrix": ("matrix",), "matrix-seeds": ("matrix",),
    "offpolicy-ablation": ("offpolicy_ablation",), "table2": ("table2",), "baseline-table2": ("baseline",),
    "baseline-aggregate": ("baseline",), "baseline-poles": ("baseline",), "precision": ("precision",),
    "robust-suite": ("robust",), "robust-recipe": ("robust",), "robust-ablation": ("robust_ablation",),
    "bench": ("speed",), "physics_speed": ("physics_speed",),
    "physics_accuracy_speed": ("physics_accuracy_speed",), "offpolicy-speed": ("offpolicy_speed",), "paper-cost": ("training_costs",),
    "checkpoint-cost": ("training_costs",), "crazyflie": ("crazyflie",), "crazyflie-wide": ("crazyflie_wide",), "robust3d-fast": ("robust3d_fast",),
    "time-split": ("time_split",), "learner-levers": ("learner_levers", "learner_levers_fast"),
}
"""Block name -> the results files it reads."""


# ---- pages ---------------------------------------------------------------------------------------

def pages(root: Path = ROOT) -> list[Path]:
    """The pages that may hold results blocks: README.md and every docs/**/*.md."""
    found = [root / "README.md"] if (root / "README.md").is_file() else []
    return found + sorted((root / "docs").rglob("*.md"))


def render(name: str, page: Path) -> str:
    """The text between the markers of block ``name`` in ``page``."""
    if name not in BLOCKS:
        raise KeyError(f"unknown results block {name!r}; known: {', '.join(BLOCKS)}")
    return "\n" + BLOCKS[name](page).strip("\n") + "\n\n"


def update(text: str, page: Path) -> tuple[str, list[str]]:
    """``text`` with every results block rendered afresh, and the names of the blocks that changed.
    A marker without its closing marker, or an unknown name, raises ValueError."""
    opened = OPEN.findall(text)
    closed = BLOCK.findall(text)
    if len(opened) != len(closed):
        found = {m[1] for m in closed}
        raise ValueError(f"{page}: results block(s) without a closing <!-- /results:NAME --> marker: "
                         f"{', '.join(n for n in opened if n not in found) or ', '.join(opened)}")
    changed: list[str] = []

    def one(match: re.Match) -> str:
        start, name, body, end = match.groups()
        try:
            new = render(name, page)
        except KeyError as err:
            raise ValueError(f"{page}: {err.args[0]}") from None
        if new != body:
            changed.append(name)
        return start + "\n" + new + end

    return BLOCK.sub(one, text), changed


def check(root: Path = ROOT) -> list[str]:
    """``PAGE: NAME`` for every results block whose text differs from what its files make."""
    out = []
    for page in pages(root):
        _, changed = update(page.read_text(), page)
        out += [f"{page.relative_to(root)}: {name}" for name in changed]
    return out


def write(root: Path = ROOT) -> list[str]:
    """Rewrite every results block; returns ``PAGE: NAME`` for those that changed."""
    out = []
    for page in pages(root):
        text = page.read_text()
        new, changed = update(text, page)
        if changed:
            page.write_text(new)
        out += [f"{page.relative_to(root)}: {name}" for name in changed]
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true",
                        help="write nothing; exit 1 listing the blocks that differ from their files")
    args = parser.parse_args(argv)
    bad = {p.name: missing_keys(json.loads(p.read_text())) for p in result_files()}
    bad = {k: v for k, v in bad.items() if v}
    if bad:
        for name, keys in bad.items():
            print(f"docs/results/{name}: missing {', '.join(keys)}", file=sys.stderr)
        return 2
    try:
        differ = check() if args.check else write()
    except ValueError as err:
        print(err, file=sys.stderr)
        return 2
    if args.check:
        for line in differ:
            print(f"differs from its results file: {line}")
        if differ:
            print("run: python docs/results/render.py", file=sys.stderr)
        return 1 if differ else 0
    for line in differ:
        print(f"rewrote {line}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
