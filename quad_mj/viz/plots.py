"""Training curves of one or more runs, in the style of the paper's Figs. 2-3.

``quad-mj plot RUN_DIR... [out=FILE.png] [labels=a,b] [smooth=N] [x=episodes|env_steps|wall_time]
[y=return|final_error]``

A run directory holds ``config.yaml`` (with ``algo`` (a name, or a map with ``name``), ``task``
and ``seed``), ``train.csv`` (``episodes,env_steps,wall_time,train_return``: one row per
finished training episode, or per batch with the mean return of the episodes that ended in
it) and ``eval.csv`` (``episodes,env_steps,wall_time,eval_return_mean,eval_return_std,...``).
An argument may also be a directory that contains run directories (a sweep's output): every
directory below it with a ``train.csv`` is a run.

Runs are grouped by (algo, task) from their configs, or by the ``labels`` given (one per
argument, in order). Each group is one colour: the line is the training return per episode,
smoothed with a trailing moving average of ``smooth`` rows (default: about a fiftieth of the
run), and the markers the mean evaluation return of each evaluation. With several seeds in a
group the line and markers are the mean over seeds and the shaded band (and the error bars)
one standard deviation either side; the curves are compared on the common range of x.
"""

from __future__ import annotations

import csv
import math
import sys
import warnings
from pathlib import Path
from typing import Sequence

import numpy as np


TRAIN_COLUMNS = ("episodes", "env_steps", "wall_time", "train_return")
EVAL_COLUMNS = ("episodes", "env_steps", "wall_time", "eval_return_mean", "eval_return_std",
                "eval_final_error_mean", "eval_success_rate", "eval_crash_rate")
X_AXES = {"episodes": "episodes", "env_steps": "environment steps", "wall_time": "wall time (s)"}


# ---- loading ------------------------------------------------------------------------------------

def find_runs(paths: Sequence) -> list[Path]:
    """Run directories among ``paths``: each is a run (has train.csv) or contains runs."""
    runs: list[Path] = []
    for p in paths:
        p = Path(p)
        if not p.exists():
            raise FileNotFoundError(f"{p}: no such run directory")
        if (p / "train.csv").is_file():
            found = [p]
        elif p.is_dir():
            found = sorted({c.parent for c in p.rglob("train.csv")})
        else:
            found = []
        if not found:
            raise ValueError(f"{p}: not a run directory (no train.csv in it or below it)")
        runs += [r for r in found if r not in runs]
    return runs


def _read_csv(path: Path, required: Sequence[str]) -> dict[str, np.ndarray]:
    """Numeric columns of a CSV; malformed rows (e.g. a row cut by a kill) are skipped."""
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        fields = reader.fieldnames or []
        missing = [c for c in required if c not in fields]
        if missing:
            raise ValueError(f"{path}: missing column(s) {missing}; header is {fields}")
        cols: dict[str, list[float]] = {c: [] for c in fields}
        for row in reader:
            try:
                values = {c: float(row[c]) if row[c] not in (None, "") else math.nan for c in fields}
            except (TypeError, ValueError):
                continue
            if any(math.isnan(values[c]) for c in required):
                continue
            for c in fields:
                cols[c].append(values[c])
    return {c: np.asarray(v, dtype=np.float64) for c, v in cols.items()}


def _load_config(run_dir: Path) -> dict:
    path = run_dir / "config.yaml"
    if not path.is_file():
        return {}
    import yaml

    try:
        cfg = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as err:
        raise ValueError(f"{path}: not valid YAML ({err})") from None
    return cfg if isinstance(cfg, dict) else {}


def _name(value) -> str | None:
    if isinstance(value, dict):
        value = value.get("name")
    return None if value is None else str(value)


def load_run(run_dir) -> dict:
    """One run: ``dir``, ``config``, ``algo``, ``task``, ``seed``, ``train`` and ``eval`` columns.

    ``train``/``eval`` are dicts of numpy columns (``eval`` is empty when there is no eval.csv).
    """
    run_dir = Path(run_dir)
    cfg = _load_config(run_dir)
    train = _read_csv(run_dir / "train.csv", ("episodes", "train_return"))
    eval_path = run_dir / "eval.csv"
    evals = _read_csv(eval_path, ("episodes", "eval_return_mean")) if eval_path.is_file() else {}
    return {"dir": run_dir, "config": cfg, "algo": _name(cfg.get("algo")), "task": _name(cfg.get("task")),
            "seed": cfg.get("seed"), "train": train, "eval": evals}


# ---- curves -------------------------------------------------------------------------------------

def smooth_curve(y: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average over ``window`` samples (shorter at the start)."""
    y = np.asarray(y, dtype=np.float64)
    if window <= 1 or y.size == 0:
        return y.copy()
    c = np.cumsum(np.insert(y, 0, 0.0))
    out = np.empty_like(y)
    idx = np.arange(1, y.size + 1)
    lo = np.maximum(idx - window, 0)
    out[:] = (c[idx] - c[lo]) / (idx - lo)
    return out


def _monotone(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sort by x and average duplicates (batches that share an x)."""
    order = np.argsort(x, kind="stable")
    x, y = x[order], y[order]
    ux, inv = np.unique(x, return_inverse=True)
    if ux.size == x.size:
        return x, y
    return ux, np.bincount(inv, weights=y) / np.bincount(inv)


def group_runs(runs: list[dict], labels: Sequence[str] | None = None,
               run_args: Sequence[int] | None = None) -> dict[str, list[dict]]:
    """Runs by label: the given labels (per argument, via ``run_args``) or ``algo`` (+ task)."""
    groups: dict[str, list[dict]] = {}
    if labels:
        for run, arg in zip(runs, run_args or range(len(runs))):
            groups.setdefault(labels[arg], []).append(run)
        return groups
    tasks = {r["task"] for r in runs}
    for run in runs:
        algo = run["algo"] or run["dir"].name
        label = algo if len(tasks) <= 1 or run["task"] is None else f"{algo} ({run['task']})"
        groups.setdefault(label, []).append(run)
    return groups


def _mean_band(curves: list[tuple[np.ndarray, np.ndarray]], points: int = 400):
    """Mean and std over curves on their common x range (one curve: itself, std None)."""
    if len(curves) == 1:
        return curves[0][0], curves[0][1], None
    lo = max(c[0][0] for c in curves)
    hi = min(c[0][-1] for c in curves)
    if not hi > lo:
        warnings.warn("the runs of a group do not overlap in x; showing the first one")
        return curves[0][0], curves[0][1], None
    grid = np.linspace(lo, hi, points)
    ys = np.stack([np.interp(grid, x, y) for x, y in curves])
    return grid, ys.mean(0), ys.std(0)


def _eval_points(runs: list[dict], x: str, column: str = "eval_return_mean"):
    """(x, mean, std or None) of an eval.csv column (the returns by default) over a group's runs."""
    evals = [r["eval"] for r in runs if r["eval"] and r["eval"].get(x) is not None and r["eval"][x].size
             and r["eval"].get(column) is not None]
    if not evals:
        return None
    if len(evals) == 1:
        e = evals[0]
        xs, ys = _monotone(e[x], e[column])
        return xs, ys, None
    first = _monotone(evals[0][x], evals[0][column])[0]
    same = all(np.array_equal(_monotone(e[x], e[column])[0], first) for e in evals)
    if same:
        ys = np.stack([_monotone(e[x], e[column])[1] for e in evals])
        return first, ys.mean(0), ys.std(0)
    curves = [_monotone(e[x], e[column]) for e in evals]
    hi = min(c[0][-1] for c in curves)
    lo = max(c[0][0] for c in curves)
    grid = first[(first >= lo) & (first <= hi)]
    if grid.size == 0:
        return curves[0][0], curves[0][1], None
    ys = np.stack([np.interp(grid, cx, cy) for cx, cy in curves])
    return grid, ys.mean(0), ys.std(0)


Y_AXES = ("return", "final_error")


def plot_training(run_dirs: Sequence, out=None, *, labels: Sequence[str] | None = None,
                  smooth: int | None = None, x: str = "episodes", title: str | None = None,
                  y: str = "return") -> Path:
    """Draw the training curves of ``run_dirs`` (runs or folders of runs) to the PNG ``out``.

    ``labels``: one per entry of ``run_dirs`` (every run found under that entry gets it); by
    default runs are grouped by algo (and task, when several tasks are mixed). ``smooth``: the
    moving-average window in rows of train.csv (default ``max(1, rows // 50)``). ``x``: the
    horizontal axis, ``episodes`` (the paper's), ``env_steps`` or ``wall_time``. ``out``
    defaults to ``training_curves.png`` inside the single run directory given, else in the
    current directory. ``y``: ``return`` (training line and evaluation markers, the paper's
    figures) or ``final_error``: the mean final distance to the goal of each evaluation, on a
    log scale, with the runs' stage criterion (``train.success_final_error``) dashed. Returns
    the path written.
    """
    if x not in X_AXES:
        raise ValueError(f"x must be one of {sorted(X_AXES)}, got {x!r}")
    if y not in Y_AXES:
        raise ValueError(f"y must be one of {list(Y_AXES)}, got {y!r}")
    run_dirs = [Path(p) for p in (run_dirs if not isinstance(run_dirs, (str, Path)) else [run_dirs])]
    if not run_dirs:
        raise ValueError("plot_training needs at least one run directory")
    if labels is not None and len(labels) != len(run_dirs):
        raise ValueError(f"{len(labels)} labels for {len(run_dirs)} run arguments: give one "
                         "label per RUN_DIR argument")
    runs, arg_of = [], []
    for i, p in enumerate(run_dirs):
        for r in find_runs([p]):
            run = load_run(r)
            if run["train"]["episodes"].size == 0:
                warnings.warn(f"{r}: train.csv has no rows yet; skipped")
                continue
            if x not in run["train"]:
                raise ValueError(f"{r}/train.csv has no column {x!r}")
            runs.append(run)
            arg_of.append(i)
    if not runs:
        raise ValueError("none of the runs has any training rows to plot")
    groups = group_runs(runs, labels, arg_of)

    import matplotlib

    if "matplotlib.pyplot" not in sys.modules:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.0, 5.0), constrained_layout=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    if y == "final_error":
        _draw_final_errors(ax, groups, runs, x, colors)
    for k, (label, members) in enumerate(groups.items() if y == "return" else ()):
        color = colors[k % len(colors)]
        curves = []
        for run in members:
            xs, ys = _monotone(run["train"][x], run["train"]["train_return"])
            window = smooth if smooth is not None else max(1, xs.size // 50)
            curves.append((xs, smooth_curve(ys, int(window))))
        gx, gy, gs = _mean_band(curves)
        n = len(members)
        ax.plot(gx, gy, color=color, lw=1.8, label=f"{label} train" + (f" (mean of {n} seeds)" if n > 1 else ""))
        if gs is not None:
            ax.fill_between(gx, gy - gs, gy + gs, color=color, alpha=0.2, lw=0)
        ev = _eval_points(members, x)
        if ev is not None:
            ex, ey, es = ev
            ax.errorbar(ex, ey, yerr=es, fmt="o", ms=4.5, color=color, mec="k", mew=0.5,
                        elinewidth=1, capsize=2, label=f"{label} eval")
    ax.set_xlabel(X_AXES[x])
    ax.set_ylabel("return per episode" if y == "return" else "evaluation: mean final distance to goal (m)")
    tasks = sorted({r["task"] for r in runs if r["task"]})
    ax.set_title(title or ("training curves" + (f": {', '.join(tasks)}" if tasks else "")))
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    if out is None:
        out = (run_dirs[0] / "training_curves.png") if len(run_dirs) == 1 and run_dirs[0].is_dir() \
            else Path("training_curves.png")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _draw_final_errors(ax, groups: dict, runs: list[dict], x: str, colors) -> None:
    for k, (label, members) in enumerate(groups.items()):
        ev = _eval_points(members, x, "eval_final_error_mean")
        if ev is None:
            continue
        ex, ey, es = ev
        n = len(members)
        color = colors[k % len(colors)]
        ax.plot(ex, ey, "o-", ms=3.5, lw=1.2, color=color, mec="k", mew=0.4,
                label=label + (f" (mean of {n} seeds)" if n > 1 else ""))
        if es is not None:
            ax.fill_between(ex, np.maximum(ey - es, 1e-3), ey + es, color=color, alpha=0.2, lw=0)
    criteria = {(r["config"].get("train") or {}).get("success_final_error") for r in runs} - {None}
    for c in sorted(criteria):
        ax.axhline(float(c), color="k", ls="--", lw=1.0, label=f"criterion {float(c):g} m")
    ax.set_yscale("log")


USAGE = ("usage: quad-mj plot RUN_DIR... [out=FILE.png] [labels=a,b] [smooth=N] "
         "[x=episodes|env_steps|wall_time] [y=return|final_error] [title=TEXT]")
