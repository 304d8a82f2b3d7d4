"""The shaped reward (31)-(32) against values computed by hand."""

import math

import numpy as np
import pytest

from quad_mj.reward import RewardWeights, shaped_reward

KAPPA = 2 * 180 / math.pi


def test_inside_threshold_hand_value():
    # d = 0.3 m (< d_th = 0.5): r_d = 30 e^(-0.9); attitude 0.01 rad roll, 0.02 pitch, -0.03 yaw;
    # v_b = (0.1, -0.2, 0.3); rates (0.5, -1.0, 2.0).
    total, terms = shaped_reward(np.array([0.3, 0.0, 0.0]), np.array([0.01, 0.02, -0.03]),
                                 np.array([0.1, -0.2, 0.3]), np.array([0.5, -1.0, 2.0]))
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


def test_outside_threshold_is_linear_penalty():
    # d = |(0.6, 0.8, 0)| = 1.0 m > d_th: r_d = -2 d = -2.
    total, terms = shaped_reward(np.array([0.6, -0.8, 0.0]), np.zeros(3), np.zeros(3), np.zeros(3))
    assert terms["distance"] == pytest.approx(-2.0)
    assert total == pytest.approx(-1.0)


@pytest.mark.parametrize("d, expected", [(0.5, 30 * math.exp(-1.5)), (0.5 + 1e-9, -2 * (0.5 + 1e-9))])
def test_both_sides_of_threshold(d, expected):
    _, terms = shaped_reward(np.array([0.0, 0.0, d]), np.zeros(3), np.zeros(3), np.zeros(3))
    assert terms["distance"] == pytest.approx(expected, rel=1e-12)


def test_batched_and_custom_weights():
    rng = np.random.default_rng(0)
    args = [rng.normal(size=(5, 7, 3)) for _ in range(4)]
    total, terms = shaped_reward(*args)
    assert total.shape == (5, 7)
    for i in range(5):
        t, _ = shaped_reward(*(a[i] for a in args))
        np.testing.assert_allclose(total[i], t, rtol=0, atol=1e-12)
    w = RewardWeights(b_live=0.0, w_d=10.0)
    t2, terms2 = shaped_reward(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), weights=w)
    assert t2 == pytest.approx(10.0) and terms2["living"] == 0.0


def test_bad_weights_rejected():
    with pytest.raises(ValueError, match="kappa"):
        RewardWeights(kappa=(1.0, 2.0))
    with pytest.raises(ValueError, match="w_d"):
        RewardWeights(w_d=float("nan"))
