"""The algorithm x stage matrix as data, a table, two heatmaps and each cell's training curves.

    python benchmarks/matrix_report.py runs/matrix [--json docs/results/matrix.json] [--img docs/img]
    python benchmarks/matrix_report.py --json docs/results/matrix.json --img docs/img   # the file alone
    python docs/results/render.py              # then: the pages' tables, from the JSON

Reads every OUT/<task>/<algo>_s<seed>/criterion.json (benchmarks/matrix_cell.py) and reports,
per cell: seeds meeting the stage criterion on held-out seeds, the median wall time and
decisions to it (over the seeds that met it), the final-error median and max (over all seeds),
and the load on the machine while the cell's runs trained (1-minute load average at their end).
``--json`` writes those cells into the results file (``data.cells``): a cell with runs under OUT
replaces its entry, a cell without keeps the entry it has, so a round that re-ran some cells on
another machine updates only those; the heatmaps read the kept cells from the file too.
``--img`` writes matrix_seeds.png, matrix_time.png and one curve figure per cell under matrix/.
"""

from __future__ import annotations

import argparse
import datetime
import json
from pathlib import Path

import numpy as np

from quad_mj.viz.plots import plot_training

ALGOS = ("ddpg", "td3", "sac", "ppo")
STAGES = (("hover", "Stage 1 (hover)"), ("pitch", "Stage 2 (pitch)"), ("goal3d", "Stage 3 (goal3d)"))
BUDGET_MIN = {"hover": 3, "pitch": 10, "goal3d": 20}


def _day(path: Path) -> str:
    """The UTC date a file was written (a criterion.json: when its cell finished)."""
    return datetime.datetime.fromtimestamp(path.stat().st_mtime, datetime.timezone.utc).date().isoformat()


def collect(out: Path) -> dict:
    cells = {}
    for task, _ in STAGES:
        for algo in ALGOS:
            rows = [{"date": _day(p), **json.loads(p.read_text())}
                    for p in sorted((out / task).glob(f"{algo}_s*/criterion.json"))]
            if rows:
                cells[(task, algo)] = rows
    return cells


def cell_summary(rows: list[dict]) -> dict:
    met = [r for r in rows if r["met"]]
    times = [r["time_to_criterion_s"] for r in met if r["time_to_criterion_s"] is not None]
    steps = [r["decisions_to_criterion"] for r in met if r["decisions_to_criterion"] is not None]
    loads = [r["load_average"][0] for r in rows if r.get("load_average")]
    return {"seeds": len(rows), "met": len(met), "time_median": float(np.median(times)) if times else None,
            "decisions_median": float(np.median(steps)) if steps else None,
            "final_error_median": float(np.median([r["final_error_median"] for r in rows])),
            "final_error_max": float(max(r["final_error_max"] for r in rows)),
            "load": float(np.mean(loads)) if loads else None,
            "seeds_met": sorted(r["seed"] for r in met)}


def json_cell(task: str, algo: str, rows: list[dict]) -> dict:
    """One cell of ``data.cells`` in docs/results/matrix.json, from its seeds' criterion.json."""
    s = cell_summary(rows)
    times = [r["time_to_criterion_s"] for r in rows if r["met"] and r["time_to_criterion_s"] is not None]
    cell = {"task": task, "algo": algo, "seeds": sorted(r["seed"] for r in rows), "seeds_met": s["seeds_met"],
            "time_median_s": None if s["time_median"] is None else round(s["time_median"], 1),
            "decisions_median": None if s["decisions_median"] is None else int(s["decisions_median"]),
            "final_error_median_m": round(s["final_error_median"], 4), "final_error_max_m": round(s["final_error_max"], 4),
            "load": None if s["load"] is None else round(s["load"], 1)}
    if len(times) > 1:
        cell["time_range_s"] = [round(min(times), 1), round(max(times), 1)]
    days = sorted({r["date"] for r in rows if r.get("date")})
    if days:
        cell["date"] = days[0] if len(days) == 1 else f"{days[0]} to {days[-1]}"
    return cell


def kept_cells(path: Path) -> dict:
    """The cells of a results file by (task, algo), as summaries for the heatmaps and the table."""
    kept = {}
    for cell in json.loads(path.read_text())["data"]["cells"]:
        met, seeds = len(cell.get("seeds_met", [])), len(cell.get("seeds", []))
        time = cell.get("time_median_s")
        rng = cell.get("time_median_range_s") if time is None else None
        label = None
        if rng:                               # only a range of the median is known: its middle, labelled as the range
            time, label = (rng[0] + rng[1]) / 2, f"{rng[0] / 60:.1f}-{rng[1] / 60:.1f}"
        kept[(cell["task"], cell["algo"])] = {"met": met, "seeds": seeds, "time_median": time,
                                              "time_label": label, "cell": cell}
    return kept


def write_json(path: Path, cells: dict) -> None:
    """``data.cells`` of ``path`` with the cells that have runs replaced; the rest kept."""
    doc = json.loads(path.read_text())
    fresh = {(task, algo): json_cell(task, algo, rows) for (task, algo), rows in cells.items()}
    old = {(c["task"], c["algo"]): c for c in doc["data"]["cells"]}
    order = [(task, algo) for task, _ in STAGES for algo in ALGOS]
    doc["data"]["cells"] = [fresh.get(key) or old[key] for key in order if key in fresh or key in old]
    path.write_text(json.dumps(doc, indent=1) + "\n")


def table(cells: dict, kept: dict | None = None) -> str:
    lines = ["| stage | algorithm | seeds meeting the criterion | median time to it | median decisions to it | "
             "final error median / max | load (1-min avg) |", "|---|---|---:|---:|---:|---:|---:|"]
    for task, title in STAGES:
        for algo in ALGOS:
            rows = cells.get((task, algo))
            if not rows and kept and (task, algo) in kept:
                c = kept[(task, algo)]["cell"]
                t = f"{c['time_median_s']:.0f} s" if c.get("time_median_s") is not None else "-"
                lines.append(f"| {title} | {algo.upper()} | {len(c['seeds_met'])}/{len(c['seeds'])} (kept) | {t} | | | |")
                continue
            if not rows:
                lines.append(f"| {title} | {algo.upper()} | not run | | | | |")
                continue
            s = cell_summary(rows)
            t = f"{s['time_median']:.0f} s" if s["time_median"] is not None else "-"
            d = f"{s['decisions_median'] / 1e3:,.0f}k" if s["decisions_median"] is not None else "-"
            load = f"{s['load']:.1f}" if s["load"] is not None else "-"
            lines.append(f"| {title} | {algo.upper()} | {s['met']}/{s['seeds']} ({', '.join(map(str, s['seeds_met'])) or '-'}) "
                         f"| {t} | {d} | {s['final_error_median']:.3f} / {s['final_error_max']:.3f} m | {load} |")
    return "\n".join(lines) + "\n"


def heatmaps(cells: dict, img: Path, kept: dict | None = None) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    img.mkdir(parents=True, exist_ok=True)
    met = np.full((len(ALGOS), len(STAGES)), np.nan)
    time = np.full_like(met, np.nan)
    seeds = np.zeros_like(met)
    labels: dict[tuple[int, int], str] = {}
    for j, (task, _) in enumerate(STAGES):
        for i, algo in enumerate(ALGOS):
            s = cell_summary(cells[(task, algo)]) if (task, algo) in cells else (kept or {}).get((task, algo))
            if s is not None:
                met[i, j], seeds[i, j] = s["met"], s["seeds"]
                time[i, j] = s["time_median"] if s["time_median"] is not None else np.nan
                if s.get("time_label"):
                    labels[(i, j)] = s["time_label"]
    paths = []
    for name, values, cmap, label in (("matrix_seeds.png", met, "RdYlGn", "seeds meeting the stage criterion"),
                                      ("matrix_time.png", time / 60.0, "viridis_r", "median minutes to the criterion")):
        fig, ax = plt.subplots(figsize=(6.2, 4.2))
        shown = np.ma.masked_invalid(values)
        im = ax.imshow(shown, cmap=cmap, vmin=0, vmax=5 if "seeds" in name else None, aspect="auto")
        for (i, j), v in np.ndenumerate(values):
            text = "-" if np.isnan(v) else (f"{v:.0f}/{seeds[i, j]:.0f}" if "seeds" in name
                                            else labels.get((i, j), f"{v:.1f}"))
            ax.text(j, i, text, ha="center", va="center", fontsize=12,
                    color="black" if np.isnan(v) or "seeds" in name else "white")
        ax.set_xticks(range(len(STAGES)), [t for _, t in STAGES])
        ax.set_yticks(range(len(ALGOS)), [a.upper() for a in ALGOS])
        ax.set_title(label)
        fig.colorbar(im, ax=ax)
        fig.tight_layout()
        path = img / name
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


def curves(out: Path, cells: dict, img: Path) -> list[Path]:
    paths = []
    for (task, algo) in cells:
        runs = sorted((out / task).glob(f"{algo}_s*"))
        runs = [r for r in runs if r.is_dir()]
        if runs:
            path = img / "matrix" / f"{task}_{algo}.png"
            path.parent.mkdir(parents=True, exist_ok=True)
            y = "final_error"
            paths.append(plot_training(runs, path, x="wall_time", y=y,
                                       title=f"{algo.upper()} on {task}: {len(runs)} seeds"))
    return paths


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, nargs="?",
                        help="the matrix's runs; without it, --json alone: the table and heatmaps of the file")
    parser.add_argument("--json", type=Path, help="the results file to update (docs/results/matrix.json)")
    parser.add_argument("--img", type=Path)
    args = parser.parse_args()
    if args.out is None and args.json is None:
        parser.error("give the runs (OUT), a results file (--json), or both")
    cells = collect(args.out) if args.out is not None else {}
    if args.out is not None and not cells:
        raise SystemExit(f"no criterion.json under {args.out}: run experiments/recipes/matrix.sh first")
    kept = kept_cells(args.json) if args.json else None
    print(table(cells, kept))
    if args.json and cells:
        write_json(args.json, cells)
        print(f"wrote {args.json}: now `python docs/results/render.py` regenerates the pages' tables")
    if args.img:
        for path in heatmaps(cells, args.img, kept) + (curves(args.out, cells, args.img) if cells else []):
            print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
