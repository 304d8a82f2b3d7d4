"""The motor model ``command`` (env.motor_model=command): the lag on a Crazyflie's normalized motor
command u and its identified thrust curve T(u) = c0 + c1 u + c2 u^2, as L2F models the motors.

Held against hand computations from L2F's published numbers (written out here, not read from the
package): the exact first-order lag of u with its rising and falling time constants, the curve's
thrust, the body's vertical acceleration and its roll acceleration from the rotors' lever arms;
plant draws that scale c_t scale the curve; the config and the airframes refuse what cannot fly."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from quad_mj.rl.config import load_config, validate
from quad_mj.sim.airframe import AIRFRAMES, CRAZYFLIE_L2F, Airframe, ThrustCurve
from quad_mj.sim.model import MOTOR_MODELS, act_from_rpm, build_model, rotor_rpm_from_act
from quad_mj.sim.physics import BatchSimulator
from quad_mj.tasks.sim2real import PlantRandomization, plant_draw_fields, toward_nominal

# L2F's Crazyflie (rl_tools/rl/environments/l2f/parameters/dynamics/crazyflie.h)
C0, C1, C2 = 0.00352526, 0.01437313, 0.09223048        # thrust [N] of the normalized command
TAU_UP, TAU_DOWN = 0.05545, 0.24939                      # motor time constants [s]
MASS, G = 0.0306, 9.81
JX = 9.4166e-6
HUB = 0.028                                              # rotor hubs at (+-28, +-28) mm
H = 0.001                                                # MuJoCo's step [s]


def thrust(u):
    return C0 + C1 * u + C2 * u * u


def test_the_crazyflie_carries_l2fs_curve_and_the_others_none():
    assert CRAZYFLIE_L2F.thrust_curve == ThrustCurve(C0, C1, C2)
    assert AIRFRAMES["crazyflie"].thrust_curve is not None
    assert AIRFRAMES["table1"].thrust_curve is None and AIRFRAMES["crazyflie_foerster"].thrust_curve is None
    assert "command" in MOTOR_MODELS
    u = np.linspace(0, 1, 11)
    np.testing.assert_allclose(CRAZYFLIE_L2F.thrust_curve.thrust(u), thrust(u), rtol=1e-15)
    np.testing.assert_allclose(CRAZYFLIE_L2F.thrust_curve.command(thrust(u)), u, atol=1e-12)


def test_the_speed_observed_is_the_one_of_the_same_thrust():
    af = CRAZYFLIE_L2F
    u = np.array([0.0, 0.25, 0.806, 1.0])
    w = rotor_rpm_from_act(u, af, "command")
    np.testing.assert_allclose(af.ct * w ** 2, thrust(u), rtol=1e-12)
    np.testing.assert_allclose(act_from_rpm(w, af, "command"), u, atol=1e-12)
    # hover: four rotors carry the weight
    u_hover = act_from_rpm(np.array(af.hover_rpm), af, "command")
    assert 4 * thrust(float(u_hover)) == pytest.approx(MASS * G, rel=1e-12)
    # beyond the curve's full thrust the command saturates at 1
    assert act_from_rpm(np.array(af.rpm_max), af, "command") == 1.0


@pytest.mark.parametrize("u0, u_cmd", [(0.1, 0.9), (0.9, 0.2)])
def test_the_lag_acts_on_u_exactly_and_the_thrust_lifts_the_body(u0, u_cmd):
    """Level, at rest, four equal rotors: u follows the exact lag (rising with 55 ms, falling with
    249 ms) and the body's vertical velocity is the sum of h (4 T(u_k) / m - g), with u_k the
    command after step k (the rotor acts on this step's updated state)."""
    model = build_model(CRAZYFLIE_L2F, timestep=H, motor_model="command")
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    data.qvel[:] = 0.0
    data.act[:] = u0
    data.ctrl[:] = u_cmd
    tau = TAU_UP if u_cmd > u0 else TAU_DOWN
    n = 50
    k = np.arange(1, n + 1)
    u = u_cmd + (u0 - u_cmd) * np.exp(-k * H / tau)
    vz = np.cumsum(H * (4 * thrust(u) / MASS - G))
    got_u, got_vz = [], []
    for _ in range(n):
        mujoco.mj_step(model, data)
        got_u.append(data.act[0])
        got_vz.append(data.qvel[2])
    np.testing.assert_allclose(got_u, u, rtol=1e-12)
    np.testing.assert_allclose(got_vz, vz, rtol=1e-9, atol=1e-12)
    assert np.abs(data.qvel[3:]).max() < 1e-12                 # equal rotors: no torque


def test_a_rotor_pair_rolls_the_body_by_its_curve_thrusts():
    """From rest, the left rotors (y = +28 mm) at u = 0.7 and the right ones at 0.3: after one
    step the roll rate is h * 2 * 0.028 (T(0.7) - T(0.3)) / Jx (no gyroscopic torque at rest)."""
    model = build_model(CRAZYFLIE_L2F, timestep=H, motor_model="command")
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    data.qvel[:] = 0.0
    left = CRAZYFLIE_L2F.rotor_positions[:, 1] > 0
    data.act[:] = data.ctrl[:] = np.where(left, 0.7, 0.3)
    mujoco.mj_step(model, data)
    want = H * 2 * HUB * (thrust(0.7) - thrust(0.3)) / JX
    assert data.qvel[3] == pytest.approx(want, rel=1e-9)
    assert abs(data.qvel[4]) < 1e-9 * abs(want)


def test_a_drawn_thrust_coefficient_scales_the_curve():
    """A plant draw of c_t (1 % more) makes 1 % more thrust at the same command, and the commands
    keep the nominal map (the controller does not know the draw)."""
    af = CRAZYFLIE_L2F
    sim = BatchSimulator(af, 2, motor_model="command")
    sim.reset(position=[[0, 0, 1], [0, 0, 1]])
    nominal = toward_nominal(PlantRandomization().sample(np.random.default_rng(0)), 0.0)   # every multiplier 1
    more = dict(nominal, ct=np.asarray(1.01))
    sim.set_plant([0, 1], [plant_draw_fields(af, nominal), plant_draw_fields(af, more)])
    sim.command_clamped(np.full((2, 4), af.hover_rpm))
    sim.advance(1)
    az = sim.qvel[:, 2] / 0.005
    assert az[0] == pytest.approx(0.0, abs=1e-9)
    assert az[1] == pytest.approx(0.01 * G, rel=1e-6)
    np.testing.assert_allclose(sim.act, act_from_rpm(np.array(af.hover_rpm), af, "command"), rtol=1e-12)


def test_airframes_without_a_curve_and_bad_curves_are_refused():
    with pytest.raises(ValueError, match="thrust curve"):
        BatchSimulator(AIRFRAMES["table1"], 1, motor_model="command")
    with pytest.raises(ValueError, match="motor_model must be one of rpm, thrust, command"):
        BatchSimulator(CRAZYFLIE_L2F, 1, motor_model="voltage")
    with pytest.raises(ValueError, match="c2 > 0"):
        Airframe(thrust_curve=(0.0, 0.1, -0.1))
    with pytest.raises(ValueError, match="Airframe.thrust_curve"):
        Airframe(thrust_curve=(0.0, 0.1))
    assert Airframe(thrust_curve=(0.0, 0.1, 0.2)).thrust_curve == ThrustCurve(0.0, 0.1, 0.2)


def test_the_config_names_env_motor_model():
    ok = load_config(["task=goal3d", "env.airframe=crazyflie", "env.motor_model=command"])
    validate(ok)
    with pytest.raises(ValueError, match=r"env\.motor_model.*thrust curve"):
        validate(load_config(["task=goal3d", "env.motor_model=command"]))
    with pytest.raises(ValueError, match=r"env\.motor_model.*one of rpm, thrust, command"):
        validate(load_config(["task=goal3d", "env.airframe=crazyflie", "env.motor_model=pwm"]))


@pytest.mark.l2f
def test_the_command_model_replays_l2fs_motors_and_rates():
    """Open loop from one of L2F's own starts (motors drawn unequal) and 40 random motor commands
    held 5 ms each: in L2F and in quad_mj's command model the motor states agree to 1e-6; without
    the gyroscopic term (which L2F lacks) the body rates agree within 5 % of their change over the
    0.2 s (what is left is the integrators: RK4 against MuJoCo's Euler with the rotor acting on the
    step's updated state). With the gyroscopic term they are further apart, and the rotor-speed
    lag (motor_model=rpm) further still."""
    from quad_mj.eval.crosscheck import L2FAdapter, L2FSimulator, euler_zyx

    sim = L2FSimulator(1, seed=0, dt=0.005)
    dyn = sim.parameters()["dynamics"]
    # the airframe rounds L2F's time constants (0.055455 s, 0.249394 s) to 0.05545 s and 0.24939 s
    # (1e-4 relative); flown here with L2F's own digits, so that what is compared is the model
    af = dataclasses.replace(CRAZYFLIE_L2F, motor_time_constant=dyn["rotor_time_constants_rising"][0],
                             motor_time_constant_down=dyn["rotor_time_constants_falling"][0])
    for _ in range(25):
        sim.sample()                         # the 25th start of the sampler
    start = sim.read()
    adapter = L2FAdapter.for_airframe(af, sim.parameters())
    rng = np.random.default_rng(0)
    commands = rng.uniform(0.3, 1.0, (40, 4))           # u per L2F rotor, held 5 ms each
    l2f_rates, l2f_u = [start["angular_velocity"][0]], [start["rpm"][0]]
    for u in commands:
        sim.step(adapter.l2f_action(u[None]))
        s = sim.read()
        l2f_rates.append(s["angular_velocity"][0])
        l2f_u.append(s["rpm"][0])
    l2f_rates, l2f_u = np.array(l2f_rates), np.array(l2f_u)
    q = start["orientation"][0]
    euler = euler_zyx(q[None])[0]
    ours = {}
    for motor_model, plant in (("command", dataclasses.replace(af, rotor_inertia=1e-30)), ("command+gyro", af),
                               ("rpm", af)):
        qm = BatchSimulator(plant, 1, motor_model=motor_model.split("+")[0])
        qm.reset([0], position=start["position"][0], euler=euler, velocity=start["linear_velocity"][0],
                 body_rates=start["angular_velocity"][0], rotor_rpm=adapter.rotor_rpm(start["rpm"])[0])
        rates, us = [start["angular_velocity"][0]], [start["rpm"][0]]
        for u in commands:
            rpm = np.empty(4)
            rpm[list(adapter.rotors)] = np.sqrt(thrust(u) / af.ct)
            qm.command_clamped(rpm[None])
            qm.advance(1)
            rates.append(qm.qvel[0, 3:6].copy())
            us.append(adapter.motor_command(qm.rotor_rpm)[0])
        ours[motor_model] = np.array(rates), np.array(us)
    rates, us = ours["command"]
    np.testing.assert_allclose(us, l2f_u, atol=1e-6)
    change = np.abs(l2f_rates - l2f_rates[0]).max()
    assert change > 2.0                                      # the start's unequal motors spin it up
    off = np.abs(rates - l2f_rates).max()
    gyro_off = np.abs(ours["command+gyro"][0] - l2f_rates).max()
    rpm_off = np.abs(ours["rpm"][0] - l2f_rates).max()
    assert off < 0.05 * change, f"body rates off by {off:.3f} rad/s of a {change:.2f} rad/s change"
    assert rpm_off > gyro_off > off


TINY = ["algo=ppo", "task=goal3d", "env.airframe=crazyflie", "env.motor_model=command", "env.num_envs=4",
        "env.horizon=0.25", "env.rotor_speed_observation=true", "network.hidden_sizes=[16]", "algo.steps_per_env=16",
        "algo.epochs=1", "algo.minibatch_size=64", "collector.frames_per_batch=64", "collector.init_random_frames=64",
        "eval.every_episodes=8", "eval.rollouts=2", "eval.record=false", "logger.tensorboard=false",
        "train.progress=false", "train.max_minutes=null", "train.stop_on_success=false", "train.episodes=8",
        "train.quiet=true"]


def test_quad_mj_eval_flies_a_command_run_on_its_own_motor_model(tmp_path, capsys):
    """``quad-mj eval checkpoint=RUN`` flies the plant the run trained on: a run of
    env.motor_model=command is evaluated on the command model (the same flights as
    :func:`quad_mj.eval.evaluation.fly` with it, not as with the rotor-speed lag), and a plant
    without a thrust curve is refused, naming it."""
    import json

    from quad_mj.cli import main
    from quad_mj.eval.evaluation import fly
    from quad_mj.rl.checkpoint import load_policy, run_task
    from quad_mj.rl.train import train

    run = tmp_path / "run"
    train(load_config(TINY + [f"out={run}"]))
    assert main(["eval", f"checkpoint={run}", "episodes=3", "record=false", f"out={tmp_path / 'eval'}"]) == 0
    got = [e["final_error"] for e in json.loads((tmp_path / "eval" / "metrics.json").read_text())["episodes"]]
    task, policy = run_task(run), load_policy(run)
    want = {m: [float(np.linalg.norm(f["position"][-1] - f["goal"])) for f in
                fly(policy, task, 3, airframe=CRAZYFLIE_L2F, motor_model=m)] for m in ("command", "rpm")}
    np.testing.assert_allclose(got, want["command"], rtol=1e-9)
    assert np.abs(np.array(want["rpm"]) - want["command"]).max() > 1e-6
    capsys.readouterr()
    assert main(["eval", f"checkpoint={run}", "airframe=crazyflie_foerster", "episodes=1", "record=false",
                 f"out={tmp_path / 'x'}"]) == 2
    assert "crazyflie_foerster has no identified thrust curve" in capsys.readouterr().err
