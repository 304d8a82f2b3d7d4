"""The shaped reward (31)-(32) against values computed by hand: the periods kernel that every
env books with (quad_mj/envs/periods.c), and its numpy reference (tests/task_oracle.py)."""

import math

import numpy as np
import pytest

from quad_mj.envs.periods import PERIOD_TERMS, PeriodKernel
from quad_mj.sim.model import CONTROL_PERIOD
from quad_mj.sim.physics import Periods, quat_from_euler_zyx, rotation_matrix
from quad_mj.tasks.reward import RewardWeights
from quad_mj.tasks.task import get_task
from task_oracle import shaped_reward

KAPPA = 2 * 180 / math.pi


def kernel_reward(position_error, euler, body_velocity, body_rates, weights=None):
    """The kernel's reward of one period flown into the given state (goal at the origin)."""
    task = get_task("goal3d") if weights is None else get_task("goal3d").with_options(reward_weights=weights)
    quat = quat_from_euler_zyx(np.asarray(euler, float))
    qpos = np.concatenate([position_error, quat])[None, None]
    qvel = np.concatenate([rotation_matrix(quat) @ np.asarray(body_velocity, float), body_rates])[None, None]
    periods = Periods(qpos, qvel, np.zeros((1, 1, 4)), np.zeros((1, 1, 4)), np.full((1, 1), CONTROL_PERIOD),
                      np.zeros(1))
    outcome = PeriodKernel(task, 1)(periods, np.zeros((1, 3)), np.zeros(1, np.int64), np.zeros(1, np.int64))
    terms = dict(zip(PERIOD_TERMS, outcome.terms[0]))
    return float(outcome.reward[0]), terms


IMPLEMENTATIONS = {"kernel": kernel_reward,
                   "numpy": lambda *a, weights=None: shaped_reward(*map(np.asarray, a),
                                                                   **({} if weights is None else {"weights": weights}))}


@pytest.fixture(params=list(IMPLEMENTATIONS))
def reward(request):
    return IMPLEMENTATIONS[request.param]


def test_inside_threshold_hand_value(reward):
    # d = 0.3 m (< d_th = 0.5): r_d = 30 e^(-0.9); attitude 0.01 rad roll, 0.02 pitch, -0.03 yaw;
    # v_b = (0.1, -0.2, 0.3); rates (0.5, -1.0, 2.0).
    total, terms = reward([0.3, 0.0, 0.0], [0.01, 0.02, -0.03], [0.1, -0.2, 0.3], [0.5, -1.0, 2.0])
    r_d = 30 * math.exp(-0.9)
    att = -KAPPA * (0.01 + 0.02 + 0.03)
    vel = -0.01 * (0.01 + 0.04 + 0.09)
    rate = -0.003 * (0.25 + 1.0 + 0.04 * 4.0)
    assert terms["distance"] == pytest.approx(r_d, rel=1e-12)
    assert terms["attitude"] == pytest.approx(att, rel=1e-12)
    assert terms["velocity"] == pytest.approx(vel, rel=1e-12)
    assert terms["rate"] == pytest.approx(rate, rel=1e-12)
    assert terms["living"] == 1.0
    assert total == pytest.approx(r_d + att + vel + rate + 1.0, rel=1e-12)


def test_outside_threshold_is_linear_penalty(reward):
    # d = |(0.6, 0.8, 0)| = 1.0 m > d_th: r_d = -2 d = -2.
    total, terms = reward([0.6, -0.8, 0.0], np.zeros(3), np.zeros(3), np.zeros(3))
    assert terms["distance"] == pytest.approx(-2.0)
    assert total == pytest.approx(-1.0)


@pytest.mark.parametrize("d, expected", [(0.5, 30 * math.exp(-1.5)), (0.5 + 1e-9, -2 * (0.5 + 1e-9))])
def test_both_sides_of_threshold(reward, d, expected):
    _, terms = reward([0.0, 0.0, d], np.zeros(3), np.zeros(3), np.zeros(3))
    assert terms["distance"] == pytest.approx(expected, rel=1e-12)


def test_custom_weights(reward):
    w = RewardWeights(b_live=0.0, w_d=10.0)
    total, terms = reward(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), weights=w)
    assert total == pytest.approx(10.0) and terms["living"] == 0.0


def test_numpy_reference_batched():
    rng = np.random.default_rng(0)
    args = [rng.normal(size=(5, 7, 3)) for _ in range(4)]
    total, _ = shaped_reward(*args)
    assert total.shape == (5, 7)
    for i in range(5):
        t, _ = shaped_reward(*(a[i] for a in args))
        np.testing.assert_allclose(total[i], t, rtol=0, atol=1e-12)


def test_bad_weights_rejected():
    with pytest.raises(ValueError, match="kappa"):
        RewardWeights(kappa=(1.0, 2.0))
    with pytest.raises(ValueError, match="w_d"):
        RewardWeights(w_d=float("nan"))


def test_env_reward_weights_is_the_kernels_reward_variant():
    """env.reward_weights={beta: 10}: the training task's kernel rewards a 3 cm error with
    30 e^(-0.3), where the paper's beta = 3 gives 30 e^(-0.09); unknown fields are refused by name."""
    from quad_mj.rl.config import load_config, train_task
    weights = train_task(load_config(["task=goal3d", "env.reward_weights={beta: 10.0}"])).reward_weights
    assert weights == RewardWeights(beta=10.0)
    _, terms = kernel_reward([0.03, 0.0, 0.0], np.zeros(3), np.zeros(3), np.zeros(3), weights=weights)
    assert terms["distance"] == pytest.approx(30 * math.exp(-0.3), rel=1e-12)
    with pytest.raises(ValueError, match=r"env.reward_weights has unknown keys \['bet'\]"):
        train_task(load_config(["task=goal3d", "env.reward_weights={bet: 10.0}"]))
