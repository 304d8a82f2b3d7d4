"""The numpy reference of the task's per-period bookkeeping: the oracle of the periods kernel.

quad_mj books every decision in C (quad_mj/envs/periods.c, through
:class:`quad_mj.envs.periods.PeriodKernel`). This module computes the same with numpy, written
term by term after the paper: the shaped reward (31)-(32), the episode end (bounds, non-finite,
success, time limit) and the decision's outcome over the (N, k) states of one
``BatchSimulator.advance(k)``. tests/test_periods.py holds the kernel to it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from quad_mj.sim.physics import Periods, body_velocity, euler_zyx
from quad_mj.tasks.reward import PAPER_WEIGHTS, RewardWeights
from quad_mj.tasks.task import EndReason, Task, observation


# ---- reward (31)-(32) ---------------------------------------------------------------------------

def position_distance(position_error: np.ndarray) -> np.ndarray:
    """d_t = ||p_t - p*||_2, term by term."""
    e = position_error
    return np.sqrt(e[..., 0] * e[..., 0] + e[..., 1] * e[..., 1] + e[..., 2] * e[..., 2])


def distance_term(distance: np.ndarray, weights: RewardWeights = PAPER_WEIGHTS) -> np.ndarray:
    """r_d of (31): w_d e^(-beta d) for d <= d_th, -2 d beyond."""
    return np.where(distance <= weights.d_th, weights.w_d * np.exp(-weights.beta * distance),
                    -weights.far_slope * distance)


def shaped_reward(position_error: np.ndarray, euler: np.ndarray, body_velocity: np.ndarray,
                  body_rates: np.ndarray, weights: RewardWeights = PAPER_WEIGHTS
                  ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Reward (32) and its terms, batched over leading axes.

    r = r_d(d) - sum_k kappa_k |eta_k| - lambda_v |v_b|^2 - lambda_w (P^2 + Q^2 + rho^2 R^2) + b_live

    Returns ``(total, terms)``, with ``terms`` = distance, attitude, velocity, rate, living (each
    with its sign, so that they add up to the total).
    """
    # Written out term by term (no BLAS reductions), so that one drone and a row of a batch
    # give the same bits.
    distance = position_distance(position_error)
    p, q, r = body_rates[..., 0], body_rates[..., 1], body_rates[..., 2]
    k = weights.kappa
    u, v, w = body_velocity[..., 0], body_velocity[..., 1], body_velocity[..., 2]
    terms = {
        "distance": distance_term(distance, weights),
        "attitude": -(k[0] * np.abs(euler[..., 0]) + k[1] * np.abs(euler[..., 1])
                      + k[2] * np.abs(euler[..., 2])),
        "velocity": -weights.lambda_v * (u * u + v * v + w * w),
        "rate": -weights.lambda_w * (p * p + q * q + weights.rho**2 * r * r),
        "living": np.full(distance.shape, weights.b_live),
    }
    total = terms["distance"] + terms["attitude"] + terms["velocity"] + terms["rate"] + terms["living"]
    return total, terms


# ---- episode end and the task's reward ----------------------------------------------------------

def episode_end(task: Task, distance: np.ndarray, euler: np.ndarray, body_rates: np.ndarray,
                finite: np.ndarray, steps_in_goal: np.ndarray, step_count: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(terminated, truncated, reason) for each drone after a step; see :class:`EndReason`.

    Precedence: non-finite > out of bounds > success > time limit.
    """
    b = task.bounds
    with np.errstate(invalid="ignore"):
        out = ((distance > b.max_position_error)
               | (np.abs(euler[..., 0]) > b.max_tilt) | (np.abs(euler[..., 1]) > b.max_tilt)
               | np.any(np.abs(body_rates) > b.max_rate, axis=-1))
    non_finite = ~finite
    out &= finite
    success = (steps_in_goal >= task.dwell_steps) & (task.dwell_steps >= 0) & finite & ~out
    timeout = (step_count >= task.max_steps) & finite & ~out & ~success
    reason = np.zeros(distance.shape, dtype=np.int64)
    reason[timeout] = EndReason.TIME_LIMIT
    reason[success] = EndReason.SUCCESS
    reason[out] = EndReason.OUT_OF_BOUNDS
    reason[non_finite] = EndReason.NON_FINITE
    return non_finite | out, success | timeout, reason


def task_reward(task: Task, position_error, euler, body_velocity, body_rates, reason):
    """The task's reward for one step: (32) with the task's weights, plus ``crash_penalty`` on
    the step that ends out of bounds or diverged (0 by default: the paper's reward).

    A diverged drone's shaped terms are 0 (its state is meaningless). Returns (total, terms);
    the terms are those of :func:`quad_mj.tasks.reward.shaped_reward` and ``crash``.
    """
    total, terms = shaped_reward(position_error, euler, body_velocity, body_rates, task.reward_weights)
    ended_badly = (reason == EndReason.OUT_OF_BOUNDS) | (reason == EndReason.NON_FINITE)
    finite = reason != EndReason.NON_FINITE
    terms = {k: np.where(finite, v, 0.0) for k, v in terms.items()}
    terms["crash"] = np.where(ended_badly, task.crash_penalty, 0.0)
    total = np.where(finite, total, 0.0) + terms["crash"]
    return total, terms


# ---- one decision over (N, k) periods -----------------------------------------------------------

def diverged_periods(time: np.ndarray, time0: np.ndarray, period: float, qpos: np.ndarray,
                     qvel: np.ndarray, act: np.ndarray, warned: np.ndarray | None = None) -> np.ndarray:
    """(N, k) bool: from the first period whose state is not finite, or at which MuJoCo found a
    bad state (it then resets the data, so the recorded time stops following t0 + (j + 1) h),
    on. ``warned`` (N,): MuJoCo's bad-state warnings rose during the call (flags the last
    period when nothing else shows it)."""
    expected = time0[:, None] + np.arange(1, time.shape[1] + 1) * period
    bad = (np.abs(time - expected) > 0.5 * period) | ~(
        np.isfinite(qpos).all(-1) & np.isfinite(qvel).all(-1) & np.isfinite(act).all(-1))
    if warned is not None and warned.any():
        bad[warned & ~bad.any(1), -1] = True
    return np.logical_or.accumulate(bad, axis=1)



def dwell_counts(inside: np.ndarray, steps_in_goal: np.ndarray) -> np.ndarray:
    """(N, k) consecutive periods in the goal ball up to each period, continuing the count of
    the decision before (``steps_in_goal``, (N,)); 0 at a period outside the ball."""
    k = inside.shape[1]
    period = np.arange(k)
    last_outside = np.maximum.accumulate(np.where(inside, -1, period), axis=1)
    return np.where(last_outside >= 0, period - last_outside, steps_in_goal[:, None] + period + 1)


@dataclasses.dataclass
class PeriodOutcomes:
    """Everything the task says about each of the k periods of a decision, (N, k) arrays."""

    position_error: np.ndarray      # (N, k, 3)
    euler: np.ndarray               # (N, k, 3)
    body_velocity: np.ndarray       # (N, k, 3)
    body_rates: np.ndarray          # (N, k, 3)
    distance: np.ndarray
    steps_in_goal: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    reason: np.ndarray
    reward: np.ndarray
    terms: dict[str, np.ndarray]


def period_outcomes(task: Task, periods: Periods, goal: np.ndarray, steps_in_goal: np.ndarray,
                    step_count: np.ndarray) -> PeriodOutcomes:
    """Kinematics, goal dwell, episode end and reward of every period of one decision.

    ``steps_in_goal`` and ``step_count`` are the (N,) counters before the decision. A diverged
    drone's kinematics are zeroed (its state is meaningless; the others' arithmetic stays clean)."""
    qpos, qvel = periods.qpos, periods.qvel
    diverged = diverged_periods(periods.time, periods.start_time, periods.period, qpos, qvel, periods.act)
    quat = qpos[..., 3:7]
    err = qpos[..., 0:3] - goal[:, None, :]
    euler, vel_b, rates = euler_zyx(quat), body_velocity(quat, qvel[..., 0:3]), qvel[..., 3:6]
    finite = ~diverged
    if not finite.all():
        err, euler, vel_b, rates = (np.where(finite[..., None], a, 0.0) for a in (err, euler, vel_b, rates))
    distance = position_distance(err)
    dwell = dwell_counts(distance <= task.goal_radius, steps_in_goal)
    count = step_count[:, None] + np.arange(1, qpos.shape[1] + 1)
    terminated, truncated, reason = episode_end(task, distance, euler, rates, finite, dwell, count)
    reward, terms = task_reward(task, err, euler, vel_b, rates, reason)
    return PeriodOutcomes(err, euler, vel_b, rates, distance, dwell, terminated, truncated, reason,
                          reward, terms)


def decision_outcome(task: Task, out: PeriodOutcomes, rotor_rpm: np.ndarray, previous_action: np.ndarray,
                     hover_rpm: float):
    """(obs, reward, terminated, truncated, info) of a decision from its periods' outcomes.

    A drone whose episode ends at period j < k returns the observation, flags and info of
    period j, and the reward (and each ``reward/<term>``) summed over periods 0..j, added in
    period order (as a loop over the periods would); later periods are flown but discarded
    (the front end resets the drone)."""
    n, k = out.reward.shape
    ended = out.terminated | out.truncated
    last = np.where(ended.any(1), ended.argmax(1), k - 1)
    rows = np.arange(n)
    counted = np.arange(k) <= last[:, None]
    names = list(out.terms)
    stacked = np.stack([out.reward] + [out.terms[name] for name in names], axis=-1)
    sums = np.add.accumulate(np.where(counted[..., None], stacked, 0.0), axis=1)[:, -1]
    rotor = rotor_rpm[rows, last] if task.rotor_speed_observation else None
    obs = observation(out.position_error[rows, last], out.euler[rows, last], out.body_velocity[rows, last],
                      out.body_rates[rows, last], previous_action, rotor, hover_rpm,
                      task.position_error_clip)
    reason = out.reason[rows, last]
    info = {"end_reason": reason, "distance": out.distance[rows, last],
            "success": reason == EndReason.SUCCESS,
            **{f"reward/{name}": sums[:, i + 1] for i, name in enumerate(names)}}
    return obs, sums[:, 0], out.terminated[rows, last], out.truncated[rows, last], info


