"""Table II metrics of the paper from one flown trajectory, and their aggregate over episodes.

Everything here is a pure function of arrays: no simulator, no policy. The error is
``e(t) = p(t) - p*`` and ``d(t) = ||e(t)||`` its 3D norm.

Definitions (the paper's Table II names; the paper does not spell its formulas out):

* ``rmse_<axis>`` = sqrt(mean(e_axis^2)); ``rmse_3d`` = sqrt(mean(d^2)), so that
  rmse_3d^2 = rmse_x^2 + rmse_y^2 + rmse_z^2 (the paper's 0.562 = sqrt(0.526^2 + 0.199^2)).
* ``mae_<axis>`` = mean(|e_axis|); ``mae_3d`` = mean(d).
* ``ss_rms``, ``ss_mean``: RMS and mean of d over the last 1 s, i.e. the samples with
  ``t >= t_end - 1 s``.
* ``t_enter_0_5``: first sample time with d <= 0.5 m; ``t_reach_0_10``: first with d <= 0.10 m.
* ``t_settle_0_05``: the earliest sample time from which d <= 0.05 m holds at every later
  sample up to the end.
* ``path_length`` = sum ||p_{k+1} - p_k||; ``mean_speed`` = path_length / (t_end - t_0);
  ``peak_speed`` = max ||p_{k+1} - p_k|| / (t_{k+1} - t_k).
* ``final_position`` = p(t_end) as a list of 3; ``final_error`` = d(t_end).

Times are measured on the trajectory's own time axis (``time[0]`` is usually 0). A threshold
never met is ``None`` (``null`` in JSON), never a made-up number such as the horizon. Means are
plain sample means, which are time averages for the uniformly sampled trajectories of the
simulator (Ts = 5 ms).
"""

from __future__ import annotations

import math
from typing import Iterable, Mapping, Sequence

import numpy as np

METRIC_KEYS = (
    "rmse_x", "rmse_y", "rmse_z", "rmse_3d",
    "mae_x", "mae_y", "mae_z", "mae_3d",
    "ss_rms", "ss_mean",
    "t_enter_0_5", "t_settle_0_05", "t_reach_0_10",
    "path_length", "mean_speed", "peak_speed",
    "final_position", "final_error",
)
"""The keys of :func:`table2_metrics`, in Table II order."""

TIME_KEYS = ("t_enter_0_5", "t_settle_0_05", "t_reach_0_10")
"""Metrics that are ``None`` when their threshold is never met."""

ENTER_BAND = 0.5
SETTLE_BAND = 0.05
REACH_BAND = 0.10
STEADY_STATE_WINDOW = 1.0

PAPER_SAC_STAGE2 = {
    "rmse_x": 0.526, "rmse_y": 0.000, "rmse_z": 0.199, "rmse_3d": 0.562,
    "mae_x": 0.379, "mae_y": 0.000, "mae_z": 0.084, "mae_3d": 0.402,
    "ss_rms": 0.0560, "ss_mean": 0.0560,
    "t_enter_0_5": 11.165, "t_settle_0_05": 11.165, "t_reach_0_10": 13.305,
    "path_length": 3.058, "mean_speed": 0.102, "peak_speed": 0.606,
    "final_position": [0.956, 0.000, 1.031], "final_error": 0.054,
}
"""Table II of the paper: the best SAC agent on Stage 2 (pitch), as printed.

Two oddities of the printed row: mean speed x duration = path length gives a 30 s flight
(3.058 / 0.102), and the settle time (stay within 0.05 m) precedes the 0.10 m reach time while
the final error, 0.054 m, is outside 0.05 m; so the paper's settle metric cannot be the
definition used here.
"""


def _as_trajectory(time, position, goal) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.asarray(time, dtype=np.float64).reshape(-1)
    p = np.asarray(position, dtype=np.float64)
    g = np.asarray(goal, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"position must have shape (T, 3), got {p.shape}")
    if t.shape[0] != p.shape[0]:
        raise ValueError(f"time has {t.shape[0]} samples but position has {p.shape[0]}")
    if t.shape[0] < 1:
        raise ValueError("the trajectory is empty")
    if t.shape[0] > 1 and not np.all(np.diff(t) > 0):
        raise ValueError("time must be strictly increasing")
    if g.shape not in ((3,), p.shape):
        raise ValueError(f"goal must have shape (3,) or {p.shape}, got {g.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p)) and np.all(np.isfinite(g))):
        raise ValueError("time, position and goal must be finite (cut a diverged trajectory "
                         "at its last finite sample and pass crashed=True)")
    return t, p, g


def first_time_within(time: np.ndarray, distance: np.ndarray, band: float) -> float | None:
    """First sample time with ``distance <= band``; ``None`` if there is none."""
    inside = np.flatnonzero(np.asarray(distance) <= band)
    return float(time[inside[0]]) if inside.size else None


def settle_time(time: np.ndarray, distance: np.ndarray, band: float) -> float | None:
    """Earliest sample time from which ``distance <= band`` holds up to the last sample.

    ``None`` when the last sample is outside the band.
    """
    outside = np.flatnonzero(np.asarray(distance) > band)
    if outside.size == 0:
        return float(time[0])
    last = outside[-1]
    return float(time[last + 1]) if last + 1 < len(time) else None


def table2_metrics(time, position, goal, *, dt: float | None = None,
                   crashed: bool = False) -> dict:
    """Table II metrics of one trajectory (see the module docstring for the definitions).

    Args:
        time: (T,) sample times [s], strictly increasing.
        position: (T, 3) positions [m].
        goal: (3,) goal position, or (T, 3) for a moving goal [m].
        dt: sample period [s]. If given, it replaces ``np.diff(time)`` in the speeds (and the
            time axis must agree with it); by default the speeds use the time stamps.
        crashed: the flight ended early (out of bounds or diverged; the arrays stop at the last
            sample before the end). A crashed flight has not stayed in any band "until the end"
            of its horizon, so its ``t_settle_0_05`` is ``None``; everything else is computed
            over the samples flown.

    Returns:
        A dict with exactly the keys :data:`METRIC_KEYS`: floats, ``None`` for a threshold
        never met, and ``final_position`` as a list of three floats.
    """
    t, p, g = _as_trajectory(time, position, goal)
    if dt is not None:
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        if t.shape[0] > 1 and not np.allclose(np.diff(t), dt, rtol=1e-6, atol=1e-9):
            raise ValueError(f"time is not sampled every dt = {dt} s")
    e = p - g
    d = np.linalg.norm(e, axis=-1)
    out: dict = {}
    for i, axis in enumerate("xyz"):
        out[f"rmse_{axis}"] = float(np.sqrt(np.mean(e[:, i] ** 2)))
    out["rmse_3d"] = float(np.sqrt(np.mean(d ** 2)))
    for i, axis in enumerate("xyz"):
        out[f"mae_{axis}"] = float(np.mean(np.abs(e[:, i])))
    out["mae_3d"] = float(np.mean(d))

    window = t >= t[-1] - STEADY_STATE_WINDOW - 1e-9
    out["ss_rms"] = float(np.sqrt(np.mean(d[window] ** 2)))
    out["ss_mean"] = float(np.mean(d[window]))

    out["t_enter_0_5"] = first_time_within(t, d, ENTER_BAND)
    out["t_settle_0_05"] = None if crashed else settle_time(t, d, SETTLE_BAND)
    out["t_reach_0_10"] = first_time_within(t, d, REACH_BAND)

    steps = np.linalg.norm(np.diff(p, axis=0), axis=-1)
    intervals = np.full(steps.shape, dt) if dt is not None else np.diff(t)
    out["path_length"] = float(steps.sum())
    duration = float(t[-1] - t[0])
    out["mean_speed"] = out["path_length"] / duration if duration > 0 else 0.0
    out["peak_speed"] = float(np.max(steps / intervals)) if steps.size else 0.0
    out["final_position"] = [float(v) for v in p[-1]]
    out["final_error"] = float(d[-1])
    return {k: out[k] for k in METRIC_KEYS}


def _flag_rate(episodes: Sequence[Mapping], key: str) -> float | None:
    flags = [bool(ep[key]) for ep in episodes if key in ep and ep[key] is not None]
    return float(np.mean(flags)) if flags else None


def aggregate(episode_metrics: Iterable[Mapping]) -> dict:
    """Means over episodes of each numeric metric, ignoring ``None``.

    For every metric that can be ``None`` (the threshold times, and any other key holding a
    ``None``), ``<key>_count`` says in how many episodes it had a value (e.g. how many reached
    0.10 m); the mean of a key that never had a value is ``None``. List-valued metrics
    (``final_position``) are averaged element-wise. Per-episode boolean flags ``success`` and
    ``crashed``, when present, become ``success_rate`` and ``crash_rate`` (fractions in [0, 1],
    ``None`` if no episode carries the flag); other booleans and strings are skipped.
    ``num_episodes`` is the number of episodes.
    """
    episodes = list(episode_metrics)
    if not episodes:
        raise ValueError("aggregate needs at least one episode's metrics")
    keys: list[str] = []
    for ep in episodes:
        for k in ep:
            if k not in keys:
                keys.append(k)
    out: dict = {"num_episodes": len(episodes)}
    for k in keys:
        if k in ("success", "crashed"):
            continue
        values = [ep.get(k) for ep in episodes]
        present = [v for v in values if v is not None]
        if any(isinstance(v, (bool, np.bool_, str)) for v in present):
            continue
        if present and all(isinstance(v, (list, tuple, np.ndarray)) for v in present):
            out[k] = [float(x) for x in np.mean(np.asarray(present, dtype=np.float64), axis=0)]
        elif all(isinstance(v, (int, float, np.integer, np.floating)) for v in present):
            out[k] = float(np.mean(present)) if present else None
        else:
            continue
        if k in TIME_KEYS or len(present) < len(values):
            out[f"{k}_count"] = len(present)
    out["success_rate"] = _flag_rate(episodes, "success")
    out["crash_rate"] = _flag_rate(episodes, "crashed")
    return out


# ---- formatting ---------------------------------------------------------------------------------

_ROWS = (
    ("RMSE X (m)", "rmse_x"), ("RMSE Y (m)", "rmse_y"), ("RMSE Z (m)", "rmse_z"),
    ("RMSE 3D (m)", "rmse_3d"),
    ("MAE X (m)", "mae_x"), ("MAE Y (m)", "mae_y"), ("MAE Z (m)", "mae_z"), ("MAE 3D (m)", "mae_3d"),
    ("Steady-state RMS, last 1 s (m)", "ss_rms"), ("Steady-state mean, last 1 s (m)", "ss_mean"),
    ("First enter 0.5 m band (s)", "t_enter_0_5"),
    ("Settle time, stay within 0.05 m (s)", "t_settle_0_05"),
    ("Reach goal 0.10 m (s)", "t_reach_0_10"),
    ("Path length (m)", "path_length"), ("Mean speed (m/s)", "mean_speed"),
    ("Peak speed (m/s)", "peak_speed"),
    ("Final position (x, y, z) (m)", "final_position"), ("Final position error (m)", "final_error"),
)


def _fmt(value, count=None, n=None) -> str:
    if value is None:
        text = "never" if count is None else "never (0/%d)" % n
    elif isinstance(value, (list, tuple, np.ndarray)):
        text = "(" + ", ".join(f"{float(v):.3f}" for v in value) + ")"
    elif isinstance(value, (bool, np.bool_)):
        text = str(bool(value))
    elif isinstance(value, (int, np.integer)):
        text = str(int(value))
    else:
        text = f"{float(value):.3f}"
    if count is not None and value is not None and n is not None and count != n:
        text += f" ({count}/{n})"
    return text


def format_table(metrics: Mapping, reference: Mapping | Sequence[Mapping] | None = None, *,
                 names: Sequence[str] = ("value", "paper SAC")) -> str:
    """A Markdown table of Table II metrics, one row per metric, readable as plain text too.

    ``metrics`` is one episode's :func:`table2_metrics` or an :func:`aggregate`; for an aggregate
    a time reached in only some episodes shows ``mean (count/num_episodes)``. ``reference`` (for
    example :data:`PAPER_SAC_STAGE2`), or a list of such mappings, adds columns; ``names``
    heads the value columns. Rates and the episode count of an aggregate are appended as rows.
    """
    if reference is None:
        others = []
    elif isinstance(reference, Mapping):
        others = [reference]
    else:
        others = list(reference)
    columns = [metrics] + others
    if len(names) < len(columns):
        raise ValueError(f"format_table: {len(columns)} columns but only {len(names)} names")
    heads = list(names[:len(columns)])
    rows = []
    for label, key in _ROWS:
        if not any(key in c for c in columns):
            continue
        cells = []
        for c in columns:
            if key not in c:
                cells.append("")
                continue
            n = c.get("num_episodes")
            cells.append(_fmt(c[key], c.get(f"{key}_count"), n))
        rows.append([label] + cells)
    for label, key in (("Success rate", "success_rate"), ("Crash rate", "crash_rate"),
                       ("Episodes", "num_episodes")):
        if any(c.get(key) is not None for c in columns):
            rows.append([label] + [_fmt(c.get(key)) if c.get(key) is not None else ""
                                   for c in columns])
    table = [["Metric"] + heads] + rows
    widths = [max(len(r[i]) for r in table) for i in range(len(table[0]))]
    lines = ["| " + " | ".join(cell.ljust(w) for cell, w in zip(r, widths)) + " |" for r in table]
    lines.insert(1, "|" + "|".join("-" * (w + 2) for w in widths) + "|")
    return "\n".join(lines)
