"""A decision of k control periods in one MuJoCo call equals the per-period loop.

The reference below is the loop the env ran before decisions became one call, in numpy:
Action2RPM, one physics period, the task's reward/dwell/bounds on that period, and a merge that
keeps the observation, flags and info of a drone whose episode ended and sums the rewards of the
others. The env's path (one ``advance(k)``, then one call of the periods kernel over the (N, k)
states) must give the same flags and end reasons exactly, and the same observation, reward and
info to 1e-12, including for episodes that end inside a decision (crash, success, time limit).
The kernel is also held to the numpy reference on random states, diverged drones included.
"""

from __future__ import annotations

import numpy as np
import pytest

from quad_mj.envs.core import QuadTaskCore, end_observation, decision_result
from quad_mj.envs.periods import PERIOD_TERMS, PeriodKernel
from quad_mj.sim.mixer import expand_action
from quad_mj.sim.model import CONTROL_PERIOD
from quad_mj.sim.physics import Periods, body_velocity, euler_zyx
from quad_mj.tasks.task import Bounds, EndReason, get_task, observation
from task_oracle import (decision_outcome, diverged_periods, dwell_counts, episode_end, period_outcomes,
                         position_distance, task_reward)


def one_period(core: QuadTaskCore, full: np.ndarray):
    core.sim.apply_rotor_command(core.mixer.rpm_from_full_action(full))
    p = core.sim.advance(1)
    diverged = diverged_periods(p.time, p.start_time, p.period, p.qpos, p.qvel, p.act)[:, 0]
    core.previous_action[:] = full
    core.step_count += 1
    qpos, qvel = core.sim.qpos, core.sim.qvel
    quat = qpos[:, 3:7]
    err, euler, vel_b, rates = qpos[:, 0:3] - core.goal, euler_zyx(quat), body_velocity(quat, qvel[:, 0:3]), qvel[:, 3:6]
    finite = ~diverged
    if not finite.all():
        err, euler, vel_b, rates = (np.where(finite[:, None], a, 0.0) for a in (err, euler, vel_b, rates))
    distance = position_distance(err)
    core.steps_in_goal = np.where(distance <= core.task.goal_radius, core.steps_in_goal + 1, 0)
    terminated, truncated, reason = episode_end(core.task, distance, euler, rates, finite,
                                                core.steps_in_goal, core.step_count)
    reward, terms = task_reward(core.task, err, euler, vel_b, rates, reason)
    rotor = core.sim.rotor_rpm if core.task.rotor_speed_observation else None
    obs = observation(err, euler, vel_b, rates, core.previous_action, rotor, core.airframe.hover_rpm,
                      core.task.position_error_clip)
    info = {"end_reason": reason, "distance": distance, "success": reason == EndReason.SUCCESS,
            **{f"reward/{k}": v for k, v in terms.items()}}
    return obs, reward, terminated, truncated, info


def keep_ended(previous, latest, ended):
    live = ~ended
    obs_prev, reward_prev, term_prev, trunc_prev, info_prev = previous
    obs, reward, terminated, truncated, info = latest
    info = {key: info_prev[key] + np.where(live, value, 0.0) if key.startswith("reward/")
            else np.where(live, value, info_prev[key]) for key, value in info.items()}
    return (np.where(live[:, None], obs, obs_prev), reward_prev + np.where(live, reward, 0.0),
            np.where(live, terminated, term_prev), np.where(live, truncated, trunc_prev), info)


def assert_same_decision(got, want):
    np.testing.assert_allclose(got[0], want[0], rtol=1e-6, atol=1e-7)    # float32 observations
    np.testing.assert_allclose(got[1], want[1], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(got[2], want[2])
    np.testing.assert_array_equal(got[3], want[3])
    assert got[4].keys() == want[4].keys()
    for key in got[4]:
        np.testing.assert_allclose(got[4][key], want[4][key], rtol=1e-12, atol=1e-12, err_msg=key)


def per_period_decision(core: QuadTaskCore, action: np.ndarray):
    full = np.clip(expand_action(action, core.task.channels), -1.0, 1.0)
    result = one_period(core, full)
    for _ in range(core.task.action_repeat - 1):
        ended = result[2] | result[3]
        if ended.all():
            break
        result = keep_ended(result, one_period(core, full), ended)
    return result


SCENARIOS = {
    # name: (task, changes, range of the random actions)
    "hover_crashes": ("hover", {"bounds": Bounds(max_position_error=0.3)}, (-1.0, 1.0)),
    "pitch": ("pitch", {}, (-1.0, 1.0)),
    "goal3d_tumbles": ("goal3d", {"rotor_speed_observation": True, "bounds": Bounds(max_tilt=0.3)}, (0.0, 1.0)),
    "goal3d_clip": ("goal3d", {"position_error_clip": 0.5, "crash_penalty": -100.0}, (-0.3, 0.3)),
    # success inside a decision: a 1.5 m goal ball, 20 ms dwell (4 periods)
    "success": ("pitch", {"goal_radius": 1.5, "dwell_time": 0.02}, (-0.2, 0.2)),
    # the time limit falls on period 7 of a decision (27 periods)
    "time_limit": ("hover", {"horizon": 0.137}, (-0.1, 0.1)),
}


@pytest.mark.parametrize("name", list(SCENARIOS))
@pytest.mark.parametrize("repeat", [1, 10])
def test_decision_in_one_call_equals_the_per_period_loop(name, repeat):
    task_name, changes, (low, high) = SCENARIOS[name]
    task = get_task(task_name).with_options(action_repeat=repeat, **changes)
    n = 16
    fast, loop = QuadTaskCore(task, n, seed=4), QuadTaskCore(task, n, seed=4)
    np.testing.assert_array_equal(fast.reset(), loop.reset())
    rng = np.random.default_rng(9)
    reasons = set()
    for _ in range(400 // repeat):
        action = rng.uniform(low, high, (n, task.action_dim))
        got, want = fast.step(action), per_period_decision(loop, action)
        assert_same_decision(got, want)
        done = got[2] | got[3]
        reasons |= set(got[4]["end_reason"][done].tolist())
        np.testing.assert_array_equal(fast.reset(done), loop.reset(done))
    expected = {"hover_crashes": EndReason.OUT_OF_BOUNDS, "goal3d_tumbles": EndReason.OUT_OF_BOUNDS,
                "success": EndReason.SUCCESS, "time_limit": EndReason.TIME_LIMIT}.get(name)
    if expected is not None:
        assert int(expected) in reasons, reasons        # the scenario did end episodes that way


def test_episode_ends_inside_a_decision_at_its_own_period():
    """A drone that crashes at period j < k reports the crash of period j and the reward summed
    over periods 0..j only."""
    task = get_task("goal3d").with_options(action_repeat=10)
    core = QuadTaskCore(task, 4, seed=0)
    core.record_periods = True
    core.reset()
    action = np.tile([0.0, 1.0, 0.0, 0.0], (4, 1))          # full roll torque: tumbles in < 0.5 s
    for _ in range(20):
        obs, reward, terminated, truncated, info = core.step(action)
        if terminated.any():
            break
    outcome = core.outcome
    i = int(np.flatnonzero(terminated)[0])
    j = int(outcome.period_terminated[i].argmax())
    assert outcome.last_period[i] == j and j < 9               # it did end inside the decision
    np.testing.assert_array_equal(reward[i], np.add.accumulate(outcome.period_reward[i, :j + 1])[-1])
    assert info["end_reason"][i] == outcome.period_reason[i, j] == EndReason.OUT_OF_BOUNDS
    np.testing.assert_allclose(obs[i, 3], euler_zyx(core.periods.qpos[i, j, 3:7])[0], rtol=1e-6)


def test_dwell_counts_by_hand():
    inside = np.array([[True, True, False, True, True], [True, True, True, True, True],
                       [False, False, False, False, False]])
    np.testing.assert_array_equal(dwell_counts(inside, np.array([3, 7, 5])),
                                  [[4, 5, 0, 1, 2], [8, 9, 10, 11, 12], [0, 0, 0, 0, 0]])


@pytest.mark.parametrize("seed", range(4))
def test_kernel_equals_the_numpy_reference_on_random_states(seed):
    """Random (N, k) states around the goal, some drones diverged part-way, random counters:
    the kernel's every output equals the numpy reference's (flags exactly, values to 1e-12)."""
    rng = np.random.default_rng(seed)
    n, k = 64, 10
    task = get_task("goal3d").with_options(goal_radius=0.6, dwell_time=0.04, horizon=0.3, crash_penalty=-50.0,
                                           rotor_speed_observation=True)
    quat = rng.normal(size=(n, k, 4)) * [1, 0.3, 0.3, 0.5]
    quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
    qpos = np.concatenate([rng.normal(size=(n, k, 3)) * 2.0, quat], -1)
    qvel = rng.normal(size=(n, k, 6)) * [1, 1, 1, 6, 6, 6]
    start = rng.uniform(0, 5, n)
    time = start[:, None] + np.arange(1, k + 1) * CONTROL_PERIOD
    bad = np.logical_or.accumulate(rng.random((n, k)) < 0.04, axis=1)
    nan, stalled = bad & (np.arange(n) % 2 == 0)[:, None], bad & (np.arange(n) % 2 == 1)[:, None]
    qpos[nan] = np.nan                                  # non-finite state, or MuJoCo reset the drone:
    time[stalled] = CONTROL_PERIOD                      # its time stops following start + (j + 1) h
    rotor = rng.uniform(1500, 9000, (n, k, 4))
    periods = Periods(qpos, qvel, rotor, rotor, time, start, CONTROL_PERIOD)
    goal = rng.normal(size=(n, 3))
    steps_in_goal, step_count = rng.integers(0, 10, n), rng.integers(0, 60, n)
    previous_action = rng.uniform(-1, 1, (n, 4))
    outcome = PeriodKernel(task, n)(periods, goal, steps_in_goal, step_count, per_period=True)
    out = period_outcomes(task, periods, goal, steps_in_goal, step_count)
    want = decision_outcome(task, out, rotor, previous_action, 4108.0)
    got = decision_result(end_observation(task, outcome, rotor, previous_action, 4108.0), outcome)
    assert_same_decision(got, want)
    np.testing.assert_array_equal(outcome.period_reason, out.reason)
    np.testing.assert_array_equal(outcome.period_terminated, out.terminated)
    np.testing.assert_array_equal(outcome.steps_in_goal, out.steps_in_goal[:, -1])
    np.testing.assert_allclose(outcome.period_reward, out.reward, rtol=1e-12, atol=1e-12)
    for t, name in enumerate(PERIOD_TERMS):
        np.testing.assert_allclose(outcome.period_terms[..., t], out.terms[name], rtol=1e-12, atol=1e-12)
    assert (out.reason == EndReason.NON_FINITE)[stalled].all() and (out.reason == EndReason.NON_FINITE)[nan].all()
    reasons = set(out.reason.ravel().tolist())
    assert {EndReason.NON_FINITE, EndReason.OUT_OF_BOUNDS, EndReason.RUNNING} <= reasons   # all paths taken
    assert EndReason.SUCCESS in reasons or EndReason.TIME_LIMIT in reasons
