"""One evaluation path for every policy: noise-free flights, Table II metrics, records.

A policy is any callable (N, obs_dim) -> (N, k): the baseline controller (:func:`make_policy`),
or a trained actor that ``quad-mj eval checkpoint=RUN_DIR`` (:mod:`quad_mj.rl.evaluate`) loads
and hands over; this module knows nothing of training. The flights of one call are
flown together as one batch (:class:`~quad_mj.envs.core.QuadTaskCore`), so the evaluation
uses the same physics, observation and episode-end code as training.

Evaluation episodes run for the whole horizon: the success ending of training is switched
off (``dwell_time = inf``) so that final errors and steady-state metrics refer to the end of
the horizon, as in the paper's Table II. A flight *succeeds* when it did not crash and its
error stayed within the goal radius (0.10 m) over the task's dwell time (1 s) at the end;
it *crashed* when it went out of bounds or diverged (it is then recorded up to that step).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from quad_mj.sim.airframe import Airframe
from quad_mj.envs.conditions import plant_draw_of
from quad_mj.eval.control import CascadedController
from quad_mj.eval.metrics import PAPER_SAC_STAGE2, aggregate, table2_metrics
from quad_mj.eval.rollouts import episodes as split_episodes
from quad_mj.eval.rollouts import fly_batch, sample_starts
from quad_mj.tasks.sim2real import NOMINAL, ROBUST_SUITE
from quad_mj.tasks.task import TASKS, InitialStateSampler, Task, get_task
from quad_mj.eval.recording import safe_record_flight

Policy = Callable[[np.ndarray], np.ndarray]
"""A policy maps (N, obs_dim) float32 observations to (N, k) actions in [-1, 1]."""


def evaluation_task(task: str | Task, horizon: float | None = None, start=None) -> Task:
    """The task as evaluated: full horizon (no success ending), optional fixed start."""
    task = get_task(task)
    changes = {"dwell_time": math.inf}
    if horizon is not None:
        changes["horizon"] = float(horizon)
    if start is not None:
        changes["initial_state"] = InitialStateSampler(position_mean=tuple(float(v) for v in start),
                                                       position_std=(0.0, 0.0, 0.0))
    return task.with_options(**changes)


def fly(policy: Policy, task: str | Task, episodes: int = 5, *, seed: int = 0, start=None,
        horizon: float | None = None, airframe: Airframe | None = None,
        motor_model: str = "rpm", reset_policy: Callable[[], None] | None = None,
        nthread: int | None = None, controller_airframe: Airframe | None = None) -> list[dict]:
    """Fly ``episodes`` noise-free episodes at once; returns one flight dict per episode.

    Starts and goals are the env's first episodes for ``seed`` (the task's samplers, row k's
    generator), or ``start`` for all. A flight holds arrays sampled every Ts from t = 0 (after
    reset): time, position, goal, quaternion, euler, body_velocity, body_rates, rpm_command,
    rotor_rpm, action (NaN at t=0), reward (0 at t=0), reward_terms; and the scalars crashed,
    end_reason, success, steps. ``airframe``: the plant; ``controller_airframe``: the airframe
    whose mixer turns the policy's actions into rotor speeds (default: the plant's).
    """
    if int(episodes) < 1:
        raise ValueError(f"episodes must be at least 1, got {episodes!r}")
    base = get_task(task)
    dwell_time = base.dwell_time if math.isfinite(base.dwell_time) else 1.0
    task = evaluation_task(base, horizon, start)
    starts, goals = sample_starts(task, episodes, seed, airframe)
    if reset_policy is not None:
        reset_policy()
    rec = fly_batch(policy, task, starts, goals, task.horizon, airframe, motor_model, seed=seed, nthread=nthread,
                    controller_airframe=controller_airframe)
    dwell = max(1, int(round(dwell_time / task.control_period)))
    flights = []
    for ep in split_episodes(rec):
        k = len(ep["time"])
        pad = lambda a: np.concatenate([np.full((1,) + a.shape[1:], np.nan), a])
        flights.append({
            **{key: ep[key] for key in ("time", "goal", "position", "quaternion", "euler",
                                        "body_velocity", "body_rates", "rotor_rpm", "rpm_command")},
            "action": pad(ep["action"]),
            "reward": np.concatenate([[0.0], ep["reward"]]),
            "reward_terms": {name: np.concatenate([[0.0], v]) for name, v in ep["reward_terms"].items()},
            "crashed": ep["crashed"], "end_reason": ep["end_reason"], "steps": k - 1,
            "success": bool(not ep["crashed"] and np.all(ep["distance"][-dwell:] <= task.goal_radius)),
            "task": task.name, "conditions": ep["conditions"],
        })
    return flights


def flight_metrics(flight: dict) -> dict:
    """Table II metrics of one flight, with its outcome and, under sim-to-real conditions, what
    its plant and wind were (``perturbation``)."""
    m = table2_metrics(flight["time"], flight["position"], flight["goal"], crashed=flight["crashed"])
    m.update({"success": flight["success"], "crashed": flight["crashed"],
              "return": float(np.sum(flight["reward"])), "steps": flight["steps"],
              "start": flight["position"][0].tolist(), "goal": flight["goal"].tolist()})
    if "conditions" in flight:
        m["perturbation"] = perturbation(flight["conditions"])
    return m


def perturbation(conditions: Mapping) -> dict:
    """A flight's plant draw and wind in words (multipliers of the nominal plant); the plant row
    read by field (:func:`~quad_mj.envs.conditions.plant_draw_of`)."""
    plant = plant_draw_of(conditions["plant"])
    named = {"mass": plant["mass"], "inertia_mean": plant["inertia"].mean(), "arm_length": plant["arm_length"],
             "ct": plant["ct"], "cq": plant["cq"], "motor_time_constant": plant["motor_time_constant"],
             "motor_time_constant_down": plant["motor_time_constant_down"], "rpm_min": plant["rpm_min"],
             "rpm_max": plant["rpm_max"], "com_offset_m": float(np.linalg.norm(plant["com_offset"])),
             "rotor_mismatch_max": float(np.abs(plant["rotor_mismatch"] - 1.0).max()),
             "wind_N": float(np.linalg.norm(conditions["wind"])), "pushed": bool(conditions["pushed"])}
    return {k: (float(v) if not isinstance(v, bool) else v) for k, v in named.items()}


BREAKDOWN_BINS = {"mass": (0.9, 1.1), "ct": (0.95, 1.05), "motor_time_constant": (0.8, 1.1),
                  "wind_N": (0.1, 0.2), "com_offset_m": (0.0007, 0.0012)}
"""Per perturbation, the two edges that split the flights into low / middle / high."""


def breakdown(per_episode: list[dict]) -> dict:
    """Held-goal and crash rates and the median final error of the flights, binned by each
    perturbation (low / middle / high of :data:`BREAKDOWN_BINS`, and pushed or not)."""
    flights = [m for m in per_episode if "perturbation" in m]
    if not flights:
        return {}

    def summary(group: list[dict]) -> dict:
        return {"flights": len(group), "success_rate": float(np.mean([m["success"] for m in group])),
                "crash_rate": float(np.mean([m["crashed"] for m in group])),
                "final_error_median": float(np.median([m["final_error"] for m in group]))}

    out = {}
    for name, (low, high) in BREAKDOWN_BINS.items():
        values = np.array([m["perturbation"][name] for m in flights])
        bins = {f"< {low:g}": values < low, f"{low:g} - {high:g}": (values >= low) & (values <= high),
                f"> {high:g}": values > high}
        out[name] = {label: summary([m for m, keep in zip(flights, mask) if keep]) for label, mask in bins.items()
                     if mask.any()}
    pushed = np.array([m["perturbation"]["pushed"] for m in flights])
    out["pushed"] = {label: summary([m for m, keep in zip(flights, mask) if keep])
                     for label, mask in (("no", ~pushed), ("yes", pushed)) if mask.any()}
    return out


def evaluate(policy: Policy, task: str | Task, episodes: int = 5, *, out: str | Path | None = None,
             record: bool = True, **fly_kwargs) -> dict:
    """Fly, compute Table II metrics per episode and aggregated, write DIR/metrics.json."""
    flights = fly(policy, task, episodes, **fly_kwargs)
    per_episode = [flight_metrics(f) for f in flights]
    result = {"aggregate": aggregate(per_episode), "episodes": per_episode}
    if get_task(task).sim2real.active:
        result["breakdown"] = breakdown(per_episode)
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "metrics.json").write_text(json.dumps(result, indent=2, default=json_default))
        if record:
            result["recordings"] = record_flights(flights, out, get_task(task).name)
    result["flights"] = flights
    return result


def record_flights(flights: list[dict], out: Path, task_name: str, prefix: str = "flight") -> list[str]:
    """One .rrd per flight (a recording failure warns and is skipped); the paths written."""
    paths = []
    for i, flight in enumerate(flights):
        p = safe_record_flight(out / f"{prefix}_{i:02d}.rrd", flight, task_name=task_name,
                               title=f"{task_name} episode {i}")
        if p is not None:
            paths.append(str(p))
    return paths


def json_default(value):
    """``json.dumps(default=...)`` for numpy scalars and arrays."""
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serializable: {type(value).__name__}")


# ---- stage criteria ---------------------------------------------------------------------------

TABLE2_TARGETS = {k: PAPER_SAC_STAGE2[k] for k in ("final_error", "t_reach_0_10", "rmse_3d")}
"""The paper's best SAC on Stage 2 (Table II): to beat it, a flight from (0, 0, 0) to
(1, 0, 1) must end closer, reach the 0.10 m ball sooner and have a lower 3D RMSE."""


def nominal_pitch_flight(policy: Policy, task: str | Task = "pitch", seconds: float = 20.0) -> dict:
    """Table II's flight: from rest at (0, 0, 0) to the pitch goal (1, 0, 1) m, ``seconds`` long;
    returns its :func:`flight_metrics`."""
    return flight_metrics(fly(policy, task, 1, start=(0.0, 0.0, 0.0), horizon=seconds)[0])


def beats_table2(metrics: Mapping) -> dict[str, bool]:
    """Which of :data:`TABLE2_TARGETS` a nominal pitch flight beats (strictly), and ``all``."""
    reach = metrics.get("t_reach_0_10")
    verdict = {"final_error": metrics["final_error"] < TABLE2_TARGETS["final_error"],
               "t_reach_0_10": reach is not None and reach < TABLE2_TARGETS["t_reach_0_10"],
               "rmse_3d": metrics["rmse_3d"] < TABLE2_TARGETS["rmse_3d"],
               "crashed": bool(metrics.get("crashed"))}
    verdict["all"] = (verdict["final_error"] and verdict["t_reach_0_10"] and verdict["rmse_3d"]
                      and not verdict["crashed"])
    return verdict


def goal_reaching(policy: Policy, task: str | Task = "goal3d", episodes: int = 100, *,
                  seed: int = 1, horizon: float | None = None) -> dict:
    """Stage 3's criterion: of ``episodes`` random (start, goal) pairs of the task (the env's
    first episodes for ``seed``, not the training seed), the fraction that reach the goal and
    hold it, i.e. are within ``task.goal_radius`` (0.10 m) for the whole last dwell time (1 s)
    of a ``horizon``-second flight (default the task's 10 s), and the fraction that crash."""
    flights = fly(policy, task, episodes, seed=seed, horizon=horizon)
    final = np.array([np.linalg.norm(f["position"][-1] - f["goal"]) for f in flights])
    return {"episodes": episodes, "seed": seed,
            "success_rate": float(np.mean([f["success"] for f in flights])),
            "crash_rate": float(np.mean([f["crashed"] for f in flights])),
            "final_error_median": float(np.median(final)), "final_error_max": float(final.max()),
            "flights": flights}


# ---- policies ---------------------------------------------------------------------------------

BASELINE_NAMES = ("pid", "baseline", "cascaded")
INTEGRAL_GAINS = {"integral": 1.0, "integral_speed": 0.1, "rate_integral": 2.0}
POLICY_NAMES = BASELINE_NAMES + ("pid_integral", "zero")
"""The built-in policies of :func:`make_policy` (``quad-mj eval policy=NAME``)."""
"""``policy=pid_integral``: the baseline with integral action in the position and rate loops."""
SUITES = ("nominal", "robust")


def suite_task(task: Task, suite: str = "nominal") -> Task:
    """The task of an evaluation suite: ``nominal`` (the paper's exact plant, noise-free: any
    sim-to-real conditions a run trained under are off) or ``robust`` (the held-out robustness
    suite: goal3d flights under :data:`quad_mj.tasks.sim2real.ROBUST_SUITE`, whatever the task's own
    sim-to-real conditions). Both keep the policy's observation and action scaling, and fly the
    named task's own starts (a run may have trained on wider ones: ``env.initial_state``)."""
    if suite not in SUITES:
        raise ValueError(f"unknown suite {suite!r}; known: {', '.join(SUITES)}")
    if task.name in TASKS:
        task = task.with_options(initial_state=TASKS[task.name].initial_state)
    if suite == "nominal":
        return task if not task.sim2real.active else task.with_options(sim2real=NOMINAL)
    return task.with_options(sim2real=ROBUST_SUITE)


def make_policy(name: str, task: Task, airframe: Airframe | None = None
                ) -> tuple[Policy, Callable[[], None] | None]:
    """A built-in policy by name -> (policy, reset function or None): ``pid`` (the baseline
    cascaded controller) or ``zero`` (hover command)."""
    if name in BASELINE_NAMES or name == "pid_integral":
        controller = CascadedController(task, airframe=airframe, **(INTEGRAL_GAINS if name == "pid_integral" else {}))
        return controller, controller.reset
    if name == "zero":
        return (lambda obs: np.zeros((obs.shape[0], task.action_dim))), None
    raise ValueError(f"unknown policy {name!r}: use policy= one of {', '.join(POLICY_NAMES)}, or checkpoint=RUN_DIR")


def parse_start(value: str | None):
    """``start=x,y,z`` (or ``random``/empty: the task's sampler)."""
    if value in (None, "", "random"):
        return None
    parts = value.strip("()[]").split(",")
    if len(parts) != 3:
        raise ValueError(f"start must be 'random' or x,y,z, got {value!r}")
    return tuple(float(p) for p in parts)
