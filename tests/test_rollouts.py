"""One rollout loop for evaluation and recording, and one definition of a crash.

``collect_flight`` (the Rerun recordings) and ``evaluation.fly`` / ``fly_batch`` (evaluation)
both fly :func:`quad_mj.eval.rollouts.rollout`: for the same start, goal and policy they give
the same trajectory and the same ``crashed`` flag, whose one definition is
:func:`quad_mj.tasks.task.crashed`.
"""

from __future__ import annotations

import numpy as np
import pytest

from quad_mj.envs.core import QuadTaskCore
from quad_mj.eval import evaluation
from quad_mj.eval.control import CascadedController
from quad_mj.eval.recording import collect_flight
from quad_mj.eval.rollouts import episodes, fly_batch, sample_starts
from quad_mj.tasks.task import CRASH_REASONS, EndReason, crashed, get_task

STATE_KEYS = ("time", "position", "quaternion", "euler", "body_rates", "rotor_rpm")
STEP_KEYS = ("rpm_command", "action", "reward")     # NaN (recording) or reset values at t = 0


def full_thrust(task):
    """All thrust up, no torque: climbs out of the bounds."""
    def policy(obs):
        action = np.zeros((obs.shape[0], task.action_dim))
        action[:, 0] = 1.0
        return action
    return policy


def assert_same_flight(recorded: dict, evaluated: dict) -> None:
    for key in STATE_KEYS:
        np.testing.assert_array_equal(recorded[key], evaluated[key], err_msg=key)
    for key in STEP_KEYS:
        np.testing.assert_array_equal(recorded[key][1:], evaluated[key][1:], err_msg=key)
    assert set(recorded["reward_terms"]) == set(evaluated["reward_terms"])
    for name, values in recorded["reward_terms"].items():
        np.testing.assert_array_equal(values[1:], evaluated["reward_terms"][name][1:], err_msg=name)
    np.testing.assert_array_equal(recorded["goal"], evaluated["goal"])
    assert recorded["crashed"] is evaluated["crashed"]


def test_crashed_is_out_of_bounds_or_non_finite():
    assert CRASH_REASONS == {EndReason.OUT_OF_BOUNDS, EndReason.NON_FINITE}
    for reason in EndReason:
        expected = reason in (EndReason.OUT_OF_BOUNDS, EndReason.NON_FINITE)
        assert crashed(reason) is expected and crashed(int(reason)) is expected
        assert crashed(np.int64(reason)) is expected
    reasons = np.array([[int(r) for r in EndReason]] * 2)
    np.testing.assert_array_equal(crashed(reasons), np.isin(reasons, [2, 3]))


def test_the_kernels_terminal_flag_is_crashed_of_its_reason():
    """periods.c flags ``terminated`` itself: it must be the same set as :func:`crashed`."""
    task = get_task("pitch")
    core = QuadTaskCore(task, 4, seed=0)
    core.record_periods = True
    obs = core.reset()
    policy = full_thrust(task)
    seen = set()
    for _ in range(800):
        obs, _, terminated, _, info = core.step(policy(obs))
        np.testing.assert_array_equal(terminated, crashed(info["end_reason"]))
        np.testing.assert_array_equal(core.outcome.period_terminated, crashed(core.outcome.period_reason))
        seen |= set(info["end_reason"].tolist())
        if terminated.all():
            break
    assert EndReason.OUT_OF_BOUNDS in seen


@pytest.mark.parametrize("seed, seconds", [(0, 6.0), (4, 3.0)])
def test_collect_flight_is_the_first_evaluation_flight(seed, seconds):
    """The baseline on the env's first episode: recorded (flown on through its success) and
    evaluated (success ending off, three drones at once) are the same flight."""
    task = get_task("pitch")
    recorded = collect_flight(task, CascadedController(task), seed=seed, seconds=seconds, stop_at_end=False)
    evaluated = evaluation.fly(CascadedController(task), task, 3, seed=seed, horizon=seconds)[0]
    assert_same_flight(recorded, evaluated)
    assert not recorded["crashed"] and len(recorded["time"]) == round(seconds / task.control_period) + 1
    # the same flight through fly_batch, from the same (start, goal)
    starts, goals = sample_starts(task, 2, seed)
    ep = episodes(fly_batch(CascadedController(task), task, starts, goals, seconds, seed=seed))[0]
    for key in STATE_KEYS + ("velocity",):
        np.testing.assert_array_equal(recorded[key], ep[key], err_msg=key)
    np.testing.assert_array_equal(recorded["action"][1:], ep["action"])
    assert recorded["crashed"] is ep["crashed"]


def test_stop_at_end_is_a_prefix_of_the_flight_on():
    task = get_task("pitch")
    stopped = collect_flight(task, seed=0)
    flown_on = collect_flight(task, seed=0, seconds=6.0, stop_at_end=False)
    n = len(stopped["time"])
    assert stopped["success"] and stopped["end_reason"] == "success" and not stopped["crashed"]
    assert n < len(flown_on["time"]) == round(6.0 / task.control_period) + 1
    assert flown_on["end_reason"] == "success"          # the first end the env gave
    for key in STATE_KEYS + STEP_KEYS + ("velocity",):
        np.testing.assert_array_equal(stopped[key], flown_on[key][:n], err_msg=key)


@pytest.mark.parametrize("stop_at_end", [True, False])
def test_a_crash_is_the_same_crash_in_both_paths(stop_at_end):
    task = get_task("pitch")
    recorded = collect_flight(task, full_thrust(task), seed=0, stop_at_end=stop_at_end)
    evaluated = evaluation.fly(full_thrust(task), task, 2, seed=0)[0]
    assert recorded["crashed"] and evaluated["crashed"]
    assert recorded["end_reason"] == "out_of_bounds" and evaluated["end_reason"] == EndReason.OUT_OF_BOUNDS
    assert not recorded["success"] and not evaluated["success"]
    assert len(recorded["time"]) < task.max_steps + 1
    assert_same_flight(recorded, evaluated)
