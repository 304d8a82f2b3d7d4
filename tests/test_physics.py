"""The MuJoCo plant against hand-derived numbers and the independent reference ODE.

Numbers of the default airframe used below (Table I): m = 1.023 kg, J = (0.0095, 0.0095, 0.0186)
kg m^2, Jm = 3.7882e-6 kg m^2, ct = 1.4865e-7 N/RPM^2, cq = 2.925e-9 N m/RPM^2, g = 9.81 m/s^2.

MuJoCo's Euler integrator is semi-implicit: v_{n+1} = v_n + h a(x_n), x_{n+1} = x_n + h v_{n+1}.
Under a constant acceleration a from rest that gives v_n = a n h exactly and
x_n = x_0 + a h^2 n (n + 1) / 2, which differs from the continuous x_0 + a t^2 / 2 by a h t / 2.
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from quad_mj.sim.airframe import Airframe
from quad_mj.sim.model import CONTROL_PERIOD, build_spec
from quad_mj.sim.physics import (BatchSimulator, Simulator, body_velocity, euler_zyx, quat_from_euler_zyx,
                             rotation_matrix)
from validation import compare, large_sequence, small_sequence
from rotor_oracle import NumpyRotorSimulator, gyroscopic_torque

M, G = 1.023, 9.81
JX, JY, JZ = 0.0095, 0.0095, 0.0186
JM, CT, CQ = 3.7882e-6, 1.4865e-7, 2.9250e-9
H = CONTROL_PERIOD
RPM2RADS = 2 * math.pi / 60
MOTOR_MODELS = ("rpm", "thrust")


def run(sim: Simulator, rpm, n: int) -> list:
    states = [sim.state()]
    for _ in range(n):
        sim.step_rpm(rpm)
        states.append(sim.state())
    return states


# ---- equilibrium and free fall -------------------------------------------------------------------

@pytest.mark.parametrize("motor_model", MOTOR_MODELS)
def test_hover_holds(motor_model):
    sim = Simulator(motor_model=motor_model)
    sim.reset(position=(0.3, -0.2, 1.0))
    hover = math.sqrt(M * G / (4 * CT))
    for _ in range(2000):                                    # 10 s
        sim.step_rpm([hover] * 4)
    s = sim.state()
    assert sim.time == pytest.approx(10.0)
    assert np.abs(s.position - [0.3, -0.2, 1.0]).max() < 1e-6
    assert np.abs(s.euler).max() < 1e-9
    np.testing.assert_allclose(s.rotor_rpm, hover, rtol=1e-9)


@pytest.mark.parametrize("motor_model", MOTOR_MODELS)
def test_free_fall_at_rpm_min(motor_model):
    sim = Simulator(motor_model=motor_model)
    sim.reset(position=(0.0, 0.0, 5.0), rotor_rpm=[1500.0] * 4)
    a = -G + 4 * CT * 1500.0**2 / M                          # -8.5022 m/s^2
    assert a == pytest.approx(-8.50223, abs=1e-5)
    n = 200
    states = run(sim, [1500.0] * 4, n)
    k = np.arange(n + 1)
    z = np.array([s.position[2] for s in states])
    vz = np.array([s.velocity[2] for s in states])
    np.testing.assert_allclose(vz, a * k * H, rtol=0, atol=1e-9)
    np.testing.assert_allclose(z, 5.0 + a * H**2 * k * (k + 1) / 2, rtol=0, atol=1e-9)
    t = k * H
    closed = 5.0 + 0.5 * a * t**2                            # the continuous trajectory
    assert np.all(np.abs(z - closed) <= 0.5 * abs(a) * H * t + 1e-9)
    assert abs(z[-1] - closed[-1]) < 0.025                   # 0.5 |a| h t at t = 1 s
    xy = np.array([s.position[:2] for s in states])
    assert np.abs(xy).max() < 1e-12
    assert np.abs(states[-1].euler).max() < 1e-12


# ---- motor lag (30) -------------------------------------------------------------------------------

@pytest.mark.parametrize("w0, w1", [(1500.0, 9000.0), (9000.0, 1500.0), (4108.0, 4500.0)])
def test_rpm_model_step_response(w0, w1):
    """motor_model='rpm': the realized RPM follows Tm w' = w_cmd - w exactly (30)."""
    tau = 0.075                                              # 15 control periods
    af = dataclasses.replace(Airframe(), motor_time_constant=tau)
    sim = Simulator(af, motor_model="rpm")
    sim.reset(rotor_rpm=[w0] * 4)
    states = run(sim, [w1] * 4, 30)
    rpm = np.array([s.rotor_rpm for s in states])
    frac_at_tau = (rpm[15] - w0) / (w1 - w0)
    np.testing.assert_allclose(frac_at_tau, 0.632120558828558, rtol=1e-9)  # 1 - e^-1
    t = np.arange(31) * H
    exact = w1 + (w0 - w1) * np.exp(-t / tau)
    np.testing.assert_allclose(rpm, np.repeat(exact[:, None], 4, 1), rtol=1e-10)


@pytest.mark.parametrize("w0, w1", [(1500.0, 9000.0), (9000.0, 1500.0)])
def test_thrust_model_step_response(w0, w1):
    """motor_model='thrust': the realized thrust follows Tm f' = ct w_cmd^2 - f exactly."""
    tau = 0.075
    af = dataclasses.replace(Airframe(), motor_time_constant=tau)
    sim = Simulator(af, motor_model="thrust")
    sim.reset(rotor_rpm=[w0] * 4)
    states = run(sim, [w1] * 4, 30)
    thrust = CT * np.array([s.rotor_rpm for s in states]) ** 2
    f0, f1 = CT * w0**2, CT * w1**2
    np.testing.assert_allclose((thrust[15] - f0) / (f1 - f0), 0.632120558828558, rtol=1e-9)
    t = np.arange(31) * H
    exact = f1 + (f0 - f1) * np.exp(-t / tau)
    np.testing.assert_allclose(thrust, np.repeat(exact[:, None], 4, 1), rtol=1e-10)
    # ...and its RPM is then not the RPM lag (30): the sqrt of a lagged square
    rpm = np.sqrt(thrust[15, 0] / CT)
    rpm_lag = w1 + (w0 - w1) * math.exp(-1)
    assert abs(rpm - rpm_lag) > 100.0


def test_default_time_constant_step_bracket():
    """Tm = 0.076 s is not a multiple of Ts: 63.2 % is crossed between 75 and 80 ms."""
    sim = Simulator(motor_model="rpm")
    sim.reset(rotor_rpm=[1500.0] * 4)
    rpm = np.array([s.rotor_rpm[0] for s in run(sim, [9000.0] * 4, 16)])
    frac = (rpm - 1500.0) / 7500.0
    assert frac[15] < 1 - math.exp(-1) < frac[16]
    np.testing.assert_allclose(frac[15], 1 - math.exp(-0.075 / 0.076), rtol=1e-10)


def test_command_clamped_to_rpm_range():
    sim = Simulator(motor_model="rpm")
    sim.reset()
    w0 = math.sqrt(M * G / (4 * CT))
    sim.step_rpm([20000.0, 0.0, 9000.0, 1500.0])
    decay = math.exp(-H / 0.076)
    target = np.array([9000.0, 1500.0, 9000.0, 1500.0])
    np.testing.assert_allclose(sim.state().rotor_rpm, target + (w0 - target) * decay, rtol=1e-10)


# ---- torques ------------------------------------------------------------------------------------

@pytest.mark.parametrize("motor_model", MOTOR_MODELS)
def test_yaw_reaction_sign_and_magnitude(motor_model):
    """Rotors 1, 3 (CCW) faster than 2, 4: the body yaws clockwise, R' = -cq sum(s w^2) / Jz."""
    a, b = 5000.0, 3000.0
    sim = Simulator(motor_model=motor_model)
    sim.reset(rotor_rpm=[a, b, a, b])
    rdot = -CQ * (a**2 - b**2 + a**2 - b**2) / JZ           # -5.0323 rad/s^2
    assert rdot == pytest.approx(-5.03226, abs=1e-5)
    n = 40
    states = run(sim, [a, b, a, b], n)
    k = np.arange(n + 1)
    r = np.array([s.body_rates[2] for s in states])
    np.testing.assert_allclose(r, rdot * k * H, rtol=1e-9, atol=1e-12)
    psi = np.array([s.euler[2] for s in states])
    np.testing.assert_allclose(psi, rdot * H**2 * k * (k + 1) / 2, rtol=1e-9, atol=1e-12)
    assert psi[-1] < -0.02                                   # clockwise seen from above
    pq = np.array([s.body_rates[:2] for s in states])
    assert np.abs(pq).max() < 1e-10                          # the 'x' pairs cancel in roll, pitch


def test_gyroscopic_torque_hand_cases():
    k = JM * RPM2RADS                                        # 3.967e-7 N m s / RPM
    w = np.array([4000.0, 5000.0, 4000.0, 5000.0])           # w2 + w4 - w1 - w3 = 2000 RPM
    tau = gyroscopic_torque(np.array([0.0, 2.0, 0.7]), w, JM)
    np.testing.assert_allclose(tau, [2.0 * k * 2000.0, 0.0, 0.0], rtol=1e-14)
    assert tau[0] == pytest.approx(1.58680e-3, rel=1e-5)
    tau = gyroscopic_torque(np.array([1.5, 0.0, -3.0]), w, JM)
    np.testing.assert_allclose(tau, [0.0, 1.5 * k * (4000 + 4000 - 5000 - 5000), 0.0], rtol=1e-14)
    assert tau[1] < 0
    # (18) is -omega x h with h = Jm (2 pi/60) sum(s_i w_i) z, s = (+1, -1, +1, -1)
    rng = np.random.default_rng(3)
    omega = rng.normal(size=(50, 3))
    rpm = rng.uniform(1500, 9000, size=(50, 4))
    h = np.zeros((50, 3))
    h[:, 2] = k * (rpm @ np.array([1.0, -1.0, 1.0, -1.0]))
    np.testing.assert_allclose(gyroscopic_torque(omega, rpm, JM), -np.cross(omega, h), rtol=1e-12,
                               atol=1e-15)


def test_gyroscopic_torque_in_simulation():
    """'+' layout, w1 = w3 = a, w2 = w4 = b: the thrusts make no roll or pitch moment (the pairs
    sit on opposite ends of one axis), the drag reactions act about z only, and at P = R = 0 the
    Euler term omega x J omega vanishes. So the first-step roll acceleration is the gyroscopic
    torque alone: P' = Q Jm (2 pi/60) (w2 + w4 - w1 - w3) / Jx (the reaction builds R only after
    the first step)."""
    a, b, q = 4000.0, 5000.0, 2.0
    sim = Simulator(Airframe(layout="+"), motor_model="rpm")
    sim.reset(rotor_rpm=[a, b, a, b], body_rates=(0.0, q, 0.0))
    sim.step_rpm([a, b, a, b])
    pdot = q * JM * RPM2RADS * (b + b - a - a) / JX          # +0.16703 rad/s^2
    assert pdot == pytest.approx(0.167031, rel=1e-5)
    s = sim.state()
    np.testing.assert_allclose(s.body_rates[0], pdot * H, rtol=1e-9)
    assert s.body_rates[1] == pytest.approx(q, abs=1e-12)
    # the pitch channel: P0 given, Q' = -P k / Jy
    sim.reset(rotor_rpm=[a, b, a, b], body_rates=(q, 0.0, 0.0))
    sim.step_rpm([a, b, a, b])
    np.testing.assert_allclose(sim.state().body_rates[1], -pdot * JX / JY * H, rtol=1e-9)


def test_gyroscopic_torque_against_ode():
    """Over 0.5 s, roll rate from the gyro term matches the reference ODE; without Jm it would not."""
    a, b = 4000.0, 5000.0
    af = Airframe(layout="+")
    sim = Simulator(af, motor_model="rpm")
    init = dict(rotor_rpm=[a, b, a, b], body_rates=(0.0, 2.0, 0.0))
    sim.reset(**init)
    n = 100
    mj = np.array([s.body_rates for s in run(sim, [a, b, a, b], n)])
    import reference_ode
    ref = reference_ode.simulate(np.tile([a, b, a, b], (n, 1)), af, motor="rpm", **init)
    p_ref = ref["body_rates"][:, 0]
    assert np.abs(p_ref).max() > 0.05                        # the gyro moves the roll rate ...
    assert np.abs(mj[:, 0] - p_ref).max() < 0.02 * np.abs(p_ref).max()   # ... and MuJoCo agrees


def test_disturbance_force_world_frame():
    """F_dist of (17) is given in the inertial frame: a' = F / m whatever the attitude."""
    f = np.array([0.5, -0.3, 0.2])
    sim = Simulator(motor_model="rpm")
    sim.reset(euler=(0.0, 0.0, math.pi / 2))                 # yawed 90 deg, level, at hover
    sim.set_disturbance(force_world=f)
    n = 100
    hover = math.sqrt(M * G / (4 * CT))
    states = run(sim, [hover] * 4, n)
    k = np.arange(n + 1)[:, None]
    v = np.array([s.velocity for s in states])
    p = np.array([s.position for s in states])
    np.testing.assert_allclose(v, f / M * k * H, rtol=0, atol=1e-9)
    np.testing.assert_allclose(p, [0, 0, 1] + f / M * H**2 * k * (k + 1) / 2, rtol=0, atol=1e-9)
    assert np.abs(np.array([s.body_rates for s in states])).max() < 1e-12
    # the body-frame velocity reader sees the world +x velocity as body -y (yaw 90 deg)
    vx, vy, vz = v[-1]
    np.testing.assert_allclose(states[-1].body_velocity, [vy, -vx, vz], atol=1e-9)


def test_disturbance_torque_body_frame():
    """The "+ [tau_x, tau_y, tau_z]" of (19) is in the body frame: with yaw 90 deg, a body-x
    torque turns the drone about world y; P' = tau_x / Jx (single axis: omega x J omega = 0)."""
    tx = 0.01
    sim = Simulator(motor_model="rpm")
    sim.reset(euler=(0.0, 0.0, math.pi / 2))
    sim.set_disturbance(torque_body=(tx, 0.0, 0.0))
    n = 40
    hover = math.sqrt(M * G / (4 * CT))
    states = run(sim, [hover] * 4, n)
    k = np.arange(n + 1)
    alpha = tx / JX                                          # 1.0526 rad/s^2
    np.testing.assert_allclose([s.body_rates[0] for s in states], alpha * k * H, rtol=1e-9)
    assert np.abs(np.array([s.body_rates[1:] for s in states])).max() < 1e-12
    phi = np.array([s.euler[0] for s in states])
    np.testing.assert_allclose(phi, alpha * H**2 * k * (k + 1) / 2, rtol=1e-9)
    R = rotation_matrix(states[-1].quaternion)
    np.testing.assert_allclose(R[:, 0], [0.0, 1.0, 0.0], atol=1e-12)    # body x = world y still
    # yaw torque
    sim.reset()
    sim.set_disturbance(torque_body=(0.0, 0.0, -0.002))
    run(sim, [hover] * 4, 10)
    np.testing.assert_allclose(sim.state().body_rates, [0, 0, -0.002 / JZ * 10 * H], atol=1e-12)
    # cleared by reset
    sim.reset()
    run(sim, [hover] * 4, 10)
    assert np.abs(sim.state().body_rates).max() < 1e-12


# ---- against the reference ODE (12)-(30) ---------------------------------------------------------

@pytest.fixture(scope="module")
def af():
    return Airframe()


# measured (5 ms Euler): position 0.099 / 0.098 (small), 0.062 / 0.069 m (large)
@pytest.mark.parametrize("seq, motor, pos_tol, att_tol", [
    ("small", "rpm", 0.12, 0.02), ("small", "thrust", 0.12, 0.02),
    ("large", "rpm", 0.08, 0.03), ("large", "thrust", 0.085, 0.035),
])
def test_agrees_with_reference_ode(af, seq, motor, pos_tol, att_tol):
    cmds = (small_sequence if seq == "small" else large_sequence)(af)
    err = compare(cmds, af, motor=motor, motor_model=motor)
    assert err["travel_m"] > 10.0                            # the test flies somewhere
    assert err["position_m"] < pos_tol
    assert err["attitude_rad"] < att_tol
    assert err["rotor_rpm"] < 1e-6                           # the motor models match exactly


def test_thrust_lag_is_not_rpm_lag(af):
    """The 'thrust' model against the paper's RPM lag (30): metres off on the large sequence."""
    err = compare(large_sequence(af), af, motor="rpm", motor_model="thrust")
    assert err["position_m"] > 1.0
    assert err["rotor_rpm"] > 1000.0


@pytest.mark.parametrize("seq", ["small", "large"])
@pytest.mark.parametrize("motor", MOTOR_MODELS)
def test_converges_to_reference_ode(af, seq, motor):
    cmds = (small_sequence if seq == "small" else large_sequence)(af)
    coarse = compare(cmds, af, motor=motor, motor_model=motor, timestep=0.005)
    fine = compare(cmds, af, motor=motor, motor_model=motor, timestep=0.001)
    assert fine["position_m"] <= 0.3 * coarse["position_m"]
    assert fine["attitude_rad"] <= 0.3 * coarse["attitude_rad"]
    assert fine["body_rates_rad_s"] <= 0.3 * coarse["body_rates_rad_s"]


# ---- state readers ---------------------------------------------------------------------------

def random_quats(n, seed=0):
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_euler_zyx_against_scipy():
    q = random_quats(500)
    rot = Rotation.from_quat(q, scalar_first=True)
    psi_theta_phi = rot.as_euler("ZYX")                      # intrinsic z-y'-x''
    np.testing.assert_allclose(euler_zyx(q), psi_theta_phi[:, ::-1], atol=1e-9)
    np.testing.assert_allclose(rotation_matrix(q), rot.as_matrix(), atol=1e-12)
    e = psi_theta_phi[:, ::-1]
    q2 = quat_from_euler_zyx(e)
    np.testing.assert_allclose(rotation_matrix(q2), rot.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(
        rotation_matrix(quat_from_euler_zyx([0.3, -0.4, 1.1])),
        Rotation.from_euler("ZYX", [1.1, -0.4, 0.3]).as_matrix(), atol=1e-12)


def test_euler_of_reset_attitude():
    sim = Simulator()
    for e in [(0.3, -0.4, 1.1), (-2.0, 1.2, -3.0), (0.0, 0.0, math.pi / 2)]:
        sim.reset(euler=e)
        np.testing.assert_allclose(sim.state().euler, e, atol=1e-12)
        np.testing.assert_allclose(rotation_matrix(sim.state().quaternion),
                                   Rotation.from_euler("ZYX", e[::-1]).as_matrix(), atol=1e-12)


def test_body_velocity_by_hand():
    sim = Simulator()
    sim.reset(euler=(0.0, 0.0, math.pi / 2), velocity=(1.0, 0.0, 0.0))
    np.testing.assert_allclose(sim.state().body_velocity, [0.0, -1.0, 0.0], atol=1e-12)
    # pitched nose-down by 30 deg (theta > 0 rotates x toward -z): world up is (-1/2, 0, sqrt3/2)
    sim.reset(euler=(0.0, math.pi / 6, 0.0), velocity=(0.0, 0.0, 1.0))
    np.testing.assert_allclose(sim.state().body_velocity, [-0.5, 0.0, math.sqrt(3) / 2], atol=1e-12)
    # rolled 90 deg: body y points up
    sim.reset(euler=(math.pi / 2, 0.0, 0.0), velocity=(0.0, 0.0, 2.0))
    np.testing.assert_allclose(sim.state().body_velocity, [0.0, 2.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(sim.state().velocity, [0.0, 0.0, 2.0], atol=1e-12)
    q = random_quats(100, seed=1)
    v = np.random.default_rng(2).normal(size=(100, 3))
    np.testing.assert_allclose(body_velocity(q, v),
                               Rotation.from_quat(q, scalar_first=True).apply(v, inverse=True),
                               atol=1e-12)


def test_body_rates_and_rpm_readers():
    sim = Simulator()
    sim.reset(euler=(0.2, 0.1, -0.5), body_rates=(0.1, -0.2, 0.3), rotor_rpm=[2000, 3000, 4000, 5000])
    s = sim.state()
    np.testing.assert_allclose(s.body_rates, [0.1, -0.2, 0.3])
    np.testing.assert_allclose(s.rotor_rpm, [2000, 3000, 4000, 5000], rtol=1e-12)
    vec = s.as_vector()
    assert vec.shape == (12,)
    np.testing.assert_allclose(vec[:3], [0.1, -0.2, 0.3])
    np.testing.assert_allclose(vec[3:6], [0.2, 0.1, -0.5], atol=1e-12)
    np.testing.assert_allclose(vec[9:], [0, 0, 1])


# ---- errors ----------------------------------------------------------------------------------

def test_bad_inputs_raise():
    sim = Simulator()
    sim.reset()
    with pytest.raises(ValueError, match="NaN"):
        sim.step_rpm([4000.0, np.nan, 4000.0, 4000.0])
    with pytest.raises(ValueError, match="NaN"):
        sim.step_rpm([4000.0, np.inf, 4000.0, 4000.0])
    with pytest.raises(ValueError, match="4 entries"):
        sim.step_rpm([4000.0, 4000.0, 4000.0])
    with pytest.raises(ValueError, match="shape"):
        sim.step_rpm(np.full((2, 4), 4000.0))
    with pytest.raises(ValueError, match=">= 0"):
        sim.step_rpm([4000.0, -1.0, 4000.0, 4000.0])
    with pytest.raises(ValueError, match="position"):
        sim.reset(position=(np.nan, 0.0, 1.0))
    with pytest.raises(ValueError, match="rotor_rpm"):
        sim.reset(rotor_rpm=[-5.0, 4000.0, 4000.0, 4000.0])
    with pytest.raises(ValueError, match="euler"):
        sim.reset(euler=(0.0, 0.0))
    with pytest.raises(ValueError, match="force_world"):
        sim.set_disturbance(force_world=(np.nan, 0.0, 0.0))
    with pytest.raises(ValueError, match="action"):
        sim.step_action([0.0, np.nan, 0.0, 0.0])
    # the state was not touched by the failed calls
    assert sim.time == 0.0
    np.testing.assert_allclose(sim.state().position, [0, 0, 1])


def test_bad_construction_raises():
    with pytest.raises(ValueError, match="motor_model"):
        Simulator(motor_model="torque")
    with pytest.raises(ValueError, match="Euler"):
        Simulator(motor_model="rpm", integrator="RK4")
    with pytest.raises(ValueError, match="divide"):
        Simulator(timestep=0.003)
    with pytest.raises(ValueError, match="integrator"):
        Simulator(motor_model="thrust", integrator="Verlet")
    with pytest.raises(ValueError, match="num_drones"):
        BatchSimulator(num_drones=0)


# ---- the C rotor plugin against the numpy rotor path (tests/rotor_oracle.py) -----------------------

@pytest.mark.parametrize("motor_model", MOTOR_MODELS)
@pytest.mark.parametrize("af", [Airframe(), Airframe(layout="+", rotor_inertia=3e-4, motor_time_constant=0.03)],
                         ids=["table1", "plus_big_rotors"])
@pytest.mark.parametrize("sequence", [small_sequence, large_sequence], ids=["small", "large"])
def test_plugin_matches_numpy_rotor_oracle(motor_model, af, sequence):
    """Lag (30), thrust (16), drag reaction and gyroscopic torque (18) inside mj_step give the
    numpy path's trajectory (built-in thrust filters + ctrl recomputed per step + xfrc gyro)."""
    plugin, oracle = Simulator(af, motor_model=motor_model), NumpyRotorSimulator(af, motor_model=motor_model)
    start = dict(position=(0.1, -0.2, 1.0), euler=(0.1, -0.05, 0.3), body_rates=(0.5, -0.4, 0.2))
    plugin.reset(**start)
    oracle.reset(**start)
    worst = np.zeros(3)
    for u in sequence(af):
        plugin.step_rpm(u)
        oracle.step_rpm(u)
        s = plugin.state()
        worst = np.maximum(worst, [np.abs(np.concatenate([s.position, s.quaternion]) - oracle.data.qpos).max(),
                                   np.abs(np.concatenate([s.velocity, s.body_rates]) - oracle.data.qvel).max(),
                                   np.abs(s.rotor_rpm - oracle.rotor_rpm()).max() / af.rpm_max])
    assert np.linalg.norm(s.position - start["position"]) > 10.0     # it flew somewhere
    assert np.abs(s.body_rates).max() > 0.1                          # and turned (gyro active)
    assert worst.max() < 1e-9, worst


def test_oracle_gyro_matters():
    """The comparison above can fail: without the gyroscopic term the trajectories part."""
    af = Airframe(layout="+", rotor_inertia=3e-4)
    plugin, oracle = Simulator(af), NumpyRotorSimulator(af)
    oracle.af = dataclasses.replace(af, rotor_inertia=1e-12)       # the oracle's gyro switched off
    for sim in (plugin, oracle):
        sim.reset(body_rates=(0.5, -0.4, 0.2), rotor_rpm=[3000, 5000, 3000, 5000])
    for _ in range(100):
        plugin.step_rpm([3000, 5000, 3000, 5000])
        oracle.step_rpm([3000, 5000, 3000, 5000])
    assert np.abs(plugin.state().body_rates - oracle.data.qvel[3:6]).max() > 1e-3


def test_rotor_parameters_are_model_fields():
    """Tm, ct, Jm and spin sit in standard per-actuator fields, so mujoco.batch can give each
    drone its own: doubling ct in one simulation doubles that drone's thrust only."""
    sim = BatchSimulator(num_drones=2)
    gain = sim.batch.expand("actuator_gainprm")
    gain[1, :, 0] *= 2.0
    sim.step_rpm([4108.0] * 4)
    acc_z = (sim.qvel[:, 2]) / H
    hover = math.sqrt(M * G / (4 * CT))
    np.testing.assert_allclose(acc_z[0], 4 * CT * (hover + (4108.0 - hover) * (1 - math.exp(-H / 0.076))) ** 2 / M - G,
                               rtol=1e-6)
    assert acc_z[1] > G * 0.9                                       # twice the thrust: ~ +g up


def test_plugin_abi_mismatch_is_refused(monkeypatch):
    from quad_mj.sim import rotor
    monkeypatch.setattr(rotor, "_loaded", None)
    monkeypatch.setattr(rotor.mujoco, "mj_version", lambda: 3012001)
    with pytest.raises(rotor.PluginError, match=r"built against MuJoCo 4\.0\.1 headers, but MuJoCo 3\.12\.1"):
        rotor.load()


def test_plugin_missing_library_says_how_to_build(monkeypatch, tmp_path):
    from quad_mj.sim import rotor
    monkeypatch.setattr(rotor, "_loaded", None)
    monkeypatch.setenv(rotor.LIBRARY_ENV, str(tmp_path / "nope.so"))
    with pytest.raises(rotor.PluginError, match="nope.so is not a file"):
        rotor.load()
    monkeypatch.delenv(rotor.LIBRARY_ENV)
    monkeypatch.setattr(rotor.Path, "is_file", lambda self: False)
    with pytest.raises(rotor.PluginError, match="pip install -e ."):
        rotor.load()


def _drop_keyframe(spec):
    spec.delete(spec.key("hover"))       # its act size would no longer fit


@pytest.mark.parametrize("edit, message", [
    (lambda spec: (setattr(spec.actuator("rotor1"), "dyntype", mujoco.mjtDyn.mjDYN_NONE), _drop_keyframe(spec)),
     'actuator 0: needs dyntype="filterexact"'),
    (lambda spec: spec.actuator("rotor2").gainprm.__setitem__(2, 0.5), "actuator 1: gainprm must be (ct > 0, Jm >= 0, spin"),
    (lambda spec: setattr(spec.option, "disableflags", spec.option.disableflags
                          | int(mujoco.mjtDisableBit.mjDSBL_SPRING) | int(mujoco.mjtDisableBit.mjDSBL_DAMPER)),
     "gyroscopic torque (18)"),
])
def test_plugin_rejects_a_model_it_cannot_drive(edit, message):
    from quad_mj.sim import rotor
    spec = build_spec()
    edit(spec)
    with pytest.raises(ValueError, match="quad_mj.rotor refused the model") as info:
        rotor.compile_spec(spec)
    assert message in str(info.value)


def test_asymmetric_motor_lag_follows_its_own_time_constants():
    """dynprm[1] > 0: a rotor slowing down follows (30) with that time constant, exactly; speeding
    up still follows dynprm[0]. Per drone, through mujoco.batch's per-simulation fields."""
    sim = BatchSimulator(num_drones=2)
    sim.batch.expand("actuator_dynprm")[1, :, 1] = 0.2
    t = np.arange(1, 41) * H
    for w0, w1 in ((8000.0, 2000.0), (2000.0, 8000.0)):
        sim.reset(rotor_rpm=[w0] * 4)
        sim.apply_rotor_command(np.full((2, 4), w1))
        rpm = sim.advance(40).rotor_rpm[:, :, 0]
        np.testing.assert_allclose(rpm[0], w1 + (w0 - w1) * np.exp(-t / 0.076), rtol=1e-10)
        slow = 0.2 if w1 < w0 else 0.076
        np.testing.assert_allclose(rpm[1], w1 + (w0 - w1) * np.exp(-t / slow), rtol=1e-10)
