"""The torque-priority saturation of Action2RPM (``Mixer(saturation="torque_priority")``) against
the hand-written allocation matrix of tests/test_mixer.py and linear programs."""

from __future__ import annotations

import numpy as np
import pytest

from quad_mj.sim.airframe import Airframe, get_airframe
from quad_mj.sim.mixer import SATURATIONS, Mixer
from quad_mj.tasks import get_task

from test_mixer import M_HAND, MG

TIGHT = Airframe(rpm_max=6000.0)   # Table I with less headroom: hover is at 4108 RPM
WIDE = (2.0, 2.0, 0.3)             # torques that saturate its rotors for most actions


def wrench(rpm):
    return rpm ** 2 @ M_HAND.T


def test_the_same_as_clamping_when_nothing_saturates():
    tau = (0.2, 0.2, 0.03)  # tests/test_mixer.py: no action in [-1, 1]^4 saturates a rotor
    a = np.random.default_rng(0).uniform(-1, 1, (256, 4))
    clamp = Mixer(Airframe(), tau_scale=tau)(a)
    prio = Mixer(Airframe(), tau_scale=tau, saturation="torque_priority")(a)
    np.testing.assert_array_equal(prio, clamp)


def test_full_thrust_keeps_the_commanded_torques():
    # Full thrust (1.5 hover) with a full roll torque of 1.3 N m: the left rotors need more than
    # 6000 RPM. Clamping each rotor loses roll torque and keeps thrust above the command's share;
    # torque priority keeps the roll torque exactly and gives up thrust.
    a = np.array([1.0, 1.0, 0.0, 0.0])
    tau = (1.3, 0.2, 0.03)
    clamp = wrench(Mixer(TIGHT, tau_scale=tau, alpha_thrust=0.5)(a))
    prio_rpm = Mixer(TIGHT, tau_scale=tau, alpha_thrust=0.5, saturation="torque_priority")(a)
    prio = wrench(prio_rpm)
    assert clamp[1] < 0.9 * 1.3                       # the clamp loses roll torque
    np.testing.assert_allclose(prio[1:], [1.3, 0.0, 0.0], atol=1e-9)
    assert prio[0] < MG * 1.5 - 1e-3                  # thrust given up ...
    assert prio_rpm.max() == pytest.approx(6000.0, rel=1e-12)   # ... only as much as the top rotors need
    assert prio_rpm.min() > 1500.0


def linear_programs(u, lo2, hi2):
    """The largest roll/pitch share, then the largest yaw share, then the thrust closest to the
    command, each from a linear program over (thrust, share) on the hand-written allocation
    matrix (scipy's HiGHS): independent of the mixer's closed form."""
    from scipy.optimize import linprog
    Minv = np.linalg.inv(M_HAND)                     # w^2 = Minv (T, tau)

    g_rp = Minv[:, 1:3] @ u[1:3]
    g_y = Minv[:, 3] * u[3]
    A = lambda g: np.vstack([np.column_stack([Minv[:, 0], g]), -np.column_stack([Minv[:, 0], g])])
    b = lambda f: np.concatenate([hi2 - f, f - lo2])
    zero = np.zeros(4)
    krp = linprog([0, -1], A_ub=A(g_rp), b_ub=b(zero), bounds=[(None, None), (0, 1)]).x[1]
    fixed = krp * g_rp
    ky = linprog([0, -1], A_ub=A(g_y), b_ub=b(fixed), bounds=[(None, None), (0, 1)]).x[1]
    fixed = fixed + ky * g_y
    A_t = np.concatenate([Minv[:, 0], -Minv[:, 0]])[:, None]
    t_lo = linprog([1], A_ub=A_t, b_ub=b(fixed), bounds=[(None, None)]).x[0]
    t_hi = linprog([-1], A_ub=A_t, b_ub=b(fixed), bounds=[(None, None)]).x[0]
    return krp, ky, float(np.clip(u[0], t_lo, t_hi))


@pytest.mark.parametrize("seed", range(12))
def test_shares_match_linear_programs(seed):
    rng = np.random.default_rng(seed)
    mixer = Mixer(TIGHT, tau_scale=WIDE, alpha_thrust=0.8, saturation="torque_priority")
    a = rng.uniform(-1, 1, 4)
    a[0] = rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 1.0)
    u = np.array([MG * (1 + 0.8 * a[0]), *(a[1:] * np.array(WIDE))])
    krp, ky, thrust = linear_programs(u, 1500.0 ** 2, 6000.0 ** 2)
    got = wrench(mixer(a))
    assert krp < 1.0 or ky < 1.0 or not np.isclose(thrust, u[0])      # the draw saturates
    np.testing.assert_allclose(got[1:3], krp * u[1:3], atol=1e-6 * np.abs(u[1:3]).max() + 1e-9)
    np.testing.assert_allclose(got[3], ky * u[3], atol=1e-6 * abs(u[3]) + 1e-9)
    np.testing.assert_allclose(got[0], thrust, rtol=1e-6)


def test_roll_and_pitch_before_yaw():
    # A full yaw command with a full roll command that together do not fit: roll is kept whole.
    mixer = Mixer(TIGHT, tau_scale=(1.5, 0.2, 0.3), alpha_thrust=0.2, saturation="torque_priority")
    got = wrench(mixer(np.array([0.0, 1.0, 0.0, 1.0])))
    np.testing.assert_allclose(got[1], 1.5, rtol=1e-9)
    assert 0.0 <= got[3] < 0.3 * 0.9


def test_every_rotor_in_range_and_torque_direction_kept():
    rng = np.random.default_rng(7)
    a = rng.uniform(-1, 1, (2000, 4))
    mixer = Mixer(TIGHT, tau_scale=(4.0, 4.0, 0.5), alpha_thrust=0.8, saturation="torque_priority")
    rpm = mixer(a)
    assert rpm.min() >= 1500.0 and rpm.max() <= 6000.0
    got = wrench(rpm)[:, 1:3]
    want = a[:, 1:3] * 4.0
    # roll and pitch keep their ratio: one share scales both
    cross = got[:, 0] * want[:, 1] - got[:, 1] * want[:, 0]
    np.testing.assert_allclose(cross, 0.0, atol=1e-8 * np.abs(want).max() ** 2)
    assert np.all(np.sum(got * want, 1) >= -1e-12)


def test_task_option_and_errors():
    task = get_task("goal3d").with_options(mixer_saturation="torque_priority")
    assert task.mixer().saturation == "torque_priority"
    assert get_task("goal3d").mixer().saturation == "clamp"
    assert SATURATIONS == ("clamp", "torque_priority")
    with pytest.raises(ValueError, match="saturation"):
        Mixer(saturation="priority")
    with pytest.raises(ValueError, match="mixer_saturation"):
        get_task("goal3d").with_options(mixer_saturation="airmode")
    m = Mixer(get_airframe("crazyflie"), saturation="torque_priority")
    import pickle
    assert pickle.loads(pickle.dumps(m)).saturation == "torque_priority"


@pytest.mark.parametrize("saturation", SATURATIONS)
def test_exported_c_mixer_is_the_mixer(saturation, tmp_path):
    """quad-mj export's C Action2RPM (float32) against the C kernel (float64), on actions that
    saturate the rotors."""
    import ctypes
    import shutil
    import subprocess

    from quad_mj.deploy.export import c_mixer
    task = get_task("goal3d").with_options(tau_scale=WIDE, alpha_thrust=0.8, mixer_saturation=saturation)
    source = tmp_path / "mixer.c"
    source.write_text("\n".join(["#include <math.h>", ""] + c_mixer(task, TIGHT)))
    cc = shutil.which("cc") or shutil.which("gcc")
    lib = tmp_path / "mixer.so"
    subprocess.run([cc, "-std=c99", "-O2", "-Wall", "-Werror", "-shared", "-fPIC", str(source), "-o", str(lib), "-lm"],
                   check=True, capture_output=True, text=True)
    so = ctypes.CDLL(str(lib))
    full = np.random.default_rng(2).uniform(-1.2, 1.2, (500, 4)).astype(np.float32)
    rpm = np.zeros((500, 4), np.float32)
    for i in range(500):
        so.quad_mj_action_to_rpm(full[i].ctypes.data_as(ctypes.c_void_p), rpm[i].ctypes.data_as(ctypes.c_void_p))
    want = task.mixer(TIGHT).rpm_from_full_action(full.astype(np.float64))
    saturated = np.any((want == 1500.0) | (want == 6000.0), axis=1) if saturation == "clamp" else \
        np.any(np.isclose(want, 6000.0, rtol=1e-9) | np.isclose(want, 1500.0, rtol=1e-9), axis=1)
    assert saturated.mean() > 0.3
    np.testing.assert_allclose(rpm, want, rtol=2e-5, atol=0.05)


def test_config_key():
    from quad_mj.rl.config import load_config, train_task
    cfg = load_config(["task=goal3d", "env.mixer_saturation=torque_priority"])
    assert train_task(cfg).mixer_saturation == "torque_priority"
    assert train_task(load_config(["task=goal3d"])).mixer_saturation == "clamp"
    with pytest.raises(ValueError, match="env.mixer_saturation must be one of clamp, torque_priority"):
        train_task(load_config(["task=goal3d", "env.mixer_saturation=airmode"]))
