"""Fly a policy on a task from chosen starts and record the trajectory.

The loop is the environment's (:class:`quad_mj.envs.core.QuadTaskCore`): at every control
period the observation is built by :func:`quad_mj.tasks.observation` from the position error,
Euler angles, body velocity, body rates and the previous full (clipped) 4-channel action
(plus the rotor speeds when the task observes them); the policy's action of the unlocked
channels is clipped into the full action, Action2RPM'd by ``task.mixer(airframe)`` and held for
Ts on the batched simulator. Out-of-bounds and non-finite states end a flight
(:func:`quad_mj.tasks.episode_end`); success (dwelling in the goal ball) and the task's own
horizon do not, so a flight always lasts ``seconds`` unless it crashes.

A policy is any callable ``(N, obs_dim) float32 -> (N, k)``; it sees the whole batch at once.
"""

from __future__ import annotations

from typing import Callable, Mapping, Sequence

import numpy as np

from quad_mj.airframe import Airframe
from quad_mj.mixer import check_action, expand_action
from quad_mj.physics import CONTROL_PERIOD, BatchSimulator, body_velocity, euler_zyx, rpm_from_thrust
from quad_mj.tasks import EndReason, Task, episode_end, get_task, observation

START_KEYS = ("position", "euler", "velocity", "body_rates", "rotor_rpm")


def _start_dict(start) -> dict:
    if isinstance(start, Mapping):
        unknown = set(start) - set(START_KEYS)
        if unknown:
            raise ValueError(f"start has unknown keys {sorted(unknown)}; allowed: {START_KEYS}")
        return {k: np.asarray(v, dtype=float) for k, v in start.items() if v is not None}
    return {"position": np.asarray(start, dtype=float)}


def fly_batch(policy: Callable, task: str | Task, starts: Sequence, goals, seconds: float,
              airframe: Airframe | None = None) -> dict:
    """Fly N drones at once; returns arrays with a leading time axis.

    ``starts``: N entries, each a position (3,) or a dict with any of ``position``, ``euler``,
    ``velocity`` (inertial), ``body_rates``, ``rotor_rpm`` (defaults: level, at rest, rotors at
    hover speed). ``goals``: (N, 3) or (3,).

    Returns a dict: ``time`` (K+1,), ``position``, ``euler``, ``velocity``, ``body_velocity``,
    ``body_rates`` (K+1, N, 3), ``rotor_rpm`` (K+1, N, 4), ``action`` (K, N, k), ``full_action``
    (K, N, 4), ``goal`` (N, 3), ``length`` (N,) the number of valid samples of each drone (after
    a crash its rows hold the last valid sample repeated), ``crashed`` (N,) bool and
    ``end_reason`` (N,) (:class:`~quad_mj.tasks.EndReason`: TIME_LIMIT when it flew the whole
    time).
    """
    task = get_task(task)
    starts = [_start_dict(s) for s in starts]
    n = len(starts)
    if n == 0:
        raise ValueError("fly_batch needs at least one start")
    goals = np.broadcast_to(np.asarray(goals, dtype=float), (n, 3)).copy()
    steps = int(round(seconds / CONTROL_PERIOD))
    if steps < 1:
        raise ValueError(f"seconds must be at least one control period ({CONTROL_PERIOD} s)")
    sim = BatchSimulator(airframe, n)
    airframe = sim.airframe
    mixer = task.mixer(airframe)
    for i, s in enumerate(starts):
        sim.reset([i], **s)

    def kinematics():
        quat = sim.qpos[:, 3:7]
        return (sim.qpos[:, 0:3].copy(), euler_zyx(quat), body_velocity(quat, sim.qvel[:, 0:3]),
                sim.qvel[:, 3:6].copy(), sim.qvel[:, 0:3].copy(),
                rpm_from_thrust(sim.act, airframe.ct))

    shape3 = (steps + 1, n, 3)
    rec = {k: np.zeros(shape3) for k in ("position", "euler", "velocity", "body_velocity",
                                         "body_rates")}
    rec["rotor_rpm"] = np.zeros((steps + 1, n, 4))
    rec["action"] = np.zeros((steps, n, task.action_dim))
    rec["full_action"] = np.zeros((steps, n, 4))
    alive = np.ones(n, bool)
    length = np.full(n, steps + 1)
    reason = np.full(n, int(EndReason.TIME_LIMIT))
    previous = np.zeros((n, 4))

    def record(k, kin):
        pos, eul, vel_b, rates, vel, rpm = kin
        for key, val in (("position", pos), ("euler", eul), ("body_velocity", vel_b),
                         ("body_rates", rates), ("velocity", vel), ("rotor_rpm", rpm)):
            rec[key][k] = np.where(alive[:, None], val, rec[key][k - 1] if k else val)

    kin = kinematics()
    record(0, kin)
    for k in range(steps):
        pos, eul, vel_b, rates, _, rpm = kin
        obs = observation(pos - goals, eul, vel_b, rates, previous,
                          rpm if task.rotor_speed_observation else None, airframe.hover_rpm)
        obs[~alive] = 0.0
        action = check_action(policy(obs), task.action_dim, "policy output")
        action = np.broadcast_to(action, (n, task.action_dim)) if action.ndim == 1 else action
        if action.shape != (n, task.action_dim):
            raise ValueError(f"policy returned shape {action.shape}, expected {(n, task.action_dim)}")
        action = np.where(alive[:, None], action, 0.0)
        full = np.clip(expand_action(action, task.channels), -1.0, 1.0)
        sim.apply_rotor_command(mixer.rpm_from_full_action(full))
        sim.advance()
        previous = full
        rec["action"][k] = action
        rec["full_action"][k] = full
        kin = kinematics()
        pos, eul, vel_b, rates, vel, rpm = kin
        finite = (np.isfinite(sim.qpos).all(1) & np.isfinite(sim.qvel).all(1)
                  & np.isfinite(sim.act).all(1))
        safe = [np.where(finite[:, None], a, 0.0) for a in (pos - goals, eul, rates)]
        terminated, _, why = episode_end(task, np.linalg.norm(safe[0], axis=-1), safe[1], safe[2],
                                         finite, np.zeros(n, np.int64), np.zeros(n, np.int64))
        ended = terminated & alive
        if ended.any():
            reason[ended] = why[ended]
            length[ended] = k + 1      # samples 0..k are valid
            alive &= ~ended
        record(k + 1, kin)
        if not alive.any():
            for j in range(k + 2, steps + 1):
                for key in ("position", "euler", "velocity", "body_velocity", "body_rates",
                            "rotor_rpm"):
                    rec[key][j] = rec[key][j - 1]
            break
    rec["time"] = np.arange(steps + 1) * CONTROL_PERIOD
    rec["goal"] = goals
    rec["length"] = length
    rec["crashed"] = reason != int(EndReason.TIME_LIMIT)
    rec["end_reason"] = reason
    return rec


def fly(controller: Callable, task: str | Task, start, goal, seconds: float,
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
    for key in ("position", "euler", "velocity", "body_velocity", "body_rates", "rotor_rpm"):
        out[key] = rec[key][:n, i]
    for key in ("action", "full_action"):
        out[key] = rec[key][:n - 1, i]
    out["goal"] = rec["goal"][i]
    out["distance"] = np.linalg.norm(out["position"] - out["goal"], axis=-1)
    out["crashed"] = bool(rec["crashed"][i])
    out["end_reason"] = int(rec["end_reason"][i])
    return out


def episodes(rec: dict) -> list[dict]:
    """Split a :func:`fly_batch` record into per-drone :func:`fly`-style dicts."""
    return [_episode(rec, i) for i in range(len(rec["length"]))]


def sample_starts(task: str | Task, num: int, seed: int = 0) -> tuple[list[dict], np.ndarray]:
    """``num`` (start, goal) pairs from the task's samplers, drawn as the env draws them.

    Row k uses the generator the batched env gives row k for ``seed``
    (:func:`quad_mj.envs.core.row_generators`), so these are the env's first episodes.
    """
    from quad_mj.envs.core import row_generators

    task = get_task(task)
    starts, goals = [], []
    for rng in row_generators(seed, range(num)):
        s = task.initial_state.sample(rng)
        starts.append(s)
        goals.append(task.goal.sample(rng, s["position"]))
    return starts, np.stack(goals)
