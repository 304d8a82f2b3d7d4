"""quad-mj export format=crazyflie, software in the loop: the generated firmware app compiled on
this host (gcc, -DQUAD_MJ_SIL, strict warnings) into a shared library and flown in closed loop
on a 1 ms MuJoCo model at the firmware's 1 kHz tick, against the torch policy flying the same
start on the same model, deciding at the same ticks (quad_mj.deploy.crazyflie_sil).

The trained policy is tests/data/crazyflie_policy/ (a Crazyflie PPO run); a tiny run trained here
(action history, error integral with its radius, rotor-speed observation) covers every part of
the observation the controller writes."""

from __future__ import annotations

import ctypes
import dataclasses
import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from quad_mj.deploy import crazyflie
from quad_mj.deploy.crazyflie import THRUST_MAX, export_crazyflie, motor_rotor_order
from quad_mj.deploy.crazyflie_sil import (SilController, compile_app, compiler, fly_firmware, fly_python,
                                          motor_actuators)
from quad_mj.deploy.export import export
from quad_mj.envs.core import QuadTaskCore
from quad_mj.envs.periods import kinematics_now
from quad_mj.rl.checkpoint import load_policy, run_airframe, run_task
from quad_mj.rl.config import load_config
from quad_mj.rl.train import train
from quad_mj.sim.airframe import CRAZYFLIE
from quad_mj.sim.model import build_model
from quad_mj.tasks.task import Bounds, FixedGoal, InitialStateSampler, integrate_error, observation

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler (gcc or cc): the SIL test compiles "
                                                           "the exported controller")

TRAINED = Path(__file__).parent / "data" / "crazyflie_policy"
TINY = ["algo=ppo", "task=goal3d", "env.airframe=crazyflie", "env.num_envs=4", "env.horizon=0.25",
        "env.rotor_speed_observation=true", "env.action_repeat=10", "env.position_error_clip=1.0",
        "env.action_history=2", "env.error_integral=0.5", "env.error_integral_radius=0.3",
        "network.hidden_sizes=[24,16]", "network.action_limit=[1,0.2,0.2,0.2]", "algo.steps_per_env=16",
        "algo.epochs=1", "algo.minibatch_size=64", "collector.frames_per_batch=64", "collector.init_random_frames=64",
        "eval.every_episodes=8", "eval.rollouts=2", "eval.record=false", "logger.tensorboard=false",
        "train.progress=false", "train.max_minutes=null", "train.stop_on_success=false", "train.episodes=8",
        "train.quiet=true"]
# A start and goal that no training or evaluation seed draws: 0.9 m apart, tilted, moving.
START = {"position": (0.5, -0.4, 0.7), "euler": (0.05, -0.08, 0.2), "velocity": (0.1, 0.0, -0.1),
         "body_rates": (0.1, -0.1, 0.05)}
GOAL = (0.0, 0.2, 1.0)
# The firmware's power distribution (controlModeForceTorque): the sign each motor M1..M4 takes for
# a positive roll, pitch and yaw torque.
FIRMWARE_SIGNS = {1: (-1, -1, 1, 1), 2: (-1, 1, 1, -1), 3: (-1, 1, -1, 1)}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("cf_tiny") / "run"
    train(load_config(TINY + [f"out={out}"]))
    return out


@pytest.fixture(scope="module")
def trained():
    if not (TRAINED / "config.yaml").is_file():
        pytest.skip(f"the trained Crazyflie policy {TRAINED} is missing")
    return TRAINED


def build(run, folder, **defines):
    app = export_crazyflie(run, folder / "app")
    lib = compile_app(app.folder, folder / "lib" / "app.so", defines=tuple(defines))
    return app, SilController(lib)


def test_the_app_has_the_firmware_layout_compiles_strictly_and_reports_its_memory(tiny, tmp_path):
    app = export_crazyflie(tiny, tmp_path / "app", goal="0,0,0.5")
    folder = app.folder
    for name in ("Makefile", "Kbuild", "app-config", "src/Kbuild", "src/quad_mj_policy.c", "src/quad_mj_policy.h",
                 "src/quad_mj_controller.c", "src/quad_mj_controller.h", "src/quad_mj_firmware.h", "README.md"):
        assert (folder / name).is_file(), name
    assert "CONFIG_CONTROLLER_OOT=y" in (folder / "app-config").read_text()
    assert "CRAZYFLIE_BASE ?=" in (folder / "Makefile").read_text()
    assert "quad_mj_controller.o" in (folder / "src/Kbuild").read_text()
    controller = (folder / "src/quad_mj_controller.c").read_text()
    for entry in ("void controllerOutOfTreeInit(void)", "bool controllerOutOfTreeTest(void)",
                  "const stabilizerStep_t stabilizerStep)", "controlModeForce", "attitudeQuaternion"):
        assert entry in controller, entry
    assert "state->attitude." not in controller              # the legacy pitch sign is not read
    header = (folder / "src/quad_mj_policy.h").read_text()
    assert "#define QUAD_MJ_GOAL_OFFSET {0.0f, 0.0f, 0.5f}" in header
    assert "#define QUAD_MJ_DECISION_TICKS 50u" in header       # action_repeat 10 x 5 ms at 1 kHz
    assert "#define QUAD_MJ_OBS_ERROR_INTEGRAL 28" in header and "#define QUAD_MJ_ACTION_HISTORY 2" in header
    compile_app(folder, tmp_path / "strict.so")                 # -Wall -Wextra -Werror -pedantic -Wconversion ...

    report = json.loads((folder / "quad_mj_export.json").read_text())
    assert report == json.loads(json.dumps(app.report))
    mem = report["memory"]
    # the flash count is the emitted arrays' floats: count them in the source
    source = (folder / "src/quad_mj_policy.c").read_text()
    floats = sum(len(re.findall(r"-?\d[\d.e+-]*f", body)) for body in
                 re.findall(r"static const float \w+(?:\[\d+\])+ = (\{.*?\});", source, re.S))
    assert mem["flash_const_bytes"] == 4 * floats + 4 * (len(report["channels"]) + 4)
    width = 24
    assert mem["ram_floats"]["layer buffers"] == 2 * width
    host = report["host_size"]
    if host is not None:                                        # gcc's own count of the objects
        assert host["text"] >= mem["flash_const_bytes"]
        assert abs(host["bss"] + host["data"] - mem["ram_static_bytes"]) <= 64
    assert 0 < mem["flash_fraction"] < 0.01 and 0 < mem["ram_fraction"] < 0.01
    assert f"{mem['flash_const_bytes']} B" in (folder / "README.md").read_text()


def test_motors_m1_to_m4_are_rotors_4_3_2_1_with_the_crazyflies_spin(tiny, tmp_path):
    assert motor_rotor_order(CRAZYFLIE) == (3, 2, 1, 0)
    # the SIL harness finds each motor's rotor in the MuJoCo model by its place, independently
    model = build_model(CRAZYFLIE)
    assert motor_actuators(model) == [3, 2, 1, 0]
    assert [model.actuator_gainprm[a, 2] for a in motor_actuators(model)] == [1.0, -1.0, 1.0, -1.0]
    # the trained mixer, through the app's motor table, moves the motors as the firmware's own
    # power distribution does for each torque axis (yaw: the propellers' spin)
    app, ctl = build(tiny, tmp_path)
    rpm = (ctypes.c_float * 4)()
    hover = (ctypes.c_float * 4)(0.0, 0.0, 0.0, 0.0)
    ctl.lib.quad_mj_action_to_rpm(hover, rpm)
    base = np.array(rpm)
    order = app.report["rotor_of_motor"]
    for axis, signs in FIRMWARE_SIGNS.items():
        action = [0.0] * 4
        action[axis] = 0.5
        ctl.lib.quad_mj_action_to_rpm((ctypes.c_float * 4)(*action), rpm)
        change = np.array(rpm)[order] - base[order]
        assert tuple(np.sign(change).astype(int)) == signs, (axis, change)


def test_the_controller_observes_as_the_environment_does(tiny, tmp_path):
    """Decision by decision the C observation equals quad_mj's environment's (QuadTaskCore, 5 ms
    model): error, Euler angles, body velocity and rates, previous action, the rotor speeds of
    the motor-lag model, the action history and the error integral with its radius."""
    _, ctl = build(tiny, tmp_path, QUAD_MJ_NO_GUARD=None)
    # starts within the error integral's radius (0.3 m) of the goal: the integral grows, then holds
    # once the untrained policy has flown away
    task = run_task(tiny).with_options(dwell_time=math.inf, bounds=Bounds(1e9, 1e9, 1e9), goal=FixedGoal((0.0, 0.0, 1.0)),
                                       initial_state=InitialStateSampler((0.0, 0.0, 1.0), (0.1, 0.1, 0.1), (0.1, 0.1, 0.1),
                                                                         (0.2, 0.2, 0.2), distribution="uniform"))
    airframe, policy = run_airframe(tiny), load_policy(tiny)
    core = QuadTaskCore(task, 1, airframe=airframe, seed=12345, time_limit=False)
    obs = core.reset()
    ctl.init()
    ctl.armed = True
    seen = []
    for decision in range(30):
        for tick in range(50):
            ctl.tick(core.sim.qpos[0], core.sim.qvel[0], 50 * decision + tick + 1, core.goal[0])
            if tick == 0:
                seen.append(ctl.observation(task.observation_dim))
                np.testing.assert_allclose(seen[-1], obs[0], atol=2e-5, rtol=1e-5,
                                           err_msg=f"decision {decision}: {list(task.observation_layout.names)}")
        action = policy(obs)
        np.testing.assert_allclose(ctl.action()[list(task.channels)], np.clip(action[0], -1, 1), atol=2e-5)
        core.decide(action)
        obs = core.end_observation()
    seen = np.array(seen)
    layout = task.observation_layout
    assert np.abs(seen[:, layout.slice("action_history")]).max() > 1e-3        # the memory was exercised
    integral = seen[:, layout.slice("error_integral")]
    far = np.linalg.norm(seen[1:, layout.slice("position_error")], axis=1) > 0.3
    assert np.abs(integral).max() > 1e-4 and far.any()
    assert (integral[1:][far] == integral[:-1][far]).all()     # held while the error is beyond the radius


def test_the_tiny_policy_flies_the_same_in_c_and_in_python(tiny, tmp_path):
    _, ctl = build(tiny, tmp_path, QUAD_MJ_NO_GUARD=None)
    task, airframe = run_task(tiny), run_airframe(tiny)
    fw = fly_firmware(ctl, airframe, START, GOAL, 2.0)
    py = fly_python(load_policy(tiny), task, airframe, START, GOAL, 2.0)
    assert (fw["modes"] == 2).all()                            # controlModeForce
    assert np.abs(fw["positions"] - py["positions"]).max() < 1e-3
    assert np.abs(fw["positions"][-1] - START["position"]).max() > 0.05        # it moved


def test_the_trained_policy_flies_the_same_in_c_and_in_python_and_reaches_the_goal(trained, tmp_path):
    app, ctl = build(trained, tmp_path)
    task, airframe, policy = run_task(trained), run_airframe(trained), load_policy(trained)
    ticks = app.report["decision_ticks"]
    fw = fly_firmware(ctl, airframe, START, GOAL, 5.0, decision_ticks=ticks, obs_dim=task.observation_dim)
    py = fly_python(policy, task, airframe, START, GOAL, 5.0)
    assert (fw["modes"] == 2).all() and ctl.trips == 0
    # every decision of the C flight: the observation the environment would show of that state
    # (memory from the C's own actions), the torch action on the C's observation, and the forces
    d = fw["decisions"]
    goal = np.asarray(GOAL)[None]
    previous, integral = np.zeros((1, 4)), None
    mixer = task.mixer(airframe)
    for i in range(len(d["action"])):
        kin = kinematics_now(d["qpos"][i][None], d["qvel"][i][None], goal)
        if task.error_integral:
            integral = np.zeros((1, 3)) if i == 0 else integrate_error(
                integral, kin[:, 0:3], ticks * 1e-3, task.error_integral, task.error_integral_radius)
        rotor = d["act"][i][None] if task.rotor_speed_observation else None
        want = observation(kin[:, 0:3], kin[:, 3:6], kin[:, 6:9], kin[:, 9:12], previous, rotor, airframe.hover_rpm,
                           task.position_error_clip, None, integral)
        np.testing.assert_allclose(d["observation"][i], want[0], atol=2e-5, rtol=1e-5, err_msg=f"decision {i}")
        action = policy(d["observation"][i][None])
        np.testing.assert_allclose(d["action"][i][list(task.channels)], np.clip(action[0], -1, 1), atol=2e-5)
        full, rpm = mixer.command(d["action"][i][list(task.channels)][None].astype(np.float64))
        force = airframe.ct * rpm[0][list(crazyflie.motor_rotor_order(airframe))] ** 2 / THRUST_MAX
        np.testing.assert_allclose(d["forces"][i], np.clip(force, 0, 1), rtol=1e-4, atol=1e-6)
        previous = full
    # the closed-loop traces: within 1 mm over the whole 5 s flight
    deviation = np.abs(fw["positions"] - py["positions"]).max()
    assert deviation < 1e-3, f"C and Python flights apart by {deviation:.2e} m"
    for name, flight in (("C", fw), ("Python", py)):
        error = np.linalg.norm(flight["positions"][-1] - GOAL)
        assert error < task.goal_radius, f"{name} flight ends {error:.3f} m from the goal"


def test_without_a_setpoint_the_app_flies_to_the_armed_position_plus_the_goal_offset(trained, tmp_path):
    _, ctl = build(trained, tmp_path)
    airframe = run_airframe(trained)
    offset = np.asarray(GOAL) - np.asarray(START["position"])
    with_setpoint = fly_firmware(ctl, airframe, START, GOAL, 2.0)["positions"]
    ctl.goal_offset[:] = offset.tolist()
    own_goal = fly_firmware(ctl, airframe, START, GOAL, 2.0, setpoint=False)["positions"]
    assert np.abs(own_goal - with_setpoint).max() < 1e-4


def test_disarmed_the_policy_is_logged_only_and_the_guard_disarms_it(tiny, tmp_path):
    _, ctl = build(tiny, tmp_path)
    def forces():
        return np.ctypeslib.as_array((ctypes.c_float * 4).in_dll(ctl.lib, "quadMjForce")).copy()
    level = np.array([0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    still = np.zeros(6)
    ctl.init()
    ctl.armed = False
    out, mode = ctl.tick(level, still, 1)
    assert (out == 0).all() and (forces() > 0).all()          # the SIL fallback's motors off; the policy logged
    ctl.armed = True
    out, mode = ctl.tick(level, still, 2)
    assert mode == 2 and np.allclose(out, forces()) and (out > 0).all()
    tilted = level.copy()
    tilted[3:7] = (math.cos(0.7), math.sin(0.7), 0.0, 0.0)     # roll 1.4 rad, beyond the task's 1.2 rad
    out, _ = ctl.tick(tilted, still, 3)
    assert not ctl.armed and ctl.trips == 1 and (out == 0).all()


def test_export_refuses_other_airframes_spins_formats_and_goals(tiny, tmp_path):
    other = tmp_path / "table1"
    shutil.copytree(tiny, other)
    cfg = yaml.safe_load((other / "config.yaml").read_text())
    cfg["env"]["airframe"] = "table1"
    (other / "config.yaml").write_text(yaml.safe_dump(cfg))
    with pytest.raises(ValueError, match=r"airframe 'table1' \(env.airframe\), not a Crazyflie.*env.airframe=crazyflie"):
        export(other, "crazyflie", tmp_path / "x")
    with pytest.raises(ValueError, match="format must be one of onnx, c, crazyflie"):
        export(tiny, "px4", tmp_path / "x")
    with pytest.raises(ValueError, match="goal='1,2': expected three numbers"):
        export_crazyflie(tiny, tmp_path / "x", goal="1,2")
    with pytest.raises(ValueError, match="format=c takes no options"):
        export(tiny, "c", tmp_path / "x.c", goal="0,0,1")


def test_export_refuses_a_policy_trained_with_the_other_propeller_spin(tiny, tmp_path, monkeypatch):
    mirrored = dataclasses.replace(CRAZYFLIE, spin=(1.0, -1.0, 1.0, -1.0))
    monkeypatch.setattr(crazyflie, "run_airframe", lambda run: mirrored)
    with pytest.raises(ValueError, match="yaw torque would be reversed.*Airframe.spin"):
        export_crazyflie(tiny, tmp_path / "x")


def test_the_cli_writes_the_app_and_prints_its_memory(tiny, tmp_path, capsys):
    from quad_mj.cli import main
    assert main(["export", "--help"]) == 0
    assert "crazyflie" in capsys.readouterr().out
    assert main(["export", f"checkpoint={tiny}", "format=crazyflie", f"out={tmp_path / 'app'}", "goal=0,0,0.5"]) == 0
    out = capsys.readouterr().out
    assert "flash" in out and "RAM" in out and (tmp_path / "app" / "src" / "quad_mj_controller.c").is_file()
    assert main(["export", f"checkpoint={tiny}", "format=crazyflie", "goal=0,0"]) != 0
    assert "goal" in capsys.readouterr().err


def test_a_torque_priority_run_exports_its_mixer(tmp_path):
    """A run trained with env.mixer_saturation=torque_priority: the app compiles with the strict
    flags and its Action2RPM keeps the torques the training mixer keeps when the rotors saturate."""
    out = tmp_path / "run"
    train(load_config(TINY + ["env.mixer_saturation=torque_priority", "env.torque_scale=[10,10,4]",
                              "env.alpha_thrust=0.8", f"out={out}"]))
    app = export_crazyflie(out, tmp_path / "app")
    compile_app(app.folder, tmp_path / "strict.so")              # -Wall -Wextra -Werror -pedantic -Wconversion ...
    ctl = SilController(compile_app(app.folder, tmp_path / "lib" / "app.so"))
    task, airframe = run_task(out), run_airframe(out)
    assert task.mixer_saturation == "torque_priority"
    mixer = task.mixer(airframe)
    full = np.random.default_rng(3).uniform(-1, 1, (300, 4))
    full[:, 0] = np.abs(full[:, 0])                             # more thrust than the rotors have, often
    want = mixer.rpm_from_full_action(full)
    clamped = task.with_options(mixer_saturation="clamp").mixer(airframe).rpm_from_full_action(full)
    assert np.mean(np.abs(want - clamped).max(1) > 100.0) > 0.2   # the two saturations differ on these
    rpm = (ctypes.c_float * 4)()
    got = np.empty_like(want)
    for i, a in enumerate(full.astype(np.float32)):
        ctl.lib.quad_mj_action_to_rpm((ctypes.c_float * 4)(*a), rpm)
        got[i] = np.array(rpm)
    np.testing.assert_allclose(got, want, rtol=2e-5, atol=0.5)


def test_a_command_model_run_observes_and_flies_as_its_environment(tmp_path):
    """A run trained with env.motor_model=command (the lag on the normalized motor command and
    L2F's thrust curve): the app compiles with the strict flags, its motor-lag estimate gives the
    rotor speeds the environment observes, decision by decision, and the C flight on the
    command-model plant equals the Python one within 1 mm."""
    out = tmp_path / "run"
    train(load_config(TINY + ["env.motor_model=command", f"out={out}"]))
    app = export_crazyflie(out, tmp_path / "app")
    assert app.report["motor_model"] == "command"
    header = (app.folder / "src" / "quad_mj_policy.h").read_text()
    assert re.search(r"#define QUAD_MJ_LAG_ON_COMMAND 1\b", header)
    compile_app(app.folder, tmp_path / "strict.so")
    ctl = SilController(compile_app(app.folder, tmp_path / "lib" / "app.so", defines=("QUAD_MJ_NO_GUARD",)))
    task, airframe, policy = run_task(out), run_airframe(out), load_policy(out)
    start = task.with_options(dwell_time=math.inf, bounds=Bounds(1e9, 1e9, 1e9))
    core = QuadTaskCore(start, 1, airframe=airframe, seed=12345, time_limit=False, motor_model="command")
    obs = core.reset()
    ctl.init()
    ctl.armed = True
    rotor = task.observation_layout.slice("rotor_speed")
    moved = 0.0
    for decision in range(20):
        for tick in range(50):
            ctl.tick(core.sim.qpos[0], core.sim.qvel[0], 50 * decision + tick + 1, core.goal[0])
            if tick == 0:
                np.testing.assert_allclose(ctl.observation(task.observation_dim), obs[0], atol=2e-5, rtol=1e-5,
                                           err_msg=f"decision {decision}: {list(task.observation_layout.names)}")
        moved = max(moved, float(np.abs(obs[0][rotor]).max()))
        core.decide(policy(obs))
        obs = core.end_observation()
    assert moved > 2e-3                 # the rotors left hover by 100 times the tolerance: the lag was exercised
    fw = fly_firmware(ctl, airframe, START, GOAL, 2.0, motor_model="command")
    py = fly_python(policy, task, airframe, START, GOAL, 2.0, motor_model="command")
    assert np.abs(fw["positions"] - py["positions"]).max() < 1e-3
    assert np.abs(fw["positions"][-1] - START["position"]).max() > 0.05
