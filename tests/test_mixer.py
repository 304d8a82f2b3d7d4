"""Action2RPM (25)-(29) against a hand-written allocation matrix and numpy's linear solver."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quad_mj.sim.airframe import Airframe
from quad_mj.sim.mixer import Mixer

CT, CQ = 1.4865e-7, 2.9250e-9
L = 0.2223 / math.sqrt(2.0)
MG = 1.023 * 9.81
M_HAND = np.array([                      # (27), 'x' layout, written out rotor by rotor
    [CT, CT, CT, CT],
    [CT * L, CT * L, -CT * L, -CT * L],
    [-CT * L, CT * L, CT * L, -CT * L],
    [-CQ, CQ, -CQ, CQ],
])
TAU = (0.2, 0.2, 0.03)    # small enough that no action in [-1, 1]^4 saturates a rotor (see below)


def hand_wrench(a, tau=TAU, alpha=0.2):
    """(25)-(26) written out: T = mg (1 + alpha a1), tau = scale * a."""
    a = np.clip(a, -1, 1)
    return np.concatenate([MG * (1 + alpha * a[..., :1]), a[..., 1:] * np.array(tau)], -1)


def hand_rpm(a, tau=TAU, alpha=0.2):
    """(28)-(29) with an exact solve of the square M."""
    u = hand_wrench(a, tau, alpha)
    w2 = np.linalg.solve(M_HAND, u.reshape(-1, 4).T).T.reshape(u.shape)
    return np.clip(np.sqrt(np.maximum(w2, 0)), 1500.0, 9000.0)


def test_round_trip_exact_when_unclamped_all_channels():
    # Worst case for TAU: w^2 >= 0.8 w_h^2 - 2 * 2.14e6 - 2.56e6 = 6.7e6 > 1500^2 and
    # w^2 <= 1.2 w_h^2 + 6.84e6 = 2.7e7 < 9000^2, so nothing clamps.
    mixer = Mixer(Airframe(), channels=(0, 1, 2, 3), tau_scale=TAU)
    rng = np.random.default_rng(0)
    a = rng.uniform(-1, 1, size=(5, 3, 4))
    rpm = mixer(a)
    assert rpm.shape == (5, 3, 4)
    assert np.all(rpm > 1500) and np.all(rpm < 9000)
    wrench = rpm**2 @ M_HAND.T
    np.testing.assert_allclose(wrench[..., 0], MG * (1 + 0.2 * a[..., 0]), rtol=1e-10)
    np.testing.assert_allclose(wrench[..., 1:], a[..., 1:] * np.array(TAU), rtol=0, atol=1e-10)
    np.testing.assert_allclose(rpm, hand_rpm(a), rtol=1e-12)


def test_round_trip_plus_layout():
    af = Airframe(layout="+")
    d = 0.2223
    M_plus = np.array([[CT] * 4, [0, CT * d, 0, -CT * d], [-CT * d, 0, CT * d, 0],
                       [-CQ, CQ, -CQ, CQ]])
    mixer = Mixer(af, channels=(0, 1, 2, 3), tau_scale=(0.2, 0.2, 0.03))
    a = np.random.default_rng(1).uniform(-1, 1, size=(64, 4))
    rpm = mixer(a)
    assert np.all(rpm > 1500) and np.all(rpm < 9000)
    np.testing.assert_allclose(rpm**2 @ M_plus.T, hand_wrench(a), rtol=1e-9, atol=1e-10)


def test_hover_action_gives_hover_rpm():
    for channels in [(0,), (0, 2), (0, 1, 2, 3)]:
        rpm = Mixer(Airframe(), channels=channels)(np.zeros(len(channels)))
        np.testing.assert_allclose(rpm, [4108.28] * 4, atol=0.01)


def test_thrust_extremes():
    mixer = Mixer(Airframe(), channels=(0,))
    # T = 1.2 mg, equal rotors: w = sqrt(1.2 mg / (4 ct))
    np.testing.assert_allclose(mixer([1.0]), [math.sqrt(1.2 * MG / (4 * CT))] * 4, rtol=1e-12)
    np.testing.assert_allclose(mixer([-1.0]), [math.sqrt(0.8 * MG / (4 * CT))] * 4, rtol=1e-12)


def test_clamped_to_rpm_range():
    tau = (3.0, 3.0, 1.0)                    # far beyond the rotors' authority
    mixer = Mixer(Airframe(), channels=(0, 1, 2, 3), tau_scale=tau)
    a = np.array([[1.0, 1.0, 1.0, 1.0], [-1.0, -1.0, 1.0, -1.0], [0.0, 0.0, 0.0, 1.0],
                  [1.0, 0.3, -0.7, 0.0]])
    rpm = mixer(a)
    assert rpm.min() == 1500.0 and rpm.max() == 9000.0
    assert np.all((rpm >= 1500.0) & (rpm <= 9000.0))
    np.testing.assert_allclose(rpm, hand_rpm(a, tau), rtol=1e-12)
    # one row by hand: pure yaw a4 = 1 -> w^2 = w_h^2 -+ 1.0 / (4 cq) on rotors (1, 3) / (2, 4)
    w2h = MG / (4 * CT)
    dz = 1.0 / (4 * CQ)          # 8.5e7 RPM^2: both sides saturate
    expected = np.sqrt(np.maximum([w2h - dz, w2h + dz, w2h - dz, w2h + dz], 0))
    np.testing.assert_allclose(rpm[2], np.clip(expected, 1500, 9000), rtol=1e-12)
    assert rpm[2, 0] == 1500.0 and rpm[2, 1] == 9000.0


def test_locked_channels_give_zero_torque():
    mixer = Mixer(Airframe(), channels=(0,))
    a = np.linspace(-1, 1, 11)[:, None]
    wrench = mixer(a) ** 2 @ M_HAND.T
    np.testing.assert_allclose(wrench[:, 0], MG * (1 + 0.2 * a[:, 0]), rtol=1e-12)
    np.testing.assert_allclose(wrench[:, 1:], 0.0, atol=1e-12)
    # stage 2 of the paper: thrust + pitch, roll and yaw locked
    mixer = Mixer(Airframe(), channels=(0, 2), tau_scale=(0.0, 0.001, 0.0))
    a = np.random.default_rng(2).uniform(-1, 1, size=(20, 2))
    wrench = mixer(a) ** 2 @ M_HAND.T
    np.testing.assert_allclose(wrench[:, 2], 0.001 * a[:, 1], rtol=1e-8, atol=1e-14)
    np.testing.assert_allclose(wrench[:, [1, 3]], 0.0, atol=1e-12)


def test_out_of_range_action_clipped():
    mixer = Mixer(Airframe(), channels=(0, 1, 2, 3), tau_scale=TAU)
    big = np.array([2.0, -5.0, 1.5, -1.0001])
    np.testing.assert_array_equal(mixer(big), mixer(np.array([1.0, -1.0, 1.0, -1.0])))
    np.testing.assert_allclose(mixer(big), hand_rpm(big), rtol=1e-12)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_raises(bad):
    mixer = Mixer(Airframe(), channels=(0, 2))
    with pytest.raises(ValueError, match="NaN or inf"):
        mixer([0.0, bad])
    with pytest.raises(ValueError, match="NaN or inf"):
        mixer(np.array([[0.0, 0.0], [bad, 0.0]]))


@pytest.mark.parametrize("shape", [(3,), (1,), (5, 4), ()])
def test_wrong_last_axis_raises(shape):
    mixer = Mixer(Airframe(), channels=(0, 2))
    with pytest.raises(ValueError, match="last axis"):
        mixer(np.zeros(shape))


def test_mixer_config_errors():
    with pytest.raises(ValueError, match="channels"):
        Mixer(channels=(2, 0))
    with pytest.raises(ValueError, match="channels"):
        Mixer(channels=(4,))
    with pytest.raises(ValueError, match="tau_scale"):
        Mixer(tau_scale=(0.0, -0.001, 0.0))
    with pytest.raises(ValueError, match="alpha_thrust"):
        Mixer(alpha_thrust=1.5)


def test_output_buffers_reused_and_swapped():
    """The mixer caches its buffers' addresses: each call must still write where it is told."""
    mixer = Mixer(tau_scale=(0.05, 0.05, 0.01))
    rng = np.random.default_rng(3)
    buffers = [(np.zeros((5, 4)), np.zeros((5, 4))) for _ in range(12)]   # more than the cache holds
    for turn in range(3):
        for full, rpm in buffers + buffers[:2]:
            action = rng.uniform(-1, 1, (5, 4))
            expected_full, expected_rpm = mixer.command(action)
            mixer.command(action, full, rpm)
            np.testing.assert_array_equal(full, expected_full)
            np.testing.assert_array_equal(rpm, expected_rpm)
    for _ in range(20):     # fresh arrays, freed after each call, whose ids may repeat
        action, full, rpm = rng.uniform(-1, 1, (2, 4)), np.zeros((2, 4)), np.zeros((2, 4))
        mixer.command(action, full, rpm)
        np.testing.assert_array_equal(rpm, mixer.command(action)[1])


def test_bound_mixer_equals_command_and_refuses_nan_without_writing():
    """The batched env's mixer on fixed buffers: the same bits as command(), a NaN refused with
    its index and nothing written, and buffers it cannot use refused when bound."""
    mixer = Mixer(Airframe(), channels=(0, 1, 3), tau_scale=(0.05, 0.05, 0.02))
    action, full, rpm = np.zeros((5, 3)), np.zeros((5, 4)), np.zeros((5, 4))
    mix = mixer.bound(action, full, rpm)
    rng = np.random.default_rng(2)
    for _ in range(3):
        action[:] = rng.uniform(-1.5, 1.5, (5, 3))
        mix()
        want_full, want_rpm = mixer.command(action.copy())
        np.testing.assert_array_equal(full, want_full)
        np.testing.assert_array_equal(rpm, want_rpm)
    before = rpm.copy(), full.copy()
    action[3, 2] = np.nan
    with pytest.raises(ValueError, match=r"NaN or inf at index \(3, 2\)"):
        mix()
    np.testing.assert_array_equal(rpm, before[0])
    np.testing.assert_array_equal(full, before[1])
    with pytest.raises(ValueError, match="full_action must be a C-contiguous float64"):
        mixer.bound(action, np.zeros((5, 4), np.float32), rpm)
    with pytest.raises(ValueError, match="rpm must be"):
        mixer.bound(action, full, np.zeros((4, 5)).T)
