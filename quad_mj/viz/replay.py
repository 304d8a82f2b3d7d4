"""Replay a flight recording: open it in the Rerun viewer, or read it back and write a report.

``quad-mj replay FILE.rrd [--report DIR]``

* With a viewer (the ``rerun`` binary of rerun-sdk on PATH and a display) and no ``--report``,
  it opens the recording in the viewer, laid out by the blueprint stored in the file.
* Headless (no ``DISPLAY``/``WAYLAND_DISPLAY`` on Linux), or with ``--report DIR``, it reads the
  recording back with Rerun's reader (``rerun.chunk.RrdReader``), recomputes the Table II
  metrics from the recorded trajectory (:func:`quad_mj.eval.metrics.table2_metrics`), prints them and
  writes ``metrics.json`` and the figures ``position.png`` (Fig. 4 style: X, Y, Z against their
  references), ``trajectory.png`` (Fig. 5 style: XY, XZ, YZ projections and the 3D path) and
  ``states.png`` (attitude, rates, rotor speeds, reward) to DIR (default: ``<stem>_report``
  beside FILE).

A file that is not a readable recording (cut short, corrupt, not Rerun, or not written by
:func:`quad_mj.viz.record_flight`) raises ValueError naming the file and the problem.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np

from quad_mj.eval.metrics import table2_metrics
from quad_mj.eval.recording import APPLICATION_ID, AXES, FORMAT_VERSION

SERIES = "/series"


# ---- reading ------------------------------------------------------------------------------------

def _bad(path, problem: str) -> ValueError:
    return ValueError(f"{path}: {problem}")


def _explain(message: str) -> str:
    low = message.lower()
    if "exceeds file size" in low or "too small" in low or "unexpected end" in low or "eof" in low:
        return "the file is truncated (cut short while it was written or copied)"
    if "not an rrd file" in low or "fourcc" in low:
        return "not a Rerun .rrd file (bad header)"
    return "the file is corrupt"


def _read_chunks(path: Path):
    """(entry, list of chunks) of the quad_mj recording in ``path``; ValueError when unreadable."""
    from rerun.chunk import RrdReader

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            reader = RrdReader(path)
            entries = reader.recordings()
        except ValueError:
            raise
        except Exception as err:  # the reader raises RuntimeError from Rust
            raise _bad(path, f"cannot read the recording: {_explain(str(err))} "
                             f"(Rerun: {err})") from None
    no_footer = any("no footer" in str(w.message) for w in caught)
    if not entries:
        raise _bad(path, "contains no recording (only a blueprint, or nothing)")
    entry = next((e for e in entries if e.application_id == APPLICATION_ID), entries[0])
    try:
        if no_footer:
            chunks = reader.stream(store=entry).to_chunks()
        else:
            chunks = reader.store(store=entry).stream().to_chunks()
    except Exception as err:
        raise _bad(path, f"cannot read the recording's chunks: {_explain(str(err))} "
                         f"(Rerun: {err})") from None
    return entry, chunks, no_footer


def _column_values(column) -> np.ndarray:
    """A list<double> (or list<list<...>>) arrow column as a float64 array (rows, width)."""
    import pyarrow as pa

    col = column.combine_chunks() if isinstance(column, pa.ChunkedArray) else column
    rows = col.to_pylist()
    return np.array([np.asarray(r if r is not None else [np.nan], dtype=np.float64).reshape(-1)
                     for r in rows])


def _entity_tables(chunks) -> tuple[dict, dict]:
    """Temporal data per entity as {entity: {component: (step, values)}} and static rows."""
    temporal: dict[str, dict[str, list]] = {}
    static: dict[str, dict[str, list]] = {}
    for chunk in chunks:
        rb = chunk.to_record_batch()
        entity = chunk.entity_path
        names = rb.schema.names
        if chunk.is_static:
            for name in names:
                if name.startswith("rerun.controls"):
                    continue
                static.setdefault(entity, {})[name] = rb.column(name).to_pylist()
            continue
        if "step" not in names:
            continue
        step = np.asarray(rb.column("step").to_pylist(), dtype=np.int64)
        sim = rb.column("sim_time").cast("int64").to_pylist() if "sim_time" in names else None
        for name in names:
            if name in ("step", "sim_time") or name.startswith("rerun.controls"):
                continue
            temporal.setdefault(entity, {}).setdefault(name, []).append((step, rb.column(name), sim))
    return temporal, static


def _series(temporal: dict, entity: str, component: str, n: int, path) -> np.ndarray | None:
    """Rows of ``entity``/``component`` ordered by step, as (n, width); None when absent."""
    parts = temporal.get(entity, {}).get(component)
    if not parts:
        return None
    steps = np.concatenate([p[0] for p in parts])
    values = np.concatenate([_column_values(p[1]) for p in parts if len(p[0])], axis=0) \
        if any(len(p[0]) for p in parts) else np.zeros((0, 1))
    order = np.argsort(steps, kind="stable")
    steps, values = steps[order], values[order]
    if len(steps) != n or not np.array_equal(steps, np.arange(n)):
        raise _bad(path, f"{entity} has {len(np.unique(steps))} of the {n} samples the recording "
                         "announces: the file is truncated or was written incompletely")
    return values


def read_flight(path) -> dict:
    """Read a recording written by :func:`quad_mj.viz.record_flight` back into a flight dict.

    Returns ``time`` (T,), ``position`` (T, 3), ``goal`` (3,), ``quaternion`` (T, 4) in MuJoCo's
    (w, x, y, z) order, ``euler``, ``body_rates`` (T, 3), ``rpm_command``, ``rotor_rpm`` (T, 4),
    ``action`` (T, k), ``reward_terms`` (name -> (T,)), ``reward``, ``return`` (T,) where they
    were recorded, every recorded extra series under its own key, ``meta`` (the recording's
    metadata: task, title, success, crashed, airframe, ...) and ``task``, ``title``,
    ``success``, ``crashed`` at the top level. Position and the time series are float64 as
    recorded; the quaternion comes from the pose (float32 in Rerun).

    Raises FileNotFoundError for a missing file and ValueError naming the file for one that is
    truncated, corrupt or not a quad_mj flight recording.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such recording")
    if path.stat().st_size == 0:
        raise _bad(path, "the file is empty (truncated: the recording was never written)")
    entry, chunks, no_footer = _read_chunks(path)
    temporal, static = _entity_tables(chunks)
    meta_rows = static.get("/", {}).get("quad_mj_meta")
    if not meta_rows:
        if no_footer:
            raise _bad(path, "the file is truncated: it has no footer and no quad_mj metadata")
        raise _bad(path, f"not a quad_mj flight recording (no quad_mj metadata; application "
                         f"{entry.application_id!r}); write flights with quad_mj.viz.record_flight")
    try:
        raw = meta_rows[0]
        meta = json.loads(raw[0] if isinstance(raw, list) else raw)
    except (TypeError, ValueError, IndexError) as err:
        raise _bad(path, f"its quad_mj metadata is unreadable ({err})") from None
    if meta.get("format") != "quad_mj.flight":
        raise _bad(path, "not a quad_mj flight recording (unknown metadata format)")
    if int(meta.get("format_version", 0)) > FORMAT_VERSION:
        raise _bad(path, f"written by a newer quad_mj (flight format {meta['format_version']}, "
                         f"this one reads up to {FORMAT_VERSION}); upgrade quad_mj")
    n = int(meta["num_samples"])

    def get(entity, component="Scalars:scalars"):
        return _series(temporal, entity, component, n, path)

    pos_parts = [get(f"{SERIES}/position/{a}") for a in AXES]
    if any(p is None for p in pos_parts):
        raise _bad(path, "has no position series: the file is truncated or not a quad_mj flight")
    position = np.stack([p[:, 0] for p in pos_parts], 1)
    parts = temporal[f"{SERIES}/position/x"]["Scalars:scalars"]
    steps = np.concatenate([p[0] for p in parts])
    ns = np.concatenate([np.asarray(p[2], dtype=np.int64) for p in parts])
    time = ns[np.argsort(steps, kind="stable")] / 1e9
    flight: dict = {"time": time, "position": position,
                    "goal": np.asarray(meta["goal"], dtype=np.float64)}
    quat = get("/world/quad", "Transform3D:quaternion")
    if quat is not None:
        flight["quaternion"] = quat[:, [3, 0, 1, 2]]
    for key, entity in (("euler", "euler"), ("body_rates", "body_rates"), ("action", "action"),
                        ("distance", "distance")):
        values = get(f"{SERIES}/{entity}")
        if values is not None:
            flight[key] = values[:, 0] if key == "distance" else values
    rotors = [get(f"{SERIES}/rpm/rotor{i + 1}") for i in range(4)]
    if all(r is not None for r in rotors):
        names = static.get(f"{SERIES}/rpm/rotor1", {}).get("SeriesLines:names", [[]])[0] or []
        for j, name in enumerate(names):
            key = "rpm_command" if name == "commanded" else "rotor_rpm"
            flight[key] = np.stack([r[:, j] for r in rotors], 1)
    terms = {}
    for name in meta.get("reward_terms", []):
        values = get(f"{SERIES}/reward/terms/{name}")
        if values is not None:
            terms[name] = values[:, 0]
    if terms:
        flight["reward_terms"] = terms
    for key, entity in (("reward", "total"), ("return", "return")):
        values = get(f"{SERIES}/reward/{entity}")
        if values is not None:
            flight[key] = values[:, 0]
    for name, width in meta.get("extras", {}).items():
        values = get(f"{SERIES}/extra/{name}")
        if values is not None:
            flight[name] = values[:, 0] if width == 1 else values
    flight["meta"] = meta
    for key in ("task", "title", "success", "crashed", "end_reason"):
        if key in meta:
            flight[key] = meta[key]
    if n > 1 and not np.all(np.diff(time) > 0):
        raise _bad(path, "its sim_time stamps are not increasing (corrupt recording)")
    return flight


# ---- figures ------------------------------------------------------------------------------------

def _pyplot():
    import matplotlib

    if "matplotlib.pyplot" not in sys.modules:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _title(flight: dict) -> str:
    return flight.get("title") or flight.get("task") or "quad_mj flight"


def plot_position(flight: dict, out, *, goal_radius: float = 0.10) -> Path:
    """Fig. 4 style: X, Y and Z against time with their references (dashed), one panel each."""
    plt = _pyplot()
    t, p, g = flight["time"], flight["position"], flight["goal"]
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 6.0), sharex=True, constrained_layout=True)
    for i, (ax, a) in enumerate(zip(axes, AXES)):
        ax.axhspan(g[i] - goal_radius, g[i] + goal_radius, color="tab:green", alpha=0.12, lw=0)
        ax.plot(t, p[:, i], color="tab:blue", lw=1.6, label=f"{a.upper()} (flown)")
        ax.axhline(g[i], color="tab:red", ls="--", lw=1.2, label=f"{a.upper()}* (reference)")
        ax.set_ylabel(f"{a.upper()} (m)")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(f"{_title(flight)}: position vs reference")
    out = Path(out)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_trajectory(flight: dict, out, *, goal_radius: float = 0.10) -> Path:
    """Fig. 5 style: the path in the XY, XZ and YZ planes and in 3D, with start and goal."""
    plt = _pyplot()
    p, g = flight["position"], flight["goal"]
    fig = plt.figure(figsize=(9.0, 7.5), constrained_layout=True)
    planes = (("X", "Y", 0, 1), ("X", "Z", 0, 2), ("Y", "Z", 1, 2))
    circle = np.linspace(0, 2 * np.pi, 100)
    for k, (a, b, i, j) in enumerate(planes):
        ax = fig.add_subplot(2, 2, k + 1)
        ax.plot(p[:, i], p[:, j], color="tab:blue", lw=1.5, label="path")
        ax.plot(p[0, i], p[0, j], "o", color="0.35", label="start")
        ax.plot(g[i], g[j], "*", color="tab:red", ms=12, label="goal")
        ax.plot(g[i] + goal_radius * np.cos(circle), g[j] + goal_radius * np.sin(circle),
                color="tab:green", lw=1, label="0.10 m ball")
        ax.set_xlabel(f"{a} (m)")
        ax.set_ylabel(f"{b} (m)")
        ax.set_title(f"{a}{b} projection")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        if k == 0:
            ax.legend(loc="best", fontsize=8)
    ax = fig.add_subplot(2, 2, 4, projection="3d")
    ax.plot(p[:, 0], p[:, 1], p[:, 2], color="tab:blue", lw=1.5)
    ax.scatter(*p[0], color="0.35", s=25)
    ax.scatter(*g, color="tab:red", marker="*", s=120)
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.set_zlabel("Z (m)")
    ax.set_title("3D path")
    span = np.ptp(np.vstack([p, g[None]]), axis=0).max() / 2 or 0.5
    centre = (np.vstack([p, g[None]]).max(0) + np.vstack([p, g[None]]).min(0)) / 2
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        setter(c - span * 1.05, c + span * 1.05)
    fig.suptitle(f"{_title(flight)}: trajectory")
    out = Path(out)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_states(flight: dict, out) -> Path | None:
    """Attitude, body rates, rotor speeds (commanded dashed, realized solid) and reward."""
    plt = _pyplot()
    t = flight["time"]
    panels = [k for k in ("euler", "body_rates", "rotor_rpm", "reward_terms") if k in flight]
    if not panels:
        return None
    fig, axes = plt.subplots(len(panels), 1, figsize=(7.0, 2.0 + 1.8 * len(panels)), sharex=True,
                             constrained_layout=True, squeeze=False)
    for ax, key in zip(axes[:, 0], panels):
        if key == "euler":
            for j, name in enumerate(("phi", "theta", "psi")):
                ax.plot(t, np.degrees(flight["euler"][:, j]), lw=1.2, label=name)
            ax.set_ylabel("Euler (deg)")
        elif key == "body_rates":
            for j, name in enumerate("PQR"):
                ax.plot(t, flight["body_rates"][:, j], lw=1.2, label=name)
            ax.set_ylabel("rates (rad/s)")
        elif key == "rotor_rpm":
            for j in range(4):
                line, = ax.plot(t, flight["rotor_rpm"][:, j], lw=1.2, label=f"rotor {j + 1}")
                if "rpm_command" in flight:
                    ax.plot(t, flight["rpm_command"][:, j], lw=0.8, ls="--", color=line.get_color())
            ax.set_ylabel("RPM")
        else:
            for name, values in flight["reward_terms"].items():
                ax.plot(t, values, lw=1.0, label=name)
            if "reward" in flight:
                ax.plot(t, flight["reward"], lw=1.4, color="k", label="reward")
            ax.set_ylabel("reward")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=7, ncol=5)
    axes[-1, 0].set_xlabel("time (s)")
    axes[0, 0].set_title(f"{_title(flight)}: states")
    out = Path(out)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


# ---- the report ---------------------------------------------------------------------------------

def flight_metrics(flight: dict) -> dict:
    """Table II metrics of a flight (read back or in memory), via quad_mj.eval.metrics."""

    return table2_metrics(flight["time"], flight["position"], flight["goal"],
                          crashed=bool(flight.get("crashed", False)))


def write_report(path, out_dir=None) -> dict:
    """Read ``path``, write ``metrics.json`` and the PNG figures to ``out_dir``; return the report.

    ``out_dir`` defaults to ``<stem>_report`` beside the recording. The returned dict holds the
    recording's summary (file, task, title, samples, duration, success, crashed, return),
    ``metrics`` (Table II) and ``figures`` (the paths written).
    """
    path = Path(path)
    flight = read_flight(path)
    out = Path(out_dir) if out_dir is not None else path.with_name(path.stem + "_report")
    out.mkdir(parents=True, exist_ok=True)
    metrics = flight_metrics(flight)
    figures = [plot_position(flight, out / "position.png"),
               plot_trajectory(flight, out / "trajectory.png")]
    states = plot_states(flight, out / "states.png")
    if states is not None:
        figures.append(states)
    meta = flight["meta"]
    report = {
        "file": str(path), "task": meta.get("task"), "title": meta.get("title"),
        "num_samples": int(meta["num_samples"]), "duration": float(flight["time"][-1] - flight["time"][0]),
        "goal": [float(v) for v in flight["goal"]],
        "success": meta.get("success"), "crashed": meta.get("crashed"),
        "end_reason": meta.get("end_reason"), "return": meta.get("return"),
        "metrics": metrics, "figures": [str(f) for f in figures],
    }
    (out / "metrics.json").write_text(json.dumps(report, indent=2) + "\n")
    return report


# ---- viewer -------------------------------------------------------------------------------------

def has_display() -> bool:
    """Whether a window can be opened: always on macOS/Windows, a DISPLAY or Wayland on Linux."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def viewer_command() -> list[str] | None:
    """The command that starts the Rerun viewer (rerun-sdk's ``rerun``), or None."""
    exe = shutil.which("rerun")
    if exe is None:
        candidate = Path(sys.executable).with_name("rerun")
        exe = str(candidate) if candidate.is_file() else None
    return [exe] if exe else None


def viewer_available() -> tuple[bool, str]:
    """(available, why not): a viewer binary and a display are both needed."""
    if viewer_command() is None:
        return False, "the rerun viewer binary is not on PATH"
    if not has_display():
        return False, "there is no display (DISPLAY / WAYLAND_DISPLAY unset)"
    return True, ""


def open_in_viewer(path) -> int:
    """Open ``path`` in the Rerun viewer and wait until it is closed; its exit status."""
    cmd = viewer_command()
    if cmd is None:
        raise FileNotFoundError("the rerun viewer binary is not on PATH (pip install rerun-sdk)")
    return subprocess.call(cmd + [str(path)])
