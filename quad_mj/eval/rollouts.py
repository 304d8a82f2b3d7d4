"""Fly a policy on a task from chosen starts and record the trajectory: the one rollout loop.

:func:`rollout` is the loop of every flight that is evaluated or recorded: evaluation
(:func:`fly_batch`, :func:`quad_mj.eval.evaluation.fly`), :func:`fly_to_goal` and the Rerun
recordings (:func:`quad_mj.eval.recording.collect_flight`). It steps the environment's core
(:class:`quad_mj.envs.core.QuadTaskCore`): at every decision the observation is built by
:func:`quad_mj.tasks.observation` from the position error, Euler angles, body velocity, body
rates and the previous full (clipped) 4-channel action (plus the rotor speeds when the task
observes them); the policy's action of the unlocked channels is clipped into the full action,
Action2RPM'd by ``task.mixer(airframe)`` and held for Ts (``task.action_repeat`` periods when
the task repeats actions) on the batched simulator, and the flight is recorded every Ts.
A crash (:func:`quad_mj.tasks.task.crashed` of the end reason: out of bounds or non-finite)
always ends a flight; :func:`fly_batch` switches the success ending and the task's own
horizon off, so an evaluation flight lasts ``seconds`` unless it crashes.

A policy is any callable ``(N, obs_dim) float32 -> (N, k)``; it sees the whole batch at once.
"""

from __future__ import annotations

import math
from typing import Callable, Mapping, Sequence

import numpy as np

from quad_mj.sim.airframe import Airframe, get_airframe
from quad_mj.envs.core import QuadTaskCore, row_generators
from quad_mj.envs.periods import PERIOD_TERMS
from quad_mj.sim.mixer import check_action
from quad_mj.sim.physics import CONTROL_PERIOD, QuadState, read_state
from quad_mj.tasks.task import EndReason, Task, crashed, get_task

START_KEYS = ("position", "euler", "velocity", "body_rates", "rotor_rpm")
_RUNNING = int(EndReason.RUNNING)


def _start_dict(start) -> dict:
    if isinstance(start, Mapping):
        unknown = set(start) - set(START_KEYS)
        if unknown:
            raise ValueError(f"start has unknown keys {sorted(unknown)}; allowed: {START_KEYS}")
        return {k: np.asarray(v, dtype=float) for k, v in start.items() if v is not None}
    return {"position": np.asarray(start, dtype=float)}


def fly_batch(policy: Callable, task: str | Task, starts: Sequence, goals, seconds: float,
              airframe: Airframe | None = None, motor_model: str = "rpm", seed: int = 0,
              nthread: int | None = None, controller_airframe: Airframe | None = None) -> dict:
    """Fly N drones at once through the env core; returns arrays with a leading time axis.

    ``starts``: N entries, each a position (3,) or a dict with any of ``position``, ``euler``,
    ``velocity`` (inertial), ``body_rates``, ``rotor_rpm`` (defaults: level, at rest, rotors at
    hover speed). ``goals``: (N, 3) or (3,).

    The drones are a :class:`~quad_mj.envs.core.QuadTaskCore` of the task with the success
    ending switched off and the horizon set to ``seconds``, flown by :func:`rollout`, so the
    physics, observation, reward and out-of-bounds ends are the env's own; each policy decision
    is one core step of ``task.action_repeat`` periods, recorded period by period. ``seed``
    seeds the core: under sim-to-real conditions, the plant, wind and sensor draws of each drone
    (the same draws for the same seed, so a suite flies a fixed set). ``nthread``: MuJoCo's threads for the batch (the
    core's default when None); the drones are independent, so the flights do not depend on it.
    ``controller_airframe``: the mixer's airframe, when the policy flies a plant (``airframe``)
    it was not made for (:class:`~quad_mj.envs.core.QuadTaskCore`).

    Returns a dict: ``time`` (K+1,), ``position``, ``euler``, ``velocity``, ``body_velocity``,
    ``body_rates`` (K+1, N, 3), ``quaternion`` (K+1, N, 4), ``rotor_rpm``, ``rpm_command``
    (K+1, N, 4), ``action`` (K, N, k), ``full_action`` (K, N, 4), ``reward`` (K, N),
    ``reward_terms`` name -> (K, N), ``goal`` (N, 3), ``length`` (N,) the number of valid samples
    of each drone (after a crash its rows hold the last valid sample repeated), ``crashed`` (N,)
    bool and ``end_reason`` (N,) (:class:`~quad_mj.tasks.EndReason`: TIME_LIMIT when it flew the
    whole time).
    """
    task = get_task(task)
    starts = [_start_dict(s) for s in starts]
    n = len(starts)
    if n == 0:
        raise ValueError("fly_batch needs at least one start")
    steps = control_periods(seconds)
    core = QuadTaskCore(task.with_options(dwell_time=math.inf, horizon=steps * CONTROL_PERIOD), n,
                        airframe=airframe, motor_model=motor_model, seed=seed, nthread=nthread,
                        controller_airframe=controller_airframe)
    core.reset()
    for i, s in enumerate(starts):
        core.sim.reset([i], **s)
    core.goal[:] = np.broadcast_to(np.asarray(goals, dtype=float), (n, 3))
    return rollout(policy, core, steps)


def control_periods(seconds: float) -> int:
    """The number of control periods (Ts) of a ``seconds``-long flight."""
    steps = int(round(seconds / CONTROL_PERIOD))
    if steps < 1:
        raise ValueError(f"seconds must be at least one control period ({CONTROL_PERIOD} s)")
    return steps


def rollout(policy: Callable, core: QuadTaskCore, steps: int, *, obs: np.ndarray | None = None,
            stop_at_end: bool = False) -> dict:
    """The rollout loop: fly ``core``'s N drones from their current state for ``steps`` control
    periods, deciding with ``policy`` every ``task.action_repeat`` periods; the record as arrays.

    ``core`` is set up by the caller (reset, starts and goals in place); ``obs`` is the
    observation the policy sees first (default: ``core.observe()``). A drone stops at its first
    crash (:func:`~quad_mj.tasks.task.crashed`); with ``stop_at_end`` also at any other end the
    env gives it (success after the dwell, time limit), else it flies on through those. A
    stopped drone gets zero actions and its record holds its last sample repeated.

    Returns the dict :func:`fly_batch` describes; ``end_reason`` is each drone's first end (a
    crash overrides an earlier success or time limit; TIME_LIMIT when the env never ended it)
    and ``crashed`` is :func:`~quad_mj.tasks.task.crashed` of it.
    """
    task = core.task
    n = core.num_envs
    repeat = task.action_repeat      # the policy decides every `repeat` periods; the record is per Ts
    core.record_periods = True
    if obs is None:
        obs = core.observe()

    k_dim = task.action_dim
    rec = {key: np.empty((steps + 1, n, w)) for key, w in
           (("position", 3), ("euler", 3), ("velocity", 3), ("body_velocity", 3), ("body_rates", 3),
            ("quaternion", 4), ("rotor_rpm", 4), ("rpm_command", 4))}
    actions, fulls = np.zeros((steps, n, k_dim)), np.zeros((steps, n, 4))
    rewards = np.zeros((steps, n))
    terms = {name: np.zeros((steps, n)) for name in PERIOD_TERMS}

    def record(rows: slice, state: QuadState, rpm_command: np.ndarray) -> None:
        """``state``'s arrays are (N, m, ...): m periods of every drone, into rows of (time, N, ...)."""
        for key in ("position", "euler", "velocity", "body_velocity", "body_rates", "quaternion", "rotor_rpm"):
            rec[key][rows] = np.swapaxes(getattr(state, key), 0, 1)
        rec["rpm_command"][rows] = rpm_command[None]

    record(slice(0, 1), read_state(core.sim.qpos[:, None], core.sim.qvel[:, None], core.sim.rotor_rpm[:, None]),
           core.rpm_command)
    alive = np.ones(n, bool)
    length = np.full(n, steps + 1)
    reason = np.full(n, _RUNNING)
    for t0 in range(0, steps, repeat):
        m = min(repeat, steps - t0)
        action = check_action(policy(obs), k_dim, "policy output")
        action = np.broadcast_to(action, (n, k_dim)) if action.ndim == 1 else action
        if action.shape != (n, k_dim):
            raise ValueError(f"policy returned shape {action.shape}, expected {(n, k_dim)}")
        action = np.where(alive[:, None], action, 0.0)
        obs, _, _, _, _ = core.step(action, periods=m)
        periods, outcome = core.periods, core.outcome
        rows = slice(t0 + 1, t0 + 1 + m)
        record(rows, read_state(periods.qpos, periods.qvel, periods.rotor_rpm), core.rpm_command)
        actions[t0:t0 + m] = action
        fulls[t0:t0 + m] = core.previous_action
        rewards[t0:t0 + m] = np.where(alive[:, None], outcome.period_reward, 0.0).T
        for t, name in enumerate(PERIOD_TERMS):
            terms[name][t0:t0 + m] = np.where(alive[:, None], outcome.period_terms[..., t], 0.0).T
        why = outcome.period_reason                                   # (N, m)
        ends = (why != _RUNNING) & alive[:, None]                  # the env ended the episode there
        if not ends.any():
            continue
        stops = ends if stop_at_end else ends & crashed(why)
        ended = stops.any(1)
        first = np.where(ended, stops.argmax(1), m - 1)            # each drone's last period flown
        period = np.arange(m)[None, :]
        news = ends & (period <= first[:, None]) & (reason == _RUNNING)[:, None]
        new = news.any(1)
        reason[new] = why[new, news[new].argmax(1)]               # a drone's first end ...
        if ended.any():
            reason[ended] = why[ended, first[ended]]               # ... unless it stopped later
            length[ended] = t0 + first[ended] + 2      # samples up to the end state are valid
            after = period > first[:, None]
            for array in (rewards, *terms.values()):
                array[t0:t0 + m] = np.where(ended[None, :] & after.T, 0.0, array[t0:t0 + m])
            alive &= ~ended
            if not alive.any():
                break
    reason[reason == _RUNNING] = int(EndReason.TIME_LIMIT)
    for i in np.flatnonzero(length < steps + 1):       # after the end: the end state repeated
        for array in rec.values():
            array[length[i]:, i] = array[length[i] - 1, i]
        for array in (actions, fulls):
            array[length[i] - 1:, i] = 0.0
    return {**rec, "action": actions, "full_action": fulls, "reward": rewards, "reward_terms": terms,
            "time": np.arange(steps + 1) * CONTROL_PERIOD, "goal": core.goal.copy(), "length": length,
            "crashed": crashed(reason), "end_reason": reason,
            "conditions": {"plant": core.conditions.plant_state.copy(),
                           "wind": core.conditions.wind_constant.copy(),
                           "pushed": core.conditions.push_at >= 0}}


def fly_to_goal(controller: Callable, task: str | Task, start, goal, seconds: float,
                airframe: Airframe | None = None) -> dict:
    """Fly one drone from ``start`` to ``goal`` for ``seconds``; the trajectory as arrays.

    ``start`` is a position (3,) or a dict as in :func:`fly_batch`. Returns ``time`` (K,),
    ``position``, ``euler``, ``velocity``, ``body_velocity``, ``body_rates`` (K, 3),
    ``rotor_rpm`` (K, 4), ``action`` (K-1, k), ``full_action`` (K-1, 4), ``goal`` (3,),
    ``distance`` (K,), ``crashed`` (bool) and ``end_reason`` (int), cut at the last valid sample
    when the flight crashed (so K = seconds / Ts + 1 otherwise).
    """
    rec = fly_batch(controller, task, [start], np.asarray(goal, float)[None], seconds, airframe)
    return _episode(rec, 0)


def _episode(rec: dict, i: int) -> dict:
    n = int(rec["length"][i])
    out = {"time": rec["time"][:n]}
    for key in ("position", "euler", "velocity", "body_velocity", "body_rates", "quaternion",
                "rotor_rpm", "rpm_command"):
        out[key] = rec[key][:n, i]
    for key in ("action", "full_action", "reward"):
        out[key] = rec[key][:n - 1, i]
    out["reward_terms"] = {k: v[:n - 1, i] for k, v in rec["reward_terms"].items()}
    out["goal"] = rec["goal"][i]
    out["distance"] = np.linalg.norm(out["position"] - out["goal"], axis=-1)
    out["crashed"] = bool(rec["crashed"][i])
    out["end_reason"] = int(rec["end_reason"][i])
    out["conditions"] = {k: v[i] for k, v in rec["conditions"].items()}
    return out


def episodes(rec: dict) -> list[dict]:
    """Split a :func:`fly_batch` record into per-drone :func:`fly_to_goal`-style dicts."""
    return [_episode(rec, i) for i in range(len(rec["length"]))]


def sample_starts(task: str | Task, num: int, seed: int = 0, airframe: Airframe | None = None
                  ) -> tuple[list[dict], np.ndarray]:
    """``num`` (start, goal) pairs from the task's samplers, drawn as the env draws them.

    Row k uses the generator the batched env gives row k for ``seed``
    (:func:`quad_mj.envs.core.row_generators`), so these are the env's first episodes.
    ``airframe`` (default Table I): whose hover speed a sampler's ``rotor_speed`` is in units of.
    """
    task = get_task(task)
    hover_rpm = get_airframe(airframe).hover_rpm
    starts, goals = [], []
    for rng in row_generators(seed, range(num)):
        s = task.initial_state.sample(rng, hover_rpm)
        starts.append(s)
        goals.append(task.goal.sample(rng, s["position"]))
    return starts, np.stack(goals)


def dwelt_in_goal(distance: np.ndarray, radius: float, steps: int) -> bool:
    """The env's success: ``steps`` consecutive samples with ``distance <= radius``."""
    if steps < 0:
        return False
    inside = np.concatenate([[0], (np.asarray(distance) <= radius).astype(np.int8), [0]])
    edges = np.diff(inside)
    runs = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
    return bool(runs.size and runs.max() >= max(steps, 1))
