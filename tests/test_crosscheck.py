"""``quad-mj crosscheck sim=l2f``: the adapter between quad_mj's policies and L2F's Crazyflie.

The mapping tests (state -> observation, rotor order, thrust inversion) and the refusals run
without the ``l2f`` package; the ones that fly L2F are marked ``l2f`` (deselected by default:
``pytest -m l2f tests/test_crosscheck.py``) and skip where the package is missing. Expected
values are worked out by hand from the geometry and L2F's crazyflie.h, not read back from the
code under test.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from quad_mj.cli import main
from quad_mj.envs.core import QuadTaskCore
from quad_mj.envs.periods import kinematics_now
from quad_mj.eval.crosscheck import (L2F_CRAZYFLIE, L2FAdapter, ObservationBuilder, SimulatorMissing, ThrustCurve,
                                     check_simulator, crazyflie_name, import_l2f, qpos_qvel, rotor_map, whole_steps)
from quad_mj.sim.airframe import AIRFRAMES, Airframe
from quad_mj.sim.model import CONTROL_PERIOD
from quad_mj.tasks.sim2real import NOMINAL, SensorModel
from quad_mj.tasks.task import get_task

CF = AIRFRAMES["crazyflie"]
C0, C1, C2 = 0.00352526, 0.01437313, 0.09223048      # crazyflie.h's thrust curve [N]
POLICY = Path(__file__).parent / "data" / "crazyflie_policy"


def cf_task(**changes):
    return get_task("goal3d").for_airframe(CF).with_options(**changes)


def quat_yaw_roll(yaw: float, roll: float) -> np.ndarray:
    """(w, x, y, z) of R = Rz(yaw) Rx(roll): qz * qx written out."""
    cz, sz, cr, sr = math.cos(yaw / 2), math.sin(yaw / 2), math.cos(roll / 2), math.sin(roll / 2)
    return np.array([cz * cr, cz * sr, sz * sr, sz * cr])


# ---- refusals (no l2f needed) -------------------------------------------------------------------

def test_an_unknown_simulator_names_the_known_ones(capsys):
    with pytest.raises(ValueError, match="known: l2f"):
        check_simulator("gazebo")
    assert main(["crosscheck", "policy=pid", "sim=gazebo"]) == 2
    assert "known: l2f" in capsys.readouterr().err


def test_a_missing_l2f_says_how_to_install_it(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "l2f", None)           # import l2f now raises ImportError
    with pytest.raises(SimulatorMissing) as err:
        import_l2f()
    assert 'pip install "quad_mj[l2f]"' in str(err.value) and "10 minutes" in str(err.value)
    assert isinstance(err.value, ImportError) and err.value.name == "l2f"
    assert main(["crosscheck", "policy=pid", "dt=0.005", f"out={tmp_path / 'x'}"]) == 2
    out = capsys.readouterr().err
    assert 'pip install "quad_mj[l2f]"' in out and "compiles from source" in out and "Traceback" not in out
    assert not (tmp_path / "x").exists()


def test_a_policy_of_another_airframe_is_refused_naming_it(tmp_path, capsys):
    for airframe in ("table1", Airframe()):
        with pytest.raises(ValueError, match="'table1' is not a Crazyflie"):
            crazyflie_name(airframe)
    with pytest.raises(ValueError, match="unnamed airframe"):
        crazyflie_name(dataclasses.replace(CF, mass=0.032))
    assert crazyflie_name(CF) == "crazyflie" and crazyflie_name("crazyflie_foerster") == "crazyflie_foerster"
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text("task: goal3d\nenv:\n  airframe: table1\n")
    assert main(["crosscheck", f"checkpoint={run}", f"out={tmp_path / 'out'}"]) == 2
    err = capsys.readouterr().err
    assert "'table1' is not a Crazyflie" in err and "crazyflie, crazyflie_foerster" in err


def test_a_decision_period_that_is_not_whole_steps_is_refused():
    assert whole_steps(0.05, 0.01, "the decision period") == 5
    assert whole_steps(0.005, 0.005, "the decision period") == 1
    with pytest.raises(ValueError, match=r"\(5 ms\) is not a whole number of L2F steps of 10 ms.*dt=0.005"):
        whole_steps(0.005, 0.01, "the policy's decision period")


# ---- the mapping (no l2f needed) ----------------------------------------------------------------

def test_rotors_are_matched_by_place_and_spin():
    # L2F 0 front-right, 1 rear-right, 2 rear-left, 3 front-left; quad_mj 1 FL, 2 RL, 3 RR, 4 FR
    assert rotor_map(CF) == (3, 2, 1, 0)
    assert rotor_map(AIRFRAMES["crazyflie_foerster"]) == (3, 2, 1, 0)
    with pytest.raises(ValueError, match="turn opposite ways"):   # Table I's spin is the mirror image
        rotor_map(dataclasses.replace(CF, spin=(1.0, -1.0, 1.0, -1.0)))
    with pytest.raises(ValueError, match="x-layout"):
        rotor_map(dataclasses.replace(CF, layout="+"))


@pytest.mark.parametrize("channel, faster", [
    (1, (2, 3)),      # +roll torque: the +y side, L2F's rear-left and front-left
    (2, (1, 2)),      # +pitch torque (nose down): the rear, L2F's rear-right and rear-left
    (3, (1, 3)),      # +yaw torque: the clockwise rotors (reaction +z), L2F's rear-right and front-left
])
def test_a_pure_torque_command_speeds_up_the_same_rotors_in_l2f(channel, faster):
    task = cf_task()
    adapter = L2FAdapter.for_airframe(CF)
    action = np.zeros(4)
    action[channel] = 0.5
    u = adapter.motor_command(task.mixer(CF)(action))
    slower = [j for j in range(4) if j not in faster]
    assert u[list(faster)].min() > u[slower].max()
    # L2F's own torque of that command (r x F + torque direction x 4.665e-3 F) is positive about the axis
    pos, tdir = np.array(L2F_CRAZYFLIE["rotor_positions"]), np.array(L2F_CRAZYFLIE["rotor_torque_directions"])
    thrust = C0 + C1 * u + C2 * u * u
    torque = sum(np.cross(pos[j], [0, 0, thrust[j]]) + tdir[j] * 4.665e-3 * thrust[j] for j in range(4))
    assert torque[channel - 1] > 0 and np.abs(np.delete(torque, channel - 1)).max() < 1e-3 * torque[channel - 1]


def test_thrust_inversion_round_trips_and_hover_is_l2fs():
    curve = ThrustCurve(C0, C1, C2)
    u = np.linspace(0.0, 1.0, 101)
    np.testing.assert_allclose(curve.command(C0 + C1 * u + C2 * u * u), u, atol=1e-12)
    assert curve.command(C0 / 2) == 0.0 and curve.command(0.2) == 1.0        # clipped to [0, 1]
    adapter = L2FAdapter.for_airframe(CF)
    hover = adapter.motor_command(np.full(4, CF.hover_rpm))
    # by hand: 4 (c0 + c1 u + c2 u^2) = 0.0306 * 9.81 -> u = 0.8061
    u_hover = (-C1 + math.sqrt(C1 * C1 - 4 * C2 * (C0 - 0.0306 * 9.81 / 4))) / (2 * C2)
    np.testing.assert_allclose(hover, u_hover, atol=1e-9)
    assert abs(u_hover - 0.806) < 1e-3
    # u -> thrust-equivalent speed -> u, in quad_mj's and L2F's rotor orders
    u4 = np.array([[0.8, 0.7, 0.6, 0.5]])
    w = adapter.rotor_rpm(u4)
    np.testing.assert_allclose(w[0, 0], math.sqrt((C0 + C1 * 0.5 + C2 * 0.25) / CF.ct))   # rotor 1 = L2F's 3
    np.testing.assert_allclose(adapter.motor_command(w), u4, atol=1e-12)
    np.testing.assert_allclose(adapter.l2f_action([0.0, 0.5, 1.0]), [-1.0, 0.0, 1.0])


def l2f_state_by_hand():
    """A yawed and rolled L2F state and its observation (goal at the origin) worked out by hand."""
    yaw, roll = 0.5, 0.3
    state = {"position": np.array([0.2, -0.1, 0.4]), "orientation": quat_yaw_roll(yaw, roll),
             "linear_velocity": np.array([1.0, 0.0, 0.5]), "angular_velocity": np.array([0.1, -0.2, 0.3]),
             "rpm": np.array([0.8, 0.7, 0.6, 0.5])}
    # v_b = Rx(-roll) Rz(-yaw) v
    body_v = [math.cos(yaw), -math.sin(yaw) * math.cos(roll) + 0.5 * math.sin(roll),
              math.sin(yaw) * math.sin(roll) + 0.5 * math.cos(roll)]
    w = [math.sqrt((C0 + C1 * u + C2 * u * u) / CF.ct) for u in (0.5, 0.6, 0.7, 0.8)]   # rotors 1-4
    expected = np.concatenate([[0.2, -0.1, 0.4], [roll, 0.0, yaw], body_v, [0.1, -0.2, 0.3], np.zeros(4),
                               np.array(w) / CF.hover_rpm - 1.0])
    return state, expected


def adapter_observation(task, state):
    adapter = L2FAdapter.for_airframe(CF)
    qpos, qvel = qpos_qvel(state["position"][None], state["orientation"][None], state["linear_velocity"][None],
                           state["angular_velocity"][None])
    kin = kinematics_now(qpos, qvel, np.zeros((1, 3)))
    return ObservationBuilder(task, 1, CF.hover_rpm, 0, kin).observe(kin, adapter.rotor_rpm(state["rpm"][None]))[0]


def test_an_l2f_state_maps_to_the_observation_by_hand():
    task = cf_task(rotor_speed_observation=True)
    state, expected = l2f_state_by_hand()
    assert task.observation_layout.names == ("position_error", "euler", "body_velocity", "body_rates",
                                             "previous_action", "rotor_speed")
    np.testing.assert_allclose(adapter_observation(task, state), expected, atol=2e-7)


def test_the_memory_and_latency_follow_quad_mjs_env_core():
    """Decision by decision, the builder's observation (previous action, earlier actions, error
    integral, a two-period sensor latency) equals the env core's from the same kinematics."""
    latent = dataclasses.replace(NOMINAL, sensors=SensorModel(latency=2))
    task = cf_task(rotor_speed_observation=True, action_history=2, error_integral=0.5, error_integral_radius=3.0,
                   position_error_clip=1.0, action_repeat=3, sim2real=latent)
    core = QuadTaskCore(task, 3, airframe=CF, seed=4)
    obs = core.reset()
    builder = ObservationBuilder(task, 3, CF.hover_rpm, 2, kinematics_now(core.sim.qpos, core.sim.qvel, core.goal))
    kin = kinematics_now(core.sim.qpos, core.sim.qvel, core.goal)
    np.testing.assert_allclose(builder.observe(kin, core.sim.rotor_rpm), obs, atol=1e-6)
    mixer = task.mixer(CF)
    rng = np.random.default_rng(0)
    for _ in range(4):
        action = rng.uniform(-0.3, 0.3, (3, 4))
        obs = core.step(action)[0]
        builder.act(mixer.command(action)[0])
        measured = builder.measure(core.outcome.period_kinematics)
        builder.integrate(measured, task.action_repeat * CONTROL_PERIOD)
        np.testing.assert_allclose(builder.observe(measured, core.sim.rotor_rpm), obs, atol=1e-6)
    assert np.abs(builder.error_integral).max() > 0 and np.abs(builder.action_history).max() > 0


# ---- in L2F -------------------------------------------------------------------------------------

@pytest.fixture
def l2f_sim():
    pytest.importorskip("l2f")
    from quad_mj.eval.crosscheck import L2FSimulator

    return L2FSimulator(1, seed=0, dt=0.005)


def hover_state(sim, **parts):
    sim.sample()
    hover = L2FAdapter.for_airframe(CF, sim.parameters()).motor_command(np.full(4, CF.hover_rpm))
    state = {"position": [0, 0, 0], "orientation": [1, 0, 0, 0], "linear_velocity": [0, 0, 0],
             "angular_velocity": [0, 0, 0], "rpm": hover, **parts}
    sim.set(0, **state)
    return L2FAdapter.l2f_action(hover)[None]


@pytest.mark.l2f
def test_l2fs_parameters_are_the_ones_the_adapter_assumes(l2f_sim):
    p = l2f_sim.parameters()
    assert p["integration"]["dt"] == pytest.approx(0.005) and p["dynamics"]["mass"] == pytest.approx(0.0306)
    assert p["dynamics"]["action_limit"] == {"min": 0.0, "max": 1.0}
    adapter = L2FAdapter.for_airframe(CF, p)
    assert adapter.curve == ThrustCurve(C0, C1, C2) and adapter.rotors == (3, 2, 1, 0)


@pytest.mark.l2f
def test_an_l2f_state_is_read_as_set_and_observed_by_hand(l2f_sim):
    state, expected = l2f_state_by_hand()
    l2f_sim.set(0, **state)
    read = {k: v[0] for k, v in l2f_sim.read().items()}
    for key in state:
        np.testing.assert_allclose(read[key], state[key], atol=1e-7)      # float32 in L2F
    np.testing.assert_allclose(adapter_observation(cf_task(rotor_speed_observation=True), read), expected, atol=2e-6)


@pytest.mark.l2f
def test_l2fs_frames_are_quad_mjs(l2f_sim):
    """Hover command: the weight is held; the angular velocity is the body's (yawed 90 deg, a body
    roll rate rolls the drone); the linear velocity is the world's; the quaternion is (w, x, y, z)
    body to world (rolled, the thrust pushes toward -y)."""
    yaw90 = quat_yaw_roll(math.pi / 2, 0.0)
    action = hover_state(l2f_sim, orientation=yaw90, angular_velocity=[1.0, 0, 0], linear_velocity=[1.0, 0, 0])
    for _ in range(20):                                  # 0.1 s
        l2f_sim.step(action)
    s = {k: v[0] for k, v in l2f_sim.read().items()}
    qpos, qvel = qpos_qvel(s["position"], s["orientation"], s["linear_velocity"], s["angular_velocity"])
    kin = kinematics_now(qpos[None], qvel[None], np.zeros((1, 3)))[0]
    assert kin[3] == pytest.approx(0.1, abs=5e-3) and abs(kin[4]) < 5e-3      # rolled, not pitched
    assert s["position"][0] == pytest.approx(0.1, abs=3e-3) and abs(s["position"][1]) < 1e-3   # world x
    action = hover_state(l2f_sim, orientation=quat_yaw_roll(0.0, 0.2))
    for _ in range(20):
        l2f_sim.step(action)
    s = {k: v[0] for k, v in l2f_sim.read().items()}
    # a_y = -sin(0.2) g / cos(0.2)... to first order -g sin(0.2): -0.19 m/s after 0.1 s
    assert s["linear_velocity"][1] == pytest.approx(-9.81 * math.sin(0.2) * 0.1, rel=0.05)
    action = hover_state(l2f_sim)
    for _ in range(200):
        l2f_sim.step(action)
    assert abs(l2f_sim.read()["position"][0, 2]) < 2e-3                   # hover holds for 1 s


@pytest.mark.l2f
def test_a_pure_roll_command_rolls_both_simulators_the_same_way(l2f_sim):
    task = cf_task()
    action = np.array([[0.0, 0.3, 0.0, 0.0]])
    adapter = L2FAdapter.for_airframe(CF, l2f_sim.parameters())
    hover_state(l2f_sim)
    command = adapter.l2f_action(adapter.motor_command(task.mixer(CF)(action)))
    for _ in range(4):
        l2f_sim.step(command)
    rates_l2f = l2f_sim.read()["angular_velocity"][0]
    core = QuadTaskCore(task, 1, airframe=CF, seed=0)
    core.reset()
    core.sim.reset([0], position=[0, 0, 0])
    core.step(action, periods=4)
    rates_mj = core.sim.qvel[0, 3:6]
    assert rates_l2f[0] > 0.01 and rates_mj[0] > 0.01
    assert abs(rates_l2f[1]) < 0.1 * rates_l2f[0] and abs(rates_mj[1]) < 0.1 * rates_mj[0]


@pytest.mark.l2f
def test_a_short_closed_loop_flight_writes_evals_metrics(tmp_path):
    pytest.importorskip("l2f")
    from quad_mj.eval.crosscheck import crosscheck
    from quad_mj.eval.evaluation import evaluate, make_policy

    task = cf_task()
    policy, reset = make_policy("pid", task, CF)
    result = crosscheck(policy, task, "crazyflie", 3, out=tmp_path, horizon=6.0, dt=0.005, start_motors="hover",
                        reset_policy=reset, seed=1)
    agg = result["aggregate"]
    assert agg["num_episodes"] == 3 and agg["crash_rate"] == 0.0 and agg["success_rate"] == 1.0
    assert agg["final_error_median"] < 0.1
    assert result["quad_mj"]["aggregate"]["success_rate"] == 1.0 and result["quad_mj"]["same_outcome_rate"] == 1.0
    eval_keys = set(evaluate(policy, task, 1, horizon=0.1, airframe=CF, reset_policy=reset)["aggregate"])
    assert eval_keys <= set(agg)
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert set(saved) == {"aggregate", "episodes", "crosscheck", "quad_mj"} and len(saved["episodes"]) == 3
    assert saved["crosscheck"]["steps_per_decision"] == 1 and saved["crosscheck"]["dt"] == pytest.approx(0.005)
    assert sorted(p.name for p in tmp_path.glob("*.rrd")) == ["flight_00.rrd", "flight_01.rrd", "flight_02.rrd"]
    assert len((tmp_path / "flights.csv").read_text().splitlines()) == 4
    f = result["flights"][0]
    assert f["time"][1] == pytest.approx(0.005) and len(f["time"]) == 1201 and np.isnan(f["action"][0]).all()
    assert f["start"]["rpm"] == pytest.approx([f["start"]["rpm"][0]] * 4)          # start_motors=hover


@pytest.mark.l2f
def test_the_command_flies_a_checkpoint_in_l2f(tmp_path, capsys):
    pytest.importorskip("l2f")
    if not (POLICY / "config.yaml").is_file():
        pytest.skip("no Crazyflie policy in tests/data/crazyflie_policy")
    out = tmp_path / "cc"
    assert main(["crosscheck", f"checkpoint={POLICY}", "episodes=2", "horizon=1", f"out={out}"]) == 0
    text = capsys.readouterr().out
    assert "| Success rate" in text and "quad_mj, same starts" in text and f"wrote {out / 'metrics.json'}" in text
    saved = json.loads((out / "metrics.json").read_text())
    # 10 ms decisions, 5 ms of sensor latency: L2F's step falls back from 10 ms to 5 ms
    assert saved["crosscheck"]["steps_per_decision"] == 2 and saved["crosscheck"]["dt"] == 0.005
    assert saved["crosscheck"]["airframe"] == "crazyflie"
    assert len(list(out.glob("flight_*.rrd"))) == 2
    assert main(["crosscheck", f"checkpoint={POLICY}", "airframe=crazyflie"]) == 2          # a run keeps its own
    assert "apply to built-in policies" in capsys.readouterr().err
