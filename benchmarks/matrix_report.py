"""The algorithm x stage matrix as a table, two heatmaps and each cell's training curves.

    python benchmarks/matrix_report.py runs/matrix [--docs docs/results.md] [--img docs/img]

Reads every OUT/<task>/<algo>_s<seed>/criterion.json (benchmarks/matrix_cell.py) and reports,
per cell: seeds meeting the stage criterion on held-out seeds, the median wall time and
decisions to it (over the seeds that met it), the final-error median and max (over all seeds),
and the load on the machine while the cell's runs trained (1-minute load average at their end).
``--docs`` replaces the block between ``<!-- matrix:start -->`` and ``<!-- matrix:end -->`` of that
file with the table; ``--img`` writes matrix_seeds.png, matrix_time.png and one curve figure per
cell under matrix/ there. ``--keep`` (with ``--docs``): a cell with no run under OUT keeps its
row of the docs table as it is (footnotes included), and the heatmaps read its seeds and time
from that row, so a round that re-ran some cells on another machine updates only those.

    python benchmarks/matrix_report.py runs/matrix --docs docs/results.md --img docs/img --keep
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import numpy as np

from quad_mj.viz.plots import plot_training

ALGOS = ("ddpg", "td3", "sac", "ppo")
STAGES = (("hover", "Stage 1 (hover)"), ("pitch", "Stage 2 (pitch)"), ("goal3d", "Stage 3 (goal3d)"))
BUDGET_MIN = {"hover": 3, "pitch": 10, "goal3d": 20}


def collect(out: Path) -> dict:
    cells = {}
    for task, _ in STAGES:
        for algo in ALGOS:
            rows = [json.loads(p.read_text()) for p in sorted((out / task).glob(f"{algo}_s*/criterion.json"))]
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


def kept_rows(docs: Path) -> dict:
    """The docs table's rows by (task, algo), each as (its line, a summary for the heatmaps: the
    seeds met and run, the median time in seconds, or for a range "A-B s" its middle, with the
    range as the cell's label)."""
    titles = {title: task for task, title in STAGES}
    content = docs.read_text()
    block = content.split("<!-- matrix:start -->", 1)[-1].split("<!-- matrix:end -->", 1)[0]
    kept = {}
    for line in block.splitlines():
        cols = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cols) < 4 or cols[0] not in titles or cols[1].lower() not in ALGOS:
            continue
        seeds = re.match(r"(\d+)/(\d+)", cols[2])
        time = re.match(r"(\d+)(?:-(\d+))? s", cols[3])
        summary = {"met": int(seeds.group(1)), "seeds": int(seeds.group(2))} if seeds else None
        if summary is not None:
            summary["time_median"], summary["time_label"] = None, None
            if time:
                low, high = float(time.group(1)), float(time.group(2) or time.group(1))
                summary["time_median"] = (low + high) / 2
                if time.group(2):
                    summary["time_label"] = f"{low / 60:.1f}-{high / 60:.1f}"
        kept[(titles[cols[0]], cols[1].lower())] = (line, summary)
    return kept


def table(cells: dict, kept: dict | None = None) -> str:
    lines = ["| stage | algorithm | seeds meeting the criterion | median time to it | median decisions to it | "
             "final error median / max | load (1-min avg) |", "|---|---|---:|---:|---:|---:|---:|"]
    for task, title in STAGES:
        for algo in ALGOS:
            rows = cells.get((task, algo))
            if not rows and kept and (task, algo) in kept:
                lines.append(kept[(task, algo)][0])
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
            s = cell_summary(cells[(task, algo)]) if (task, algo) in cells else (kept or {}).get((task, algo), (None, None))[1]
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


def write_docs(docs: Path, text: str) -> None:
    start, end = "<!-- matrix:start -->", "<!-- matrix:end -->"
    content = docs.read_text()
    if start not in content or end not in content:
        raise SystemExit(f"{docs} has no {start} ... {end} block to fill")
    head, rest = content.split(start, 1)
    _, tail = rest.split(end, 1)
    docs.write_text(head + start + "\n" + text + end + tail)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--docs", type=Path)
    parser.add_argument("--img", type=Path)
    parser.add_argument("--keep", action="store_true",
                        help="cells with no run under OUT keep their --docs row, and the heatmaps read it")
    args = parser.parse_args()
    if args.keep and not args.docs:
        parser.error("--keep needs --docs (the table whose rows it keeps)")
    cells = collect(args.out)
    if not cells:
        raise SystemExit(f"no criterion.json under {args.out}: run experiments/recipes/matrix.sh first")
    kept = kept_rows(args.docs) if args.keep else None
    text = table(cells, kept)
    print(text)
    if args.docs:
        write_docs(args.docs, text)
        print(f"wrote the table into {args.docs}")
    if args.img:
        for path in heatmaps(cells, args.img, kept) + curves(args.out, cells, args.img):
            print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
