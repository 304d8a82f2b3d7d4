"""The table of the off-policy ablation on Stage 3 (experiments/recipes/offpolicy3d_ablation.sh).

    python benchmarks/ablation_report.py OUT

One row per variant of :data:`quad_mj.rl.ablation.VARIANTS` found in OUT (``OUT/<algo>_s<seed>_<variant>``,
each with the summary.json of its training and the criterion.json of benchmarks/matrix_cell.py):
the held-out goals (seed 777) held and crashed by the best policy, their median final error, when
the training's own criterion was first met (wall time, decisions), what the run did in its budget
(decisions, gradient updates) and the load average over it.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from quad_mj.rl.ablation import VARIANTS

HEADER = ("| variant | seed | held-out: held / crashed / median final error | criterion in training | "
          "decisions, updates in the budget | load |\n|---|---:|---|---|---|---|")


def rows(out: Path) -> list[dict]:
    """The variants of OUT that have both summary.json and criterion.json, in VARIANTS order."""
    found = []
    for variant in VARIANTS:
        for run in sorted(out.glob(f"*_s*_{variant.name}")):
            if not ((run / "summary.json").is_file() and (run / "criterion.json").is_file()):
                continue
            summary = json.loads((run / "summary.json").read_text())
            criterion = json.loads((run / "criterion.json").read_text())
            found.append({"variant": variant.name, "seed": criterion["seed"], "run": run.name, "summary": summary,
                          "criterion": criterion})
    return found


def row_text(row: dict) -> str:
    s, c = row["summary"], row["criterion"]
    held = c["held_out"]
    outcome = (f"{held['success_rate']:.0%} / {held['crash_rate']:.0%} / {100 * held['final_error_median']:.1f} cm"
               + (" (met)" if c["met"] else ""))
    solved = s.get("solved_at")
    when = f"{solved['wall_time']:.0f} s, {solved['env_steps'] / 1e3:.0f}k" if solved else "not met"
    load = f"{s['load_average'][1]:.1f}" if s.get("load_average") else "-"
    return f"| {row['variant']} | {row['seed']} | {outcome} | {when} | {s['env_steps'] / 1e3:.0f}k, {s['updates'] / 1e3:.1f}k | {load} |"


def table(found: list[dict]) -> str:
    return "\n".join([HEADER] + [row_text(r) for r in found])


def main(argv: list[str]) -> int:
    if len(argv) != 1 or not Path(argv[0]).is_dir():
        print(__doc__)
        return 2
    found = rows(Path(argv[0]))
    if not found:
        raise SystemExit(f"{argv[0]}: no finished variant (summary.json and criterion.json) found")
    print(table(found))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
