"""Airframe (Table I), the allocation matrix M of (27), and the MJCF built from the airframe.

Expected values are written out by hand from the paper's Table I and the geometry, never read
back from the code under test.
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from quad_mj.sim.airframe import Airframe
from quad_mj.sim.model import asset_path, build_model

CT, CQ, D = 1.4865e-7, 2.9250e-9, 0.2223
L = D / math.sqrt(2.0)          # x/y offset of a rotor in the 'x' layout


def test_table1_defaults():
    af = Airframe()
    assert af.mass == 1.0230
    assert af.arm_length == 0.2223
    assert af.inertia == (0.0095, 0.0095, 0.0186)
    assert af.rotor_inertia == 3.7882e-6
    assert af.motor_time_constant == 0.0760
    assert af.ct == 1.4865e-7
    assert af.cq == 2.9250e-9
    assert (af.rpm_min, af.rpm_max) == (1500.0, 9000.0)
    assert af.g == 9.810
    assert af.layout == "x"
    assert tuple(af.spin_directions) == (1.0, -1.0, 1.0, -1.0)


def test_hover_rpm_by_hand():
    af = Airframe()
    # sqrt(1.023 * 9.81 / (4 * 1.4865e-7)) = sqrt(16,877,956) = 4108.28 RPM
    assert af.hover_rpm == pytest.approx(math.sqrt(1.023 * 9.81 / (4 * 1.4865e-7)), rel=1e-14)
    assert af.hover_rpm == pytest.approx(4108.28, abs=0.01)
    assert af.hover_thrust == pytest.approx(1.023 * 9.81)
    assert af.thrust_min == pytest.approx(0.3344625, rel=1e-12)    # 1.4865e-7 * 1500^2
    assert af.thrust_max == pytest.approx(12.04065, rel=1e-12)     # 1.4865e-7 * 9000^2


def test_allocation_matrix_x_layout_by_hand():
    # Rotors 1 (+L, +L), 2 (-L, +L), 3 (-L, -L), 4 (+L, -L); Mx = y F, My = -x F,
    # yaw reaction -s_i cq w^2 with s = (+1, -1, +1, -1).
    expected = np.array([
        [CT, CT, CT, CT],
        [CT * L, CT * L, -CT * L, -CT * L],
        [-CT * L, CT * L, CT * L, -CT * L],
        [-CQ, CQ, -CQ, CQ],
    ])
    M = Airframe().allocation_matrix
    assert M.shape == (4, 4)
    np.testing.assert_allclose(M, expected, rtol=1e-12, atol=1e-24)
    assert CT * L == pytest.approx(2.33662e-8, rel=1e-5)   # a number to look at


def test_allocation_matrix_plus_layout_by_hand():
    # Rotors 1 front (+d, 0), 2 left (0, +d), 3 rear (-d, 0), 4 right (0, -d).
    expected = np.array([
        [CT, CT, CT, CT],
        [0.0, CT * D, 0.0, -CT * D],
        [-CT * D, 0.0, CT * D, 0.0],
        [-CQ, CQ, -CQ, CQ],
    ])
    M = Airframe(layout="+").allocation_matrix
    np.testing.assert_allclose(M, expected, rtol=1e-12, atol=1e-20)


def test_rotor_positions_x_layout():
    pos = Airframe().rotor_positions
    expected = np.array([[L, L, 0], [-L, L, 0], [-L, -L, 0], [L, -L, 0]])
    np.testing.assert_allclose(pos, expected, rtol=0, atol=1e-15)


def test_allocation_pinv_inverts():
    af = Airframe()
    np.testing.assert_allclose(af.allocation_pinv @ af.allocation_matrix, np.eye(4), atol=1e-9)


@pytest.mark.parametrize("field, value", [
    ("mass", 0.0), ("mass", -1.0), ("mass", float("nan")),
    ("arm_length", 0.0), ("motor_time_constant", 0.0), ("motor_time_constant", -0.076),
    ("ct", 0.0), ("cq", -1e-9), ("rotor_inertia", 0.0),
])
def test_non_positive_scalars_raise_naming_field(field, value):
    with pytest.raises(ValueError, match=field):
        Airframe(**{field: value})


@pytest.mark.parametrize("inertia", [(0.0, 0.0095, 0.0186), (0.0095, -0.0095, 0.0186),
                                     (0.0095, 0.0095), (0.001, 0.001, 0.1)])
def test_bad_inertia_raises(inertia):
    with pytest.raises(ValueError, match="inertia"):
        Airframe(inertia=inertia)


def test_rpm_range_errors():
    with pytest.raises(ValueError, match="rpm_max"):
        Airframe(rpm_min=9000.0, rpm_max=9000.0)
    with pytest.raises(ValueError, match="rpm_max"):
        Airframe(rpm_min=5000.0, rpm_max=4000.0)
    with pytest.raises(ValueError, match="rpm_min"):
        Airframe(rpm_min=-1.0)


def test_hover_outside_range_raises():
    # hover at 4108 RPM: above rpm_max=4000, below rpm_min=4500
    with pytest.raises(ValueError, match="hover"):
        Airframe(rpm_max=4000.0)
    with pytest.raises(ValueError, match="hover"):
        Airframe(rpm_min=4500.0)
    with pytest.raises(ValueError, match="hover"):
        Airframe(mass=10.0)          # needs 12,846 RPM


def test_bad_layout_raises():
    with pytest.raises(ValueError, match="layout"):
        Airframe(layout="h")


def test_replace_builds_a_different_model():
    af = dataclasses.replace(Airframe(), mass=1.5, inertia=(0.01, 0.012, 0.02), arm_length=0.3,
                             motor_time_constant=0.05, ct=2.0e-7, cq=4.0e-9, rpm_min=1000.0,
                             rpm_max=10000.0)
    assert af != Airframe()
    assert af.mass == 1.5 and Airframe().mass == 1.0230
    m = build_model(af)
    body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "quad")
    assert m.body_mass[body] == pytest.approx(1.5)
    np.testing.assert_allclose(m.body_inertia[body], [0.01, 0.012, 0.02], rtol=1e-12)
    l = 0.3 / math.sqrt(2.0)
    for i, (sx, sy) in enumerate([(1, 1), (-1, 1), (-1, -1), (1, -1)]):
        site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"rotor{i + 1}")
        np.testing.assert_allclose(m.site_pos[site], [sx * l, sy * l, 0.0], atol=1e-12)
        assert np.linalg.norm(m.site_pos[site]) == pytest.approx(0.3)
    np.testing.assert_allclose(m.actuator_dynprm[:, 0], 0.05)
    # gear: thrust along +z plus the drag reaction -s_i cq/ct about z
    yaw = 4.0e-9 / 2.0e-7
    np.testing.assert_allclose(m.actuator_gear, [[0, 0, 1, 0, 0, -yaw], [0, 0, 1, 0, 0, yaw],
                                                 [0, 0, 1, 0, 0, -yaw], [0, 0, 1, 0, 0, yaw]],
                               rtol=1e-12)
    np.testing.assert_allclose(m.actuator_ctrlrange, [[1000.0, 10000.0]] * 4, rtol=1e-12)
    # the rotor plugin's parameters: gainprm = (ct, Jm, spin)
    np.testing.assert_allclose(m.actuator_gainprm[:, :3], [[2.0e-7, af.rotor_inertia, s] for s in (1, -1, 1, -1)])
    np.testing.assert_allclose(m.key_act[0], [math.sqrt(1.5 * 9.81 / (4 * 2.0e-7))] * 4, rtol=1e-12)
    thrust = build_model(af, motor_model="thrust")        # the activation is the thrust instead
    np.testing.assert_allclose(thrust.actuator_ctrlrange, [[2.0e-7 * 1000.0**2, 2.0e-7 * 10000.0**2]] * 4,
                               rtol=1e-12)
    np.testing.assert_allclose(thrust.key_act[0], [1.5 * 9.81 / 4] * 4, rtol=1e-12)
    np.testing.assert_allclose(m.opt.gravity, [0, 0, -9.81])


def test_plus_layout_model_sites():
    m = build_model(Airframe(layout="+"))
    expected = [(D, 0), (0, D), (-D, 0), (0, -D)]
    for i, (x, y) in enumerate(expected):
        site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"rotor{i + 1}")
        np.testing.assert_allclose(m.site_pos[site], [x, y, 0.0], atol=1e-12)


def test_default_gear_and_ctrlrange_by_hand():
    m = build_model(Airframe())
    yaw = 2.9250e-9 / 1.4865e-7          # 0.019677... m
    assert yaw == pytest.approx(0.0196771, rel=1e-5)
    np.testing.assert_allclose(m.actuator_gear[:, 5], [-yaw, yaw, -yaw, yaw], rtol=1e-12)
    np.testing.assert_allclose(m.actuator_gear[:, :5], [[0, 0, 1, 0, 0]] * 4)
    np.testing.assert_allclose(m.actuator_ctrlrange, [[1500.0, 9000.0]] * 4, rtol=1e-12)
    np.testing.assert_allclose(m.actuator_dynprm[:, 0], 0.076)
    assert all(m.actuator_dyntype == mujoco.mjtDyn.mjDYN_FILTEREXACT)
    np.testing.assert_allclose(m.actuator_gainprm[:, :3], [[1.4865e-7, 3.7882e-6, s] for s in (1, -1, 1, -1)])
    assert all(m.actuator_plugin == 0) and m.nplugin == 1    # the quad_mj.rotor plugin instance drives all four
    np.testing.assert_allclose(m.key_act[0], math.sqrt(1.023 * 9.81 / (4 * 1.4865e-7)), rtol=1e-12)


def test_template_as_is_equals_default_build():
    """The readable XML, compiled unpatched, is the model of the default Airframe()."""
    t = mujoco.MjModel.from_xml_path(str(asset_path()))
    m = build_model(Airframe())
    for field in ("body_mass", "body_inertia", "body_ipos", "site_pos", "actuator_gear", "actuator_gainprm",
                  "actuator_dynprm", "actuator_ctrlrange", "actuator_plugin", "key_qpos", "key_act", "key_ctrl"):
        a, b = getattr(t, field), getattr(m, field)
        assert a.shape == b.shape, field
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15, err_msg=field)
    np.testing.assert_allclose(t.opt.gravity, m.opt.gravity)
    assert t.opt.timestep == m.opt.timestep == 0.005
    assert t.opt.integrator == m.opt.integrator
    assert (t.nbody, t.njnt, t.nu, t.na, t.nsite) == (m.nbody, m.njnt, m.nu, m.na, m.nsite)


def test_missing_template_raises(monkeypatch, tmp_path):
    missing = tmp_path / "nowhere" / "quadcopter.xml"
    monkeypatch.setenv("QUAD_MJ_MJCF", str(missing))
    with pytest.raises(FileNotFoundError, match="QUAD_MJ_MJCF") as info:
        build_model(Airframe())
    assert str(missing) in str(info.value)


def test_crazyflie_airframes_by_hand():
    from quad_mj.sim.airframe import AIRFRAMES, CRAZYFLIE, CRAZYFLIE_AIRFRAMES, CRAZYFLIE_FOERSTER, get_airframe
    assert set(AIRFRAMES) == {"table1", "crazyflie", "crazyflie_foerster"}
    assert set(CRAZYFLIE_AIRFRAMES) <= set(AIRFRAMES)
    assert get_airframe("crazyflie") is CRAZYFLIE and get_airframe("crazyflie_foerster") is CRAZYFLIE_FOERSTER
    # L2F's identification: hover where its thrust curve T(u) = 0.00352526 + 0.01437313 u + 0.09223048 u^2
    # carries a quarter of 30.6 g, at u = 0.8061 of the full command, 18,668 RPM.
    c0, c1, c2 = 0.00352526, 0.01437313, 0.09223048
    u_hover = (-c1 + math.sqrt(c1 ** 2 - 4 * c2 * (c0 - 0.0306 * 9.81 / 4))) / (2 * c2)
    assert u_hover == pytest.approx(0.8061, abs=1e-4)
    assert CRAZYFLIE.hover_rpm == pytest.approx(u_hover * 18668, rel=1e-4)
    assert CRAZYFLIE.cq / CRAZYFLIE.ct == pytest.approx(4.665e-3)
    assert (CRAZYFLIE.motor_time_constant, CRAZYFLIE.motor_time_constant_down) == (0.05545, 0.24939)
    assert CRAZYFLIE.arm_length == pytest.approx(0.028 * math.sqrt(2))
    for u in (0.7, 0.8, 0.9, 1.0):   # the quadratic stands in for L2F's curve within 5 % from u = 0.7 up
        assert CRAZYFLIE.ct * (u * 18668) ** 2 == pytest.approx(c0 + c1 * u + c2 * u * u, rel=0.05)
    # Foerster / cf2x: hover sqrt(0.027 * 9.81 / (4 * 3.16e-10)) = 14,476 RPM, thrust to weight 2.25
    assert CRAZYFLIE_FOERSTER.hover_rpm == pytest.approx(math.sqrt(0.027 * 9.81 / (4 * 3.16e-10)))
    assert CRAZYFLIE_FOERSTER.thrust_max * 4 / (0.027 * 9.81) == pytest.approx(2.25, rel=1e-3)
    for frame in (CRAZYFLIE, CRAZYFLIE_FOERSTER):   # M1 (front right, quad_mj's rotor 4) turns counter-clockwise
        assert frame.spin == (-1.0, 1.0, -1.0, 1.0)
    with pytest.raises(ValueError, match="unknown airframe 'mavic'"):
        get_airframe("mavic")


@pytest.mark.parametrize("name", ["crazyflie", "crazyflie_foerster"])
def test_a_crazyflie_task_asks_the_same_share_of_its_torque_and_the_baseline_flies_it(name):
    from quad_mj.sim.airframe import get_airframe
    from quad_mj.eval.control import CascadedController
    from quad_mj.eval.evaluation import fly
    from quad_mj.tasks.task import get_task
    frame = get_airframe(name)
    task = get_task("goal3d").for_airframe(frame)
    # The largest roll torque about hover by hand: the rotors' w^2 headroom min(w_max^2 - w_h^2, w_h^2 - w_min^2)
    # times ct on each of the four rotors, at the lever arm/sqrt(2) each.
    def roll_max(f):
        w2 = f.mass * f.g / (4 * f.ct)
        return f.ct * min(f.rpm_max ** 2 - w2, w2 - f.rpm_min ** 2) * 4 * f.arm_length / math.sqrt(2)
    assert task.tau_scale[0] / roll_max(frame) == pytest.approx(0.05 / roll_max(Airframe()), rel=1e-9)
    controller = CascadedController(task, airframe=frame)
    flights = fly(controller, task, 10, seed=2, airframe=frame)
    assert all(f["success"] and not f["crashed"] for f in flights)


def test_an_asymmetric_motor_lag_and_a_mirrored_spin_in_the_model():
    """Slowing down follows exp(-t / T_down), speeding up exp(-t / T_up), by hand; a rotor that turns
    clockwise reacts +z on the body."""
    from quad_mj.sim.airframe import CRAZYFLIE
    model = build_model(CRAZYFLIE)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    w0 = data.act[0]
    data.ctrl[:] = 0.0
    steps = 20
    for _ in range(steps):
        mujoco.mj_step(model, data)
    t = steps * model.opt.timestep
    np.testing.assert_allclose(data.act, w0 * math.exp(-t / 0.24939), rtol=1e-9)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    data.act[:] = 0.0
    data.ctrl[:] = CRAZYFLIE.rpm_max
    for _ in range(steps):
        mujoco.mj_step(model, data)
    np.testing.assert_allclose(data.act, CRAZYFLIE.rpm_max * (1 - math.exp(-t / 0.05545)), rtol=1e-9)
    # yaw gear: -s_i cq/ct; rotor 1 (front left) turns clockwise on a Crazyflie: +cq/ct
    np.testing.assert_allclose(np.asarray(model.actuator_gear)[:, 5],
                               np.array([1, -1, 1, -1]) * 4.665e-3, rtol=1e-9)
    with pytest.raises(ValueError, match="Airframe.spin"):
        Airframe(spin=(1, 1, -1, -1))
    with pytest.raises(ValueError, match="motor_time_constant_down"):
        Airframe(motor_time_constant_down=-0.1)
