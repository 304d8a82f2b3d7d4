"""Write one flight to a Rerun recording (.rrd): the posed drone in 3D beside its time series.

A *flight* is a dict of numpy arrays sampled every Ts = 5 ms, sample 0 being the state right
after reset (T samples in all):

=================  ===========  ==========================================================
key                shape        meaning
=================  ===========  ==========================================================
``time``           (T,)         sample times [s], strictly increasing (required)
``position``       (T, 3)       world position [m], Z up (required)
``goal``           (3,)         goal position [m] (required)
``quaternion``     (T, 4)       attitude, MuJoCo (w, x, y, z) order (else built from euler)
``euler``          (T, 3)       Z-Y-X Euler angles (phi, theta, psi) [rad]
``body_rates``     (T, 3)       (P, Q, R) [rad/s]
``rpm_command``    (T, 4)       rotor speeds commanded by the mixer [RPM]
``rotor_rpm``      (T, 4)       realized rotor speeds (after the motor lag) [RPM]
``action``         (T, k)       the policy's action of the k unlocked channels
``reward_terms``   dict         name -> (T,): the terms of (31)-(32)
``reward``         (T,)         total reward of the step that ended at each sample
``success``,       scalars      optional flags; any other JSON-able scalar is kept as metadata
``crashed``
=================  ===========  ==========================================================

Quantities that belong to a step (``action``, ``rpm_command``, ``reward``, ``reward_terms``)
may have T - 1 rows (steps 1..T-1) instead of T; they are padded with NaN at t = 0. Any other
array with T (or T - 1) rows (for example ``velocity`` or ``full_action``) is recorded under
``/series/extra/<key>`` and comes back from :func:`quad_mj.viz.replay.read_flight`.

Layout of the recording (entity paths):

* ``/world`` (Z up): ``/world/quad`` carries one Transform3D per sample (the body pose), with the
  body axes, the arms, four rotor discs coloured by the realized rotor speed and four thrust
  arrows whose length is the rotor thrust (0.15 m at hover) as children; ``/world/trajectory``
  the flown path as a line strip, ``/world/goal`` the goal and its 0.10 m ball,
  ``/world/start`` the first position.
* ``/series/...`` time series on the ``sim_time`` timeline (a duration in seconds) and the
  ``step`` timeline (sample index): position and reference per axis, distance to the goal, Euler
  angles, body rates, commanded and realized RPM per rotor, actions, each reward term, the total
  reward and the cumulative return.
* ``/meta`` a JSON document of the scalars (task, title, success, ...), ``/info`` a short
  Markdown summary for the viewer.

The default blueprint (stored in the file) puts the 3D view on the left and the time series
on the right, as in the paper's Figs. 4-5.
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from quad_mj.sim.airframe import Airframe
from quad_mj.eval.control import CascadedController
from quad_mj.envs.core import QuadTaskCore
from quad_mj.eval.metrics import table2_metrics
from quad_mj.eval.rollouts import control_periods, episodes, rollout
from quad_mj.sim.physics import CONTROL_PERIOD, euler_zyx, quat_from_euler_zyx
from quad_mj.tasks.task import EndReason, get_task

TS = CONTROL_PERIOD
"""The sample period of a flight, Ts [s]: the control period."""

APPLICATION_ID = "quad_mj"
FORMAT_VERSION = 1
"""Bumped when the entity layout changes; stored in ``/meta``."""

CHANNEL_NAMES = ("a_T", "a_tau_x", "a_tau_y", "a_tau_z")
REWARD_TERM_ORDER = ("distance", "attitude", "velocity", "rate", "living")
AXES = "xyz"

STEP_KEYS = ("action", "rpm_command", "reward")
"""Keys whose first sample (t = 0, before any step) may be missing; padded with NaN."""
KNOWN_KEYS = {"time", "position", "goal", "quaternion", "euler", "body_rates", "rpm_command",
              "rotor_rpm", "action", "reward_terms", "reward", "action_names"}

# Colours (RGBA uint8).
_C_PATH = (70, 130, 200, 255)
_C_GOAL = (40, 170, 70, 255)
_C_BALL = (40, 170, 70, 90)
_C_START = (120, 120, 120, 255)
_C_ARM = (60, 60, 66, 255)
_C_THRUST = (230, 120, 30, 255)
_C_AXES = ((220, 40, 40, 255), (40, 170, 40, 255), (40, 90, 230, 255))


# ---- input normalisation ------------------------------------------------------------------------

def _array(flight: Mapping, key: str, width: int | None, length: int, *, step: bool = False
           ) -> np.ndarray | None:
    """``flight[key]`` as float64 (length,) or (length, width); None when absent."""
    if key not in flight or flight[key] is None:
        return None
    a = np.asarray(flight[key], dtype=np.float64)
    if width is not None and a.ndim == 1 and width == 1:
        a = a[:, None]
    if width is not None and (a.ndim != 2 or (width > 0 and a.shape[1] != width)):
        want = f"(T, {width})" if width > 0 else "(T, k)"
        raise ValueError(f"flight[{key!r}] must have shape {want}, got {a.shape}")
    if width is None and a.ndim != 1:
        raise ValueError(f"flight[{key!r}] must have shape (T,), got {a.shape}")
    if a.shape[0] == length - 1 and (step or key in STEP_KEYS):
        pad = np.full((1,) + a.shape[1:], np.nan)
        a = np.concatenate([pad, a], axis=0)
    if a.shape[0] != length:
        raise ValueError(f"flight[{key!r}] has {a.shape[0]} samples, but time has {length}"
                         + (" (or T - 1 for a per-step quantity)" if step or key in STEP_KEYS else ""))
    return a


def normalize_flight(flight: Mapping) -> dict:
    """A validated copy of ``flight`` with every per-sample array at T rows (see module doc).

    Samples after the first non-finite position are dropped (the flight diverged) and
    ``crashed`` is set; raises ValueError for a missing required key or a wrong shape.
    """
    if not isinstance(flight, Mapping):
        raise TypeError(f"flight must be a dict of arrays, got {type(flight).__name__}")
    for key in ("time", "position", "goal"):
        if key not in flight:
            raise ValueError(f"flight has no {key!r} (required keys: time, position, goal)")
    time = np.asarray(flight["time"], dtype=np.float64).reshape(-1)
    n = time.shape[0]
    if n < 1:
        raise ValueError("flight['time'] is empty")
    if n > 1 and not np.all(np.diff(time) > 0):
        raise ValueError("flight['time'] must be strictly increasing")
    out: dict[str, Any] = {"time": time}
    out["position"] = _array(flight, "position", 3, n)
    goal = np.asarray(flight["goal"], dtype=np.float64).reshape(-1)
    if goal.shape != (3,) or not np.all(np.isfinite(goal)):
        raise ValueError(f"flight['goal'] must be 3 finite numbers, got {flight['goal']!r}")
    out["goal"] = goal
    out["quaternion"] = _array(flight, "quaternion", 4, n)
    out["euler"] = _array(flight, "euler", 3, n)
    out["body_rates"] = _array(flight, "body_rates", 3, n)
    out["rpm_command"] = _array(flight, "rpm_command", 4, n)
    out["rotor_rpm"] = _array(flight, "rotor_rpm", 4, n)
    out["action"] = _array(flight, "action", 0, n)
    out["reward"] = _array(flight, "reward", None, n, step=True)
    terms = flight.get("reward_terms") or {}
    if not isinstance(terms, Mapping):
        raise ValueError("flight['reward_terms'] must be a dict name -> (T,) array")
    ordered = [k for k in REWARD_TERM_ORDER if k in terms] + [k for k in terms if k not in REWARD_TERM_ORDER]
    out["reward_terms"] = {}
    for name in ordered:
        if not str(name).replace("_", "").isalnum():
            raise ValueError(f"reward term name {name!r}: use letters, digits and '_'")
        out["reward_terms"][str(name)] = _array(terms, name, None, n, step=True)

    # Attitude: the quaternion is the truth; fill whichever of quaternion / euler is missing.

    if out["quaternion"] is None:
        out["quaternion"] = (quat_from_euler_zyx(out["euler"]) if out["euler"] is not None
                             else np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)))
    norm = np.linalg.norm(out["quaternion"], axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        out["quaternion"] = out["quaternion"] / np.where(norm > 0, norm, 1.0)
    if out["euler"] is None:
        out["euler"] = euler_zyx(out["quaternion"])

    extras, meta = {}, {}
    for key, value in flight.items():
        if key in KNOWN_KEYS or key in out:
            continue
        if isinstance(value, (str, bool, int, float, np.bool_, np.integer, np.floating)) or value is None:
            meta[key] = value.item() if isinstance(value, np.generic) else value
            continue
        arr = np.asarray(value)
        if arr.dtype.kind in "biuf" and arr.ndim in (1, 2) and arr.shape[0] in (n, n - 1) and n > 1:
            if not str(key).replace("_", "").isalnum():
                continue
            extras[key] = _array(flight, key, (arr.shape[1] if arr.ndim == 2 else 1), n, step=True)
        elif arr.ndim == 0 and arr.dtype.kind in "biuf":
            meta[key] = arr.item()
    out["extras"] = extras
    out["meta"] = meta
    if "action_names" in flight and flight["action_names"] is not None:
        out["action_names"] = [str(s) for s in flight["action_names"]]

    finite = np.all(np.isfinite(out["position"]), axis=1) & np.all(np.isfinite(out["quaternion"]), axis=1)
    if not finite[0]:
        raise ValueError("flight['position'] (or 'quaternion') is not finite at t = 0")
    if not finite.all():
        cut = int(np.argmin(finite))
        warnings.warn(f"flight diverged at t = {time[cut]:.3f} s: recording the {cut} finite "
                      "samples before it and marking it crashed", RuntimeWarning, stacklevel=3)
        for key, value in list(out.items()):
            if isinstance(value, np.ndarray) and key != "goal":
                out[key] = value[:cut]
        out["reward_terms"] = {k: v[:cut] for k, v in out["reward_terms"].items()}
        out["extras"] = {k: v[:cut] for k, v in out["extras"].items()}
        out["meta"]["crashed"] = True
    return out


# ---- colours ------------------------------------------------------------------------------------

_RAMP = np.array([[40, 60, 200], [40, 200, 220], [250, 220, 40], [230, 40, 30]], dtype=np.float64)


def rpm_colors(rpm: np.ndarray, rpm_min: float, rpm_max: float) -> np.ndarray:
    """RGBA uint8 colours of rotor speeds: blue at rpm_min, cyan, yellow, red at rpm_max."""
    f = np.clip((np.asarray(rpm, dtype=np.float64) - rpm_min) / (rpm_max - rpm_min), 0.0, 1.0)
    f = np.where(np.isfinite(f), f, 0.0)
    x = f * (len(_RAMP) - 1)
    i = np.minimum(np.floor(x).astype(int), len(_RAMP) - 2)
    w = (x - i)[..., None]
    rgb = _RAMP[i] * (1 - w) + _RAMP[i + 1] * w
    alpha = np.full(rgb.shape[:-1] + (1,), 210.0)
    return np.concatenate([rgb, alpha], -1).round().astype(np.uint8)


# ---- the blueprint ------------------------------------------------------------------------------

POSITION_MIN_HALF_SPAN = 0.05
"""Smallest half-height of an X/Y/Z panel around its reference [m]."""
DISTANCE_MIN_SPAN = 0.1
"""Smallest height of the distance-to-goal panel, from 0 [m]."""
EULER_MIN_HALF_SPAN = 0.01
"""Smallest half-height of the Euler-angle panel around 0 [rad]."""
RATE_MIN_HALF_SPAN = 0.05
"""Smallest half-height of the body-rate panel around 0 [rad/s]."""
REWARD_MIN_HALF_SPAN = 0.05
"""Smallest half-height of the reward panels (and the extra panel) around the data's middle."""
RANGE_MARGIN = 0.05
"""Padding added on each side, as a fraction of the data's span, when the data overflows the
minimum window."""


def panel_range(values, reference: float | None = None, min_half_span: float = 0.0, *,
                floor: float | None = None, margin: float = RANGE_MARGIN) -> tuple[float, float]:
    """The y range ``(lo, hi)`` of a plot of ``values``: at least ``reference +- min_half_span``.

    Without this, a flat line (a hover holds X to 1e-12 m) auto-ranges to its numerical noise.
    The minimum window is centred on ``reference`` (default: the middle of the finite data).
    Data that fits in the window gets the window itself; data that overflows it gets the union
    of the window and the data, padded by ``margin`` times the data's span on each side, so
    nothing is cut off. ``floor``, if given, clips the lower end (a distance is >= 0). NaN and
    infinite values are ignored; with no finite value the window alone is returned.
    """
    a = np.asarray(values, dtype=np.float64).reshape(-1)
    a = a[np.isfinite(a)]
    h = abs(float(min_half_span))
    if a.size == 0:
        centre = 0.0 if reference is None else float(reference)
        lo, hi = centre - h, centre + h
    else:
        d_lo, d_hi = float(a.min()), float(a.max())
        centre = 0.5 * (d_lo + d_hi) if reference is None else float(reference)
        lo, hi = centre - h, centre + h
        if d_lo < lo or d_hi > hi:
            pad = margin * (d_hi - d_lo)
            lo, hi = min(lo, d_lo - pad), max(hi, d_hi + pad)
    if floor is not None:
        lo = max(lo, float(floor))
        hi = max(hi, lo)
    if hi <= lo:  # min_half_span = 0 and flat data: any visible window will do
        lo, hi = lo - 0.5, hi + 0.5
    return lo, hi


def panel_ranges(flight: Mapping | None, airframe: Airframe | None = None) -> dict[str, tuple[float, float]]:
    """The y range of each time-series panel of :func:`default_blueprint`, keyed by entity origin.

    ``flight`` is a normalized flight (:func:`normalize_flight`) or None; ``airframe`` (else
    ``flight["airframe"]`` when that is an :class:`~quad_mj.sim.airframe.Airframe`, else the Table I
    airframe) gives the rotor-speed limits. Positions get at least +-5 cm around the goal, the
    distance [0, 0.1 m], Euler angles +-0.01 rad, body rates +-0.05 rad/s, the rotors the
    airframe's [rpm_min, rpm_max], the actions [-1, 1] and the rewards (and extras) +-0.05
    around the middle of their data; each widens to cover data outside it. Panels that need
    data (positions, rewards, extras) are missing when ``flight`` is None.
    """
    if airframe is None and flight is not None and isinstance(flight.get("airframe"), Airframe):
        airframe = flight["airframe"]
    airframe = airframe or Airframe()
    rpm_mid = 0.5 * (airframe.rpm_min + airframe.rpm_max)
    rpm_half = 0.5 * (airframe.rpm_max - airframe.rpm_min)

    def data(key) -> np.ndarray | None:
        value = None if flight is None else flight.get(key)
        return None if value is None else np.asarray(value, dtype=np.float64)

    def values(*arrays) -> np.ndarray:
        """The arrays that are present, flattened into one (empty when none is)."""
        present = [x.reshape(-1) for x in arrays if x is not None]
        return np.concatenate(present) if present else np.empty(0)

    out: dict[str, tuple[float, float]] = {}
    p, g = data("position"), data("goal")
    if p is not None and g is not None:
        for i, a in enumerate(AXES):
            out[f"/series/position/{a}"] = panel_range(p[:, i], g[i], POSITION_MIN_HALF_SPAN)
        out["/series/distance"] = panel_range(np.linalg.norm(p - g, axis=1), 0.0,
                                              DISTANCE_MIN_SPAN, floor=0.0)
    else:
        out["/series/distance"] = (0.0, DISTANCE_MIN_SPAN)
    out["/series/euler"] = panel_range(values(data("euler")), 0.0, EULER_MIN_HALF_SPAN)
    out["/series/body_rates"] = panel_range(values(data("body_rates")), 0.0, RATE_MIN_HALF_SPAN)
    cmd, rotor = data("rpm_command"), data("rotor_rpm")
    for i in range(4):
        out[f"/series/rpm/rotor{i + 1}"] = panel_range(
            values(*(x[:, i] for x in (cmd, rotor) if x is not None)), rpm_mid, rpm_half)
    out["/series/action"] = panel_range(values(data("action")), 0.0, 1.0)
    terms = (flight or {}).get("reward_terms") or {}
    if terms:
        out["/series/reward/terms"] = panel_range(values(*(np.asarray(v, dtype=np.float64)
                                                           for v in terms.values())),
                                                  None, REWARD_MIN_HALF_SPAN)
    reward = data("reward")
    if reward is not None:
        out["/series/reward"] = panel_range(values(reward, np.nancumsum(reward)), None,
                                            REWARD_MIN_HALF_SPAN)
    extras = (flight or {}).get("extras") or {}
    if extras:
        out["/series/extra"] = panel_range(values(*(np.asarray(v, dtype=np.float64)
                                                    for v in extras.values())),
                                           None, REWARD_MIN_HALF_SPAN)
    return out


def default_blueprint(flight: Mapping | None = None, airframe: Airframe | None = None):
    """The layout of the paper's Figs. 4-5: the 3D flight beside the position time series.

    Left: the 3D view (trajectory, goal ball, posed drone) over a short text summary. Middle:
    X, Y, Z against their references and the distance to the goal (Fig. 4). Right: tabs with
    attitude and rates, the rotors (commanded vs realized RPM, one plot per rotor), the actions,
    and the reward terms with the cumulative return. Each plot opens on the y range of
    :func:`panel_ranges` (zoom and pan stay free), so that a flat line is not blown up into
    its numerical noise.
    """
    import rerun.blueprint as rrb

    ranges = panel_ranges(flight, airframe)

    def ts(name, origin, **kw):
        if origin in ranges:
            kw["axis_y"] = rrb.ScalarAxis(range=ranges[origin], zoom_lock=False)
        return rrb.TimeSeriesView(name=name, origin=origin, **kw)

    position = rrb.Vertical(*[ts(f"{a.upper()} (m)", f"/series/position/{a}") for a in AXES],
                            ts("distance to goal (m)", "/series/distance"), name="position")
    attitude = rrb.Vertical(ts("Euler angles (rad)", "/series/euler"),
                            ts("body rates (rad/s)", "/series/body_rates"), name="attitude")
    rotors = rrb.Grid(*[ts(f"rotor {i + 1} (RPM)", f"/series/rpm/rotor{i + 1}") for i in range(4)],
                      grid_columns=2, name="rotors")
    actions = ts("actions", "/series/action")
    reward = rrb.Vertical(ts("reward terms", "/series/reward/terms"),
                          ts("reward and return", "/series/reward", contents=[
                              "/series/reward/total", "/series/reward/return"]), name="reward")
    tabs = [attitude, rotors, actions, reward]
    if flight is not None and flight.get("extras"):
        tabs.append(ts("extra", "/series/extra"))
    world = rrb.Spatial3DView(name="3D flight", origin="/world",
                              contents=["/world/**", "- /world/camera/**"])
    left = [world, rrb.TextDocumentView(name="flight", origin="/info")]
    shares = [6, 1]
    if flight is not None and flight.get("has_video"):
        left.insert(1, rrb.Spatial2DView(name="chase camera", origin="/camera"))
        shares = [4, 3, 1]
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Vertical(*left, row_shares=shares), position,
                       rrb.Tabs(*tabs, active_tab=0), column_shares=[5, 3, 3]),
        rrb.TimePanel(timeline="sim_time"),
        collapse_panels=False,
    )


# ---- recording ----------------------------------------------------------------------------------

def _channel_names(task_name: str, k: int, flight: Mapping) -> list[str]:
    if flight.get("action_names") and len(flight["action_names"]) == k:
        return list(flight["action_names"])
    if task_name:
        try:

            channels = get_task(task_name).channels
            if len(channels) == k:
                return [CHANNEL_NAMES[c] for c in channels]
        except (ValueError, TypeError):
            pass
    if k == 4:
        return list(CHANNEL_NAMES)
    return [f"a{i}" for i in range(k)]


def _summary(meta: dict, metrics: dict | None) -> str:
    lines = [f"# {meta.get('title') or 'quad_mj flight'}", ""]
    if meta.get("task"):
        lines.append(f"* task: **{meta['task']}**")
    lines.append(f"* {meta['num_samples']} samples, {meta['duration']:.3f} s, goal "
                 f"({', '.join(f'{g:.2f}' for g in meta['goal'])}) m")
    for key in ("success", "crashed", "end_reason", "return"):
        if meta.get(key) is not None:
            value = meta[key]
            lines.append(f"* {key}: {value:.3f}" if isinstance(value, float) else f"* {key}: {value}")
    if metrics:
        lines.append(f"* final error {metrics['final_error']:.3f} m, RMSE 3D "
                     f"{metrics['rmse_3d']:.3f} m")
    return "\n".join(lines)


def record_flight(path, flight: dict, *, task_name: str = "", title: str = "",
                  airframe: Airframe | None = None, video: Mapping | None = None) -> Path:
    """Write ``flight`` (see the module docstring) to the Rerun file ``path``; returns the path.

    ``task_name`` names the task (it also names the action channels); ``title`` becomes the
    recording's name; ``airframe`` gives the rotor geometry and RPM range for the drone's
    drawing (default: the Table I airframe). ``video``, optional, is camera frames to store
    beside the flight: ``{"time": (N,), "jpeg": [bytes, ...]}`` as made by
    :func:`quad_mj.viz.video.render_frames`. Nothing is shown: the data goes to the file only
    (no viewer is spawned). Raises ValueError for a malformed flight; see
    :func:`safe_record_flight` for the variant that only warns.
    """
    import rerun as rr

    airframe = airframe or Airframe()
    f = normalize_flight(flight)
    if video is not None:
        f["has_video"] = True
    path = Path(path)
    if path.suffix != ".rrd":
        raise ValueError(f"recording path {str(path)!r} must end in .rrd")
    path.parent.mkdir(parents=True, exist_ok=True)
    t, p, g = f["time"], f["position"], f["goal"]
    n = len(t)
    return_ = np.nancumsum(f["reward"]) if f["reward"] is not None else None
    task_name = task_name or str(f["meta"].get("task") or "")
    title = title or str(f["meta"].get("title") or "")
    meta: dict[str, Any] = {
        **f["meta"],  # the flight's own scalars first: the layout keys below win
        "format": "quad_mj.flight", "format_version": FORMAT_VERSION,
        "task": task_name, "title": title, "num_samples": n,
        "t0": float(t[0]), "duration": float(t[-1] - t[0]), "dt": TS,
        "goal": [float(v) for v in g],
        "airframe": {k: (list(v) if isinstance(v, tuple) else v)
                     for k, v in vars(airframe).items()},
        "action_names": _channel_names(task_name, f["action"].shape[1], f) if f["action"] is not None else [],
        "reward_terms": list(f["reward_terms"]),
        "extras": {k: int(v.shape[1]) for k, v in f["extras"].items()},
        "return": float(return_[-1]) if return_ is not None else None,
    }
    metrics = None
    try:

        metrics = table2_metrics(t, p, g, crashed=bool(meta.get("crashed", False)))
    except (ImportError, ValueError):
        pass

    rec = rr.RecordingStream(APPLICATION_ID, make_default=False, make_thread_default=False)
    try:
        rec.save(str(path), default_blueprint=default_blueprint(f, airframe))
        rec.send_recording_name(title or task_name or path.stem)
        # Whole nanoseconds, rounded (Rerun would truncate t * 1e9): read back as ns / 1e9.
        sim_ns = np.round(t * 1e9).astype("timedelta64[ns]")
        idx = [rr.TimeColumn("sim_time", duration=sim_ns), rr.TimeColumn("step", sequence=np.arange(n))]

        def series(entity: str, values: np.ndarray, names: list[str], colors=None) -> None:
            values = values.reshape(n, -1)
            rec.send_columns(entity, indexes=idx, columns=rr.Scalars.columns(scalars=values))
            rec.log(entity, rr.SeriesLines(names=names, colors=colors), static=True)

        # -- static scene
        rec.log("/", rr.AnyValues(quad_mj_meta=json.dumps(meta, default=_json_default)), static=True)
        rec.log("/meta", rr.TextDocument(json.dumps(meta, indent=1, default=_json_default),
                                         media_type="text/plain"), static=True)
        rec.log("/info", rr.TextDocument(_summary(meta, metrics), media_type=rr.MediaType.MARKDOWN),
                static=True)
        rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log("/world/goal", rr.Points3D([g], radii=0.02, colors=[_C_GOAL], labels=["goal"]),
                static=True)
        rec.log("/world/goal/ball", rr.Ellipsoids3D(centers=[g], half_sizes=[[0.10] * 3],
                                                    colors=[_C_BALL], fill_mode="MajorWireframe"),
                static=True)
        rec.log("/world/start", rr.Points3D([p[0]], radii=0.02, colors=[_C_START], labels=["start"]),
                static=True)
        rec.log("/world/trajectory", rr.LineStrips3D([p], radii=0.006, colors=[_C_PATH]), static=True)

        # -- the drone: pose per sample, geometry static in the body frame
        r = np.asarray(airframe.rotor_positions, dtype=np.float64)
        rotor_radius = float(airframe.rotor_radius)
        q = f["quaternion"]
        rec.send_columns("/world/quad", indexes=idx, columns=rr.Transform3D.columns(
            translation=p, quaternion=q[:, [1, 2, 3, 0]]))
        axis = 0.6 * float(airframe.arm_length) + 0.05
        rec.log("/world/quad/axes", rr.Arrows3D(vectors=np.eye(3) * axis, colors=list(_C_AXES),
                                                radii=0.006, labels=["x", "y", "z"]), static=True)
        rec.log("/world/quad/arms", rr.LineStrips3D([[[0, 0, 0], ri] for ri in r], radii=0.012,
                                                    colors=[_C_ARM]), static=True)
        rec.log("/world/quad/hub", rr.Boxes3D(half_sizes=[[0.05, 0.05, 0.02]], colors=[_C_ARM],
                                              fill_mode="Solid"), static=True)
        disc = r + np.array([0.0, 0.0, 0.01])
        rec.log("/world/quad/rotors", rr.Ellipsoids3D(
            centers=disc, half_sizes=[[rotor_radius, rotor_radius, 0.004]] * 4, fill_mode="Solid",
            labels=[f"rotor {i + 1}" for i in range(4)], show_labels=False), static=True)
        rpm = f["rotor_rpm"] if f["rotor_rpm"] is not None else f["rpm_command"]
        # Static data would shadow the per-sample components, so only the constant parts of the
        # rotor discs and thrust arrows are static.
        rec.log("/world/quad/thrust", rr.Arrows3D.from_fields(
            origins=disc, colors=[_C_THRUST], radii=0.005,
            vectors=None if rpm is not None else [[0, 0, 0.15]] * 4), static=True)
        if rpm is not None:
            rpm_filled = np.where(np.isfinite(rpm), rpm, airframe.hover_rpm)
            colors = rpm_colors(rpm_filled, airframe.rpm_min, airframe.rpm_max).reshape(n * 4, 4)
            rec.send_columns("/world/quad/rotors", indexes=idx,
                             columns=rr.Ellipsoids3D.columns(colors=colors).partition([4] * n))
            length = 0.15 * (rpm_filled / airframe.hover_rpm) ** 2
            vectors = np.zeros((n, 4, 3))
            vectors[..., 2] = length
            rec.send_columns("/world/quad/thrust", indexes=idx, columns=rr.Arrows3D.columns(
                vectors=vectors.reshape(n * 4, 3)).partition([4] * n))

        # -- time series
        for i, a in enumerate(AXES):
            series(f"/series/position/{a}", np.stack([p[:, i], np.full(n, g[i])], 1),
                   [a, f"{a}* (reference)"], [_C_PATH, (200, 60, 60, 255)])
        series("/series/distance", np.linalg.norm(p - g, axis=1), ["||p - p*||"])
        series("/series/euler", f["euler"], ["phi (roll)", "theta (pitch)", "psi (yaw)"])
        if f["body_rates"] is not None:
            series("/series/body_rates", f["body_rates"], ["P", "Q", "R"])
        for i in range(4):
            cols = [(k, f[k][:, i]) for k in ("rpm_command", "rotor_rpm") if f[k] is not None]
            if cols:
                series(f"/series/rpm/rotor{i + 1}", np.stack([c for _, c in cols], 1),
                       ["commanded" if k == "rpm_command" else "realized" for k, _ in cols],
                       [(150, 150, 150, 255) if k == "rpm_command" else (230, 120, 30, 255)
                        for k, _ in cols])
        if f["action"] is not None:
            series("/series/action", f["action"], meta["action_names"])
        for name, values in f["reward_terms"].items():
            series(f"/series/reward/terms/{name}", values, [name])
        if f["reward"] is not None:
            series("/series/reward/total", f["reward"], ["reward"])
            series("/series/reward/return", return_, ["return (cumulative)"])
        for name, values in f["extras"].items():
            series(f"/series/extra/{name}", values,
                   [name] if values.shape[1] == 1 else [f"{name}[{j}]" for j in range(values.shape[1])])

        # -- optional camera frames
        if video is not None:
            vt = np.asarray(video["time"], dtype=np.float64)
            blobs = list(video["jpeg"])
            if len(blobs) != len(vt):
                raise ValueError("video['time'] and video['jpeg'] differ in length")
            if blobs:
                rec.send_columns("/camera", indexes=[rr.TimeColumn("sim_time", duration=vt)],
                                 columns=rr.EncodedImage.columns(blob=blobs,
                                                                 media_type=["image/jpeg"] * len(blobs)))
        rec.flush()
    finally:
        rec.disconnect()
    return path


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return str(obj)


def safe_record_flight(path, flight: dict, **kwargs) -> Path | None:
    """:func:`record_flight`, but a failure only warns (RuntimeWarning) and returns None.

    For training and evaluation loops, where a broken recording must not end the run. A
    partial file left by the failure is removed.
    """
    try:
        return record_flight(path, flight, **kwargs)
    except Exception as err:  # noqa: BLE001 - anything that goes wrong in logging
        warnings.warn(f"quad_mj: could not record the flight to {path}: "
                      f"{type(err).__name__}: {err}", RuntimeWarning, stacklevel=2)
        try:
            if path is not None and Path(path).suffix == ".rrd" and Path(path).is_file():
                os.remove(path)
        except OSError:
            pass
        return None


# ---- making a flight ----------------------------------------------------------------------------

def collect_flight(task="pitch", policy: Callable | None = None, *, seed: int | None = 0,
                   seconds: float | None = None, airframe: Airframe | None = None,
                   stop_at_end: bool = True, **core_kwargs) -> dict:
    """Fly one episode of ``task`` on :class:`quad_mj.envs.core.QuadTaskCore`; a flight dict.

    The episode is the env's first for ``seed`` (the task's own start and goal draws), flown
    by the rollout loop of evaluation, :func:`quad_mj.eval.rollouts.rollout`, so a crash is
    the same as in evaluation. ``policy`` maps the (1, obs_dim) observation to a (1, k) action
    (default: the cascaded baseline controller, :class:`quad_mj.eval.control.CascadedController`).
    The episode ends when the env ends it (crash, success after the dwell, time limit) if
    ``stop_at_end``, else it runs ``seconds`` (default: the task's horizon) regardless of
    success (a crash still ends it). The flight has every key of the module docstring plus
    ``velocity``, ``success``, ``crashed``, ``end_reason`` (the first end the env gave, a crash
    overriding it) and ``seed``.
    """
    core = QuadTaskCore(task, 1, airframe=airframe, seed=seed, **core_kwargs)
    if policy is None:
        policy = CascadedController(core.task, core.airframe)
    horizon = core.task.horizon if seconds is None else float(seconds)
    obs = core.reset()
    ep = episodes(rollout(policy, core, control_periods(horizon), obs=obs, stop_at_end=stop_at_end))[0]

    def after_reset(a: np.ndarray) -> np.ndarray:       # a step's quantity: NaN at t = 0
        return np.concatenate([np.full((1,) + a.shape[1:], np.nan), a])

    reason = EndReason(ep["end_reason"])
    return {
        "time": ep["time"], "position": ep["position"], "goal": ep["goal"], "quaternion": ep["quaternion"],
        "euler": ep["euler"], "body_rates": ep["body_rates"], "rotor_rpm": ep["rotor_rpm"],
        "rpm_command": after_reset(ep["rpm_command"][1:]), "action": after_reset(ep["action"]),
        "reward_terms": {k: after_reset(v) for k, v in ep["reward_terms"].items()},
        "reward": after_reset(ep["reward"]),
        "velocity": ep["velocity"],
        "success": reason == EndReason.SUCCESS,
        "crashed": ep["crashed"],
        "end_reason": reason.name.lower(),
        "seed": seed,
    }


__all__ = ["record_flight", "safe_record_flight", "collect_flight", "normalize_flight",
           "default_blueprint", "panel_range", "panel_ranges", "rpm_colors", "TS", "APPLICATION_ID",
           "FORMAT_VERSION"]
