"""A decision of k control periods in one MuJoCo call equals the per-period loop, to the bit.

The reference below is the loop the env ran before decisions became one call: Action2RPM, one
physics period, the task's reward/dwell/bounds on that period, and a merge that keeps the
observation, flags and info of a drone whose episode ended and sums the rewards of the others.
The vectorized path (:func:`quad_mj.envs.core.period_outcomes` and
:func:`~quad_mj.envs.core.decision_outcome` over the (N, k) states of one ``advance(k)``) must
give the same observation, reward, flags and info, including for episodes that end inside a
decision (crash, success, time limit).
"""

from __future__ import annotations

import numpy as np
import pytest

from quad_mj.envs.core import QuadTaskCore, dwell_counts
from quad_mj.mixer import expand_action
from quad_mj.physics import body_velocity, euler_zyx
from quad_mj.reward import position_distance
from quad_mj.tasks import Bounds, EndReason, episode_end, get_task, observation, task_reward


def one_period(core: QuadTaskCore, full: np.ndarray):
    core.sim.apply_rotor_command(core.mixer.rpm_from_full_action(full))
    diverged = core.sim.advance(1).diverged[:, 0]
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
        for a, b in zip(got[:4], want[:4]):
            np.testing.assert_array_equal(a, b)
        assert got[4].keys() == want[4].keys()
        for key in got[4]:
            np.testing.assert_array_equal(got[4][key], want[4][key], err_msg=key)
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
    core.reset()
    action = np.tile([0.0, 1.0, 0.0, 0.0], (4, 1))          # full roll torque: tumbles in < 0.5 s
    for _ in range(20):
        obs, reward, terminated, truncated, info = core.step(action)
        if terminated.any():
            break
    out = core.outcomes
    i = int(np.flatnonzero(terminated)[0])
    j = int(out.terminated[i].argmax())
    assert j < 9 or out.terminated[i, :j].sum() == 0
    np.testing.assert_array_equal(reward[i], np.add.accumulate(out.reward[i, :j + 1])[-1])
    assert info["end_reason"][i] == out.reason[i, j] == EndReason.OUT_OF_BOUNDS
    np.testing.assert_allclose(np.abs(obs[i, 3]), np.abs(out.euler[i, j, 0]), rtol=1e-6)


def test_dwell_counts_by_hand():
    inside = np.array([[True, True, False, True, True], [True, True, True, True, True],
                       [False, False, False, False, False]])
    np.testing.assert_array_equal(dwell_counts(inside, np.array([3, 7, 5])),
                                  [[4, 5, 0, 1, 2], [8, 9, 10, 11, 12], [0, 0, 0, 0, 0]])
