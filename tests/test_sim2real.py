"""Sim-to-real conditions (quad_mj.tasks.sim2real) as the batched core applies them, against hand values."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from quad_mj.sim.airframe import Airframe
from quad_mj.envs.conditions import FlightConditions, plant_draw_of
from quad_mj.envs.core import PRIVILEGED_DIM, ConditionsCurriculum, QuadTaskCore
from quad_mj.sim.model import CONTROL_PERIOD
from quad_mj.sim.physics import BatchSimulator
from quad_mj.rl.config import load_config, train_task
from quad_mj.rl.curriculum import conditions_curriculum_of
from quad_mj.rl.train import warn_unholdable_plants
from quad_mj.tasks.sim2real import (NOMINAL, PRESETS, SIM2REAL, PlantRandomization, SensorModel, Sim2Real, WindModel,
                              from_config, holding_command, leave_one_out, torque_bound_shortfall, toward_nominal)
from quad_mj.tasks.task import InitialStateSampler, get_task

H, G = CONTROL_PERIOD, 9.81


def task_with(**sim2real):
    return get_task("hover").with_options(sim2real=Sim2Real(**sim2real), dwell_time=math.inf, horizon=100.0)


# ---- the plant --------------------------------------------------------------------------------

@pytest.mark.parametrize("field, value, message", [
    ("mass", (-0.1, 1.2), "mass = \\[-0.1, 1.2\\]: a multiplier of the nominal value must be > 0"),
    ("motor_time_constant", (0.0, 1.0), "motor_time_constant = \\[0.0, 1.0\\]"),
    ("ct", (1.2, 0.8), "ct must be a finite range with low <= high"),
    ("com_offset", (-0.2, 0.2), "keep it within"),
    ("inertia", "wide", "inertia must be a range"),
])
def test_physically_impossible_ranges_are_refused(field, value, message):
    with pytest.raises(ValueError, match=message):
        PlantRandomization(**{field: value})


def test_heavier_drone_falls_at_the_nominal_hover_command():
    """mass x 1.2 with the nominal mixer: the zero action commands the nominal hover speed, which
    carries 1/1.2 of the weight: a = -g (1 - 1/1.2) from rest, to the Euler step's precision."""
    core = QuadTaskCore(task_with(plant=PlantRandomization(mass=(1.2, 1.2))), 2, seed=0)
    core.reset()
    assert core.sim.model.body_mass[1] == pytest.approx(1.023)           # the shared model is nominal
    np.testing.assert_allclose(core.conditions.plant_state[:, 0], 1.2)
    z0 = core.sim.qpos[:, 2].copy()
    for _ in range(20):
        core.step(np.zeros((2, 1)))
    t = 20 * H
    a = -G * (1 - 1 / 1.2)
    np.testing.assert_allclose(core.sim.qpos[:, 2] - z0, a * H * H * 20 * 21 / 2, rtol=1e-6)
    assert a * t < 0


def test_each_drone_and_each_episode_gets_its_own_plant():
    plant = PlantRandomization(mass=(0.8, 1.2), ct=(0.9, 1.1), motor_time_constant=(0.5, 1.5),
                               rpm_max=(0.9, 1.0), com_offset=(-0.01, 0.01), rotor_mismatch=(0.97, 1.03))
    core = QuadTaskCore(task_with(plant=plant), 3, seed=1)
    core.reset()
    first = core.conditions.plant_state.copy()
    assert len({round(v, 9) for v in first[:, 0]}) == 3                  # three masses
    f = core.sim._plant
    np.testing.assert_allclose(f["body_mass"][:, 1], 1.023 * first[:, 0])
    # layout: mass, inertia (3), arm, ct, cq, tm, tm_down, rpm_min, rpm_max, com (3), mismatch (4)
    np.testing.assert_allclose(f["actuator_gainprm"][:, :, 0], 1.4865e-7 * first[:, 5:6] * first[:, 14:18])
    np.testing.assert_allclose(f["actuator_dynprm"][:, :, 0], 0.076 * first[:, 7:8] * np.ones((1, 4)))
    np.testing.assert_allclose(f["actuator_ctrlrange"][:, 0, 1], 9000 * first[:, 10])
    np.testing.assert_allclose(f["body_ipos"][:, 1], first[:, 11:14])
    gear = f["actuator_gear"][:, :, 5]
    # drag per newton of thrust: cq / ct, the common ct draw in it (cq nominal), the mismatch cancels
    np.testing.assert_allclose(np.abs(gear), 2.925e-9 / (1.4865e-7 * first[:, 5:6]) * np.ones((1, 4)), rtol=1e-12)
    core.reset([1])
    again = core.conditions.plant_state
    np.testing.assert_array_equal(again[[0, 2]], first[[0, 2]])
    assert not np.allclose(again[1], first[1])                           # a new episode, a new plant
    same = QuadTaskCore(task_with(plant=plant), 3, seed=1)
    same.reset()
    np.testing.assert_array_equal(same.conditions.plant_state, first)     # the seed fixes the draws


def test_thrust_coefficient_error_shows_and_single_drone_plants_are_private():
    """ct x 0.9: at the nominal hover command the thrust is 0.9 m g, a = -0.1 g; a one-drone core
    varies its own copy of the model, not the one other simulators share."""
    core = QuadTaskCore(task_with(plant=PlantRandomization(ct=(0.9, 0.9))), 1, seed=0)
    core.reset()
    z0 = core.sim.qpos[0, 2]
    core.step(np.zeros((1, 1)))
    assert (core.sim.qvel[0, 2]) / H == pytest.approx(-0.1 * G, rel=1e-6)
    assert core.sim.qpos[0, 2] < z0
    assert BatchSimulator().model.actuator_gainprm[0, 0] == pytest.approx(1.4865e-7)


def nominal_draw(**changes):
    draw = PlantRandomization().sample(np.random.default_rng(0))
    draw.update({k: np.asarray(v, dtype=float) for k, v in changes.items()})
    return draw


def test_plant_state_rows_read_back_into_their_draws():
    rng = np.random.default_rng(3)
    draws = [SIM2REAL.plant.sample(rng) for _ in range(3)]
    for draw in draws:
        back = plant_draw_of(FlightConditions._plant_vector(draw))
        assert back.keys() == draw.keys()
        for name, value in draw.items():
            np.testing.assert_array_equal(back[name], value)
            assert np.shape(back[name]) == np.shape(value)


def test_holding_command_against_hand_derived_torques():
    """A centre of mass displaced by c needs the roll and pitch torque (c_y m g, -c_x m g) about the
    body origin to hold level; a rotor whose c_t is mu_i times the nominal needs w_i^2 = m g /
    (4 c_t mu_i) (each rotor a quarter of the weight), which the nominal mixer reads as the torque
    sum_i (y_i, -x_i) m g / (4 mu_i)."""
    frame = Airframe()
    weight = frame.mass * G
    u = holding_command(frame, nominal_draw(com_offset=[0.002, -0.001, 0.004]))
    np.testing.assert_allclose(u, [weight, -0.001 * weight, -0.002 * weight, 0.0], atol=1e-12)
    mu = np.array([1.01, 0.99, 1.0, 1.02])
    u = holding_command(frame, nominal_draw(rotor_mismatch=mu))
    r = frame.rotor_positions
    w2 = weight / (4 * frame.ct * mu)
    assert u[0] == pytest.approx(frame.ct * w2.sum())
    np.testing.assert_allclose(u[1:3], [frame.ct * (r[:, 1] * w2).sum(), -frame.ct * (r[:, 0] * w2).sum()],
                               rtol=1e-10)
    np.testing.assert_allclose(u[3], -frame.cq * (frame.spin_directions * w2).sum(), rtol=1e-10)
    heavy = holding_command(frame, nominal_draw(mass=1.2, ct=0.9, arm_length=0.95))
    np.testing.assert_allclose(heavy, [1.2 * weight / 0.9, 0, 0, 0], atol=1e-9)   # c_t x 0.9: ask 1 / 0.9 more


def test_holding_command_holds_the_drawn_plant_level_in_mujoco():
    """The drawn plant flown with the holding command's torques stops turning once the motors have
    caught up (their lag), where the zero torque command spins it up at tau / I."""
    offset = 0.001
    plant = PlantRandomization(com_offset=(offset, offset))
    task = get_task("goal3d").with_options(sim2real=Sim2Real(plant=plant), dwell_time=math.inf, horizon=100.0,
                                           initial_state=InitialStateSampler(position_std=(0.0, 0.0, 0.0)))
    frame = Airframe()
    u = holding_command(frame, nominal_draw(com_offset=[offset] * 3))
    hold = np.concatenate([[0.0], u[1:] / np.asarray(task.tau_scale)])
    rates = {}
    for name, action in (("zero", np.zeros(4)), ("hold", hold)):
        core = QuadTaskCore(task, 1, seed=0)
        core.reset()
        history = []
        for _ in range(120):
            core.step(action[None])
            history.append(core.sim.qvel[0, 3:5].copy())
        rates[name] = np.array(history)
    spin_up = (rates["zero"][-1] - rates["zero"][-41]) / (40 * H)          # over the last 0.2 s
    np.testing.assert_allclose(np.abs(spin_up), frame.mass * G * offset / frame.inertia[0], rtol=0.05)
    assert np.abs(rates["hold"][-1] - rates["hold"][-41]).max() / (40 * H) < 0.03 * np.abs(spin_up).min()


def test_torque_bound_shortfall_names_the_bound_that_holds_every_draw():
    """A 2 mm offset on both axes takes m g 0.002 = 0.0201 N m, 0.401 of the 0.05 N m scale."""
    plant = PlantRandomization(com_offset=(0.002, 0.002))
    task = get_task("goal3d")
    need = Airframe().mass * G * 0.002 / 0.05
    short, needed = torque_bound_shortfall(plant, Airframe(), task.tau_scale, task.channels, [1.0, 0.4, 0.4, 0.3], 5)
    assert short == 1.0
    np.testing.assert_allclose(needed, [0.0, need, need, 0.0], atol=1e-12)
    assert torque_bound_shortfall(plant, Airframe(), task.tau_scale, task.channels, [1.0, 0.41, 0.41, 0.3], 5)[0] == 0
    short, needed = torque_bound_shortfall(SIM2REAL.plant, Airframe(), task.tau_scale, task.channels,
                                           [1.0, 0.4, 0.4, 0.3])
    assert 0.0 < short < 0.05 and 0.4 < needed[1] < 0.8 and needed[3] < 0.3


def test_training_warns_of_plants_the_action_bound_cannot_hold(capsys):
    cfg = load_config(["algo=ppo", "task=goal3d", "profile=fast3d", "env.sim2real=sim2real",
                       "network.action_limit=[1.0,0.4,0.4,0.3]"])
    warn_unholdable_plants(train_task(cfg), cfg)
    err = capsys.readouterr().err
    assert "of env.randomization's plant draws need a steady torque beyond network.action_limit" in err
    cfg = load_config(["algo=ppo", "task=goal3d", "profile=fast3d", "env.sim2real=sim2real",
                       "network.action_limit=[1.0,0.8,0.8,0.3]"])
    warn_unholdable_plants(train_task(cfg), cfg)
    assert capsys.readouterr().err == ""
    # The preset in proportion to a 30.6 g Crazyflie: the bound that holds Table I's draws holds its own ...
    crazyflie = ["algo=ppo", "task=goal3d", "profile=fast3d", "env.sim2real=sim2real", "env.airframe=crazyflie",
                 "network.action_limit=[1.0,0.8,0.8,0.3]"]
    cfg = load_config(crazyflie)
    warn_unholdable_plants(train_task(cfg), cfg)
    assert capsys.readouterr().err == ""
    # ... and the preset's absolute 1 mm offset and 1 % mismatch on it need 2.7x the scale: beyond any bound of 1
    cfg = load_config(crazyflie + ["env.proportional_conditions=false"])
    warn_unholdable_plants(train_task(cfg), cfg)
    assert "a bound of at least [1, 2." in capsys.readouterr().err


def test_conditions_in_proportion_to_the_airframe_by_hand():
    from quad_mj.sim.airframe import AIRFRAMES, Airframe
    assert SIM2REAL.for_airframe(Airframe()) is SIM2REAL
    cf = AIRFRAMES["crazyflie"]
    scaled = SIM2REAL.for_airframe(cf)
    size = 0.028 * 2 ** 0.5 / 0.2223                           # arm lengths
    weight = 0.0306 / 1.023                                     # m g, the same g
    tw = lambda f: 4 * f.ct * f.rpm_max ** 2 / (f.mass * f.g)   # thrust to weight
    headroom = (tw(cf) - 1) / (4 * 1.4865e-7 * 9000 ** 2 / (1.023 * 9.81) - 1)
    assert 0.1 < headroom < 0.2
    np.testing.assert_allclose(scaled.plant.com_offset, (-0.001 * size, 0.001 * size))
    np.testing.assert_allclose(scaled.plant.rotor_mismatch, (1 - 0.01 * headroom, 1 + 0.01 * headroom))
    np.testing.assert_allclose(scaled.wind.constant, (0.0, 0.3 * weight))
    assert scaled.wind.gust == pytest.approx(0.05 * weight) and scaled.wind.push_force == pytest.approx(0.5 * weight)
    assert scaled.motor_noise == pytest.approx(0.005 * headroom)
    assert scaled.plant.motor_time_constant_down == (0.8, 1.25)   # the identified falling lag, +-20 % or so
    np.testing.assert_allclose(scaled.plant.mass, (1 - 0.2 * headroom, 1 + 0.2 * headroom))
    np.testing.assert_allclose(scaled.plant.ct, (1 - 0.1 * headroom, 1 + 0.1 * headroom))
    np.testing.assert_allclose(scaled.plant.rpm_max, (1 - 0.05 * headroom, 1 + 0.05 * headroom))
    assert (scaled.plant.inertia, scaled.plant.cq, scaled.plant.motor_time_constant, scaled.sensors) == (
        SIM2REAL.plant.inertia, SIM2REAL.plant.cq, SIM2REAL.plant.motor_time_constant, SIM2REAL.sensors)
    absolute = dataclasses.replace(SIM2REAL, proportional=False)
    assert absolute.for_airframe(cf) is absolute


# ---- sensors ----------------------------------------------------------------------------------

def test_sensor_noise_and_bias_show_in_the_observation_only():
    sensors = SensorModel(noise=(0.01, 0.02, 0.03, 0.04), bias=(0.05, 0.0, 0.0, 0.0))
    noisy = QuadTaskCore(get_task("goal3d").with_options(sim2real=Sim2Real(sensors=sensors)), 512, seed=2)
    clean = QuadTaskCore("goal3d", 512, seed=2)
    obs_n, obs_c = noisy.reset(), clean.reset()
    residual = (obs_n[:, :12] - obs_c[:, :12]).astype(np.float64)
    bias = noisy.conditions.bias
    np.testing.assert_allclose(bias[:, 3:].std(), 0.0)
    assert bias[:, :3].std() == pytest.approx(0.05, rel=0.1)
    rng = np.random.default_rng(0)
    for _ in range(3):
        a = rng.uniform(-0.05, 0.05, (512, 4))
        obs_n, r_n, *_ = noisy.step(a)
        obs_c, r_c, *_ = clean.step(a)
        np.testing.assert_array_equal(r_n, r_c)                          # the reward sees the true state
    noise = (obs_n[:, :12] - obs_c[:, :12]).astype(np.float64) - bias
    for part, sigma in enumerate((0.01, 0.02, 0.03, 0.04)):
        assert noise[:, 3 * part:3 * part + 3].std() == pytest.approx(sigma, rel=0.1)
    assert abs(residual.mean()) < 0.01


@pytest.mark.parametrize("repeat", [1, 4])
def test_observation_latency_shows_the_state_some_periods_old(repeat):
    latency = 3
    task = get_task("goal3d").with_options(action_repeat=repeat, sim2real=Sim2Real(sensors=SensorModel(latency=latency)))
    late, now = QuadTaskCore(task, 4, seed=3), QuadTaskCore(task.with_options(sim2real=NOMINAL), 4, seed=3)
    late.reset(), now.reset()
    truth = [now.kinematics()]
    rng = np.random.default_rng(1)
    for step in range(12):
        a = rng.uniform(-0.3, 0.3, (4, 4))
        obs_late, *_ = late.step(a)
        now.step(a)
        truth += [now.kinematics()] if repeat == 1 else list(np.swapaxes(_period_kinematics(now), 0, 1))
        end = len(truth) - 1
        expected = truth[max(0, end - latency)]
        np.testing.assert_allclose(obs_late[:, 3:12], expected[:, 3:12], rtol=1e-5, atol=1e-6)


def _period_kinematics(core):
    """Every period's kinematics of the last decision, from its recorded states (numpy)."""
    from quad_mj.sim.physics import body_velocity, euler_zyx
    p = core.periods
    quat = p.qpos[..., 3:7]
    return np.concatenate([p.qpos[..., 0:3] - core.goal[:, None], euler_zyx(quat), body_velocity(quat, p.qvel[..., 0:3]),
                           p.qvel[..., 3:6]], axis=-1)


# ---- actuators --------------------------------------------------------------------------------

@pytest.mark.parametrize("num", [1, 3])
def test_action_latency_delays_the_rotor_command_by_whole_periods(num):
    sim = BatchSimulator(num_drones=num, action_latency=2)
    sim.reset()
    sim.apply_rotor_command(np.full((num, 4), 6000.0))
    rpm = sim.advance(6).rotor_rpm[:, :, 0]
    hover = sim.airframe.hover_rpm
    np.testing.assert_allclose(rpm[:, :2], hover, rtol=1e-12)                   # two periods: nothing yet
    t = np.arange(1, 5) * H
    np.testing.assert_allclose(rpm[:, 2:], np.broadcast_to(6000 + (hover - 6000) * np.exp(-t / 0.076), (num, 4)),
                               rtol=1e-10)


def test_motor_noise_perturbs_each_commanded_rotor_speed():
    core = QuadTaskCore(task_with(motor_noise=0.02), 2000, seed=0)
    core.reset()
    core.step(np.zeros((2000, 1)))
    relative = core.rpm_command / core.airframe.hover_rpm - 1.0
    assert relative.std() == pytest.approx(0.02, rel=0.05)
    assert abs(relative.mean()) < 0.002


@pytest.mark.parametrize("repeat", [1, 2, 5, 10, 20])
def test_motor_noise_is_held_on_the_simulator_clock_whatever_the_decision_rate(repeat):
    """A draw lasts motor_noise_hold (50 ms = 10 periods): renewed at the first decision that starts
    at least that long after the last one, and at a reset."""
    task = task_with(motor_noise=0.02).with_options(action_repeat=repeat)
    core = QuadTaskCore(task, 3, seed=1)
    core.reset()
    factors = []
    for _ in range(60 // repeat):
        core.step(np.zeros((3, 1)))
        factors.append(core.rpm_command / core.airframe.hover_rpm)
    factors = np.array(factors)
    renewed = np.any(factors[1:] != factors[:-1], axis=(1, 2))
    every = max(1, 10 // repeat)
    np.testing.assert_array_equal(renewed, [(d % every) == 0 for d in range(1, len(factors))])
    held = core.rpm_command.copy()
    core.reset(np.array([1]))
    core.step(np.zeros((3, 1)))
    assert not np.array_equal(core.rpm_command[1], held[1])           # a reset draws anew
    others_renew = len(factors) % every == 0
    assert np.array_equal(core.rpm_command[[0, 2]], held[[0, 2]]) != others_renew


# ---- wind -------------------------------------------------------------------------------------

def test_constant_wind_pushes_the_drone_with_f_over_m():
    core = QuadTaskCore(task_with(wind=WindModel(constant=(0.5, 0.5))), 3, seed=4)
    core.reset()
    force = core.conditions.wind_constant
    np.testing.assert_allclose(np.linalg.norm(force, axis=1), 0.5)
    np.testing.assert_allclose(force[:, 2], 0.0)                            # horizontal
    core.step(np.zeros((3, 1)))
    np.testing.assert_allclose(core.sim.qvel[:, 0:2] / H, force[:, 0:2] / 1.023, rtol=1e-6)


def test_gusts_and_pushes():
    wind = WindModel(gust=0.2, gust_time_constant=0.05, push_force=2.0, push_duration=0.02, push_probability=1.0)
    core = QuadTaskCore(get_task("hover").with_options(sim2real=Sim2Real(wind=wind), horizon=2.0), 400, seed=5)
    core.reset()
    assert (core.conditions.push_at >= 0).all() and (core.conditions.push_at < 200).all()
    forces, pushes = [], []
    for _ in range(300):                                                      # pushes start in the first 200
        core.step(np.zeros((400, 1)))
        forces.append(core.conditions.gust.copy())
        pushes.append(np.linalg.norm(core.sim.force_world - core.conditions.gust, axis=1) > 1.0)
    gust = np.array(forces[50:])
    assert gust.std() == pytest.approx(0.2, rel=0.1)                          # the stationary std
    lag = np.mean(gust[1:] * gust[:-1]) / np.mean(gust * gust)
    assert lag == pytest.approx(math.exp(-H / 0.05), abs=0.03)                # first-order correlation
    np.testing.assert_array_equal(np.array(pushes).sum(0), 4)                 # 20 ms of 5 ms decisions, once


# ---- observation options and the privileged state ---------------------------------------------

def test_action_history_and_error_integral_observations():
    task = get_task("goal3d").with_options(action_history=2, error_integral=0.5)
    assert [name for name, _ in task.observation_layout][-2:] == ["action_history", "error_integral"]
    assert task.observation_dim == 16 + 8 + 3
    core = QuadTaskCore(task, 2, seed=0)
    obs = core.reset()
    np.testing.assert_array_equal(obs[:, 16:], 0.0)
    actions = [np.full((2, 4), 0.1 * i) for i in (1, 2, 3)]
    integral = np.zeros((2, 3))
    for a in actions:
        obs, *_ = core.step(a)
        integral = np.clip(integral + core.kinematics()[:, 0:3] * H, -0.5, 0.5)
    np.testing.assert_allclose(obs[:, 12:16], 0.3, atol=1e-6)                # the previous action
    np.testing.assert_allclose(obs[:, 16:20], 0.2, atol=1e-6)                # the one before it
    np.testing.assert_allclose(obs[:, 20:24], 0.1, atol=1e-6)                # and before that
    np.testing.assert_allclose(obs[:, 24:27], integral, rtol=1e-5, atol=1e-7)


def test_error_integral_is_clipped():
    core = QuadTaskCore(get_task("goal3d").with_options(error_integral=0.01), 1, seed=0)
    core.reset()
    for _ in range(50):
        obs, *_ = core.step(np.zeros((1, 4)))
    assert np.abs(obs[0, 16:19]).max() == pytest.approx(0.01)


def test_error_integral_radius_integrates_only_near_the_goal():
    """Conditional integration: with a radius, a drone whose observed error norm exceeds it keeps
    its integral; within it the integral grows by error x decision time (a loop over the
    decisions of flights that start 0.3-2 m from their goals, against the env's observation)."""
    radius, clip = 0.5, 10.0
    task = get_task("goal3d").with_options(error_integral=clip, error_integral_radius=radius)
    core = QuadTaskCore(task, 8, seed=3)
    core.reset()
    integral, grew, held = np.zeros((8, 3)), 0, 0
    for _ in range(40):
        obs, *_ = core.step(np.zeros((8, 4)))
        error = core.kinematics()[:, 0:3]
        near = np.linalg.norm(error, axis=1) <= radius
        integral[near] += error[near] * H
        grew, held = grew + near.sum(), held + (~near).sum()
        np.testing.assert_allclose(obs[:, 16:19], integral, rtol=1e-5, atol=1e-7)
    assert grew > 0 and held > 0                      # both branches were exercised
    with pytest.raises(ValueError, match="error_integral_radius"):
        get_task("goal3d").with_options(error_integral=0.5, error_integral_radius=0.0)
    with pytest.raises(ValueError, match="needs env.error_integral"):
        train_task(load_config(["task=goal3d", "env.error_integral_radius=0.3"]))


def test_privileged_state_holds_the_truth_and_the_conditions():
    task = get_task("goal3d").with_options(sim2real=SIM2REAL, rotor_speed_observation=True)
    core = QuadTaskCore(task, 4, seed=6)
    core.reset()
    core.step(np.zeros((4, 4)))
    state = core.privileged_state()
    assert state.shape == (4, PRIVILEGED_DIM) and state.dtype == np.float32
    np.testing.assert_allclose(state[:, :12], core.kinematics(), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(state[:, 20:20 + 18], core.conditions.plant_state, rtol=1e-6)
    np.testing.assert_allclose(state[:, -3:], core.sim.force_world, rtol=1e-6)


# ---- configuration ----------------------------------------------------------------------------

def test_sim2real_from_config():
    assert from_config(None) is NOMINAL and from_config("sim2real") is PRESETS["sim2real"]
    mine = from_config({"preset": "sim2real", "plant": {"mass": [0.9, 1.1]}, "action_latency": 1})
    assert mine.plant.mass == (0.9, 1.1) and mine.plant.ct == SIM2REAL.plant.ct and mine.action_latency == 1
    with pytest.raises(ValueError, match="unknown sim2real preset 'windy'"):
        from_config("windy")
    with pytest.raises(ValueError, match="unknown plant option"):
        from_config({"plant": {"weight": [1, 2]}})
    with pytest.raises(ValueError, match="motor_noise"):
        from_config({"motor_noise": -0.1})
    with pytest.raises(ValueError, match="motor_noise_hold is the time"):
        from_config({"motor_noise": 0.01, "motor_noise_hold": 0.0})
    assert from_config({"preset": "sim2real", "motor_noise_hold": 0.02}).motor_noise_hold == 0.02
    assert dataclasses.replace(SIM2REAL).active and not NOMINAL.active


# ---- the conditions curriculum ----------------------------------------------------------------

def test_toward_nominal_moves_each_draw_by_the_scale():
    draw = SIM2REAL.plant.sample(np.random.default_rng(3))
    half = toward_nominal(draw, 0.5)
    assert half["mass"] == pytest.approx(1 + 0.5 * (draw["mass"] - 1))
    np.testing.assert_allclose(half["com_offset"], 0.5 * draw["com_offset"])
    np.testing.assert_allclose(half["rotor_mismatch"], 1 + 0.5 * (draw["rotor_mismatch"] - 1))
    assert all(np.all(v == (0.0 if k == "com_offset" else 1.0)) for k, v in toward_nominal(draw, 0.0).items())
    assert all(np.array_equal(v, draw[k]) for k, v in toward_nominal(draw, 1.0).items())


def test_conditions_curriculum_starts_at_the_nominal_plant_and_ends_at_the_full_conditions():
    """At scale 0 a drone under the sim2real preset flies the nominal plant, its sensors exact and
    no wind (latencies stay); at the ramp's end it is the run without a curriculum, to the bit."""
    task = get_task("goal3d").with_options(sim2real=dataclasses.replace(SIM2REAL, action_latency=0,
                                                                       sensors=dataclasses.replace(SIM2REAL.sensors, latency=0)))
    ramped = QuadTaskCore(task, 8, seed=4)
    ramped.conditions_curriculum = ConditionsCurriculum(0.0, 10_000)     # over 10k decisions (env steps)
    clean = QuadTaskCore("goal3d", 8, seed=4)
    obs, obs_clean = ramped.reset(), clean.reset()
    np.testing.assert_allclose(ramped.sim._plant["body_mass"][:, 1], 1.023)
    np.testing.assert_allclose(ramped.conditions.plant_state[:, 11:14], 0.0)
    np.testing.assert_array_equal(ramped.conditions.bias, 0.0)
    np.testing.assert_array_equal(ramped.conditions.wind_constant, 0.0)
    np.testing.assert_array_equal(obs, obs_clean)                       # exact sensors, same starts and goals
    a = np.random.default_rng(1).uniform(-0.05, 0.05, (8, 4))
    np.testing.assert_allclose(ramped.step(a)[0], clean.step(a)[0], atol=1e-6)   # nominal dynamics, no wind
    ramped.env_steps = 5_000                                            # halfway: half the deviations
    ramped.reset()
    assert ramped.conditions.scale == 0.5
    assert np.abs(ramped.conditions.plant_state[:, 0] - 1).max() <= 0.1 + 1e-12     # mass within +-10 %
    ramped.env_steps = 10_000
    ramped.seed(4)
    ramped.reset()
    assert ramped.conditions.scale == 1.0
    full_draw = QuadTaskCore(task, 8, seed=4)
    full_draw.reset()
    np.testing.assert_array_equal(ramped.conditions.plant_state, full_draw.conditions.plant_state)
    np.testing.assert_array_equal(ramped.conditions.wind_constant, full_draw.conditions.wind_constant)


def test_conditions_curriculum_config_is_checked():
    cfg = load_config(["env.sim2real=sim2real", "train.conditions_curriculum={scale_from:0.2,env_steps:100}"])
    c = conditions_curriculum_of(cfg, share=2, offset={"env_steps": 50})
    assert (c.scale_from, c.length, c.unit, c.share, c.offset) == (0.2, 100, "env_steps", 2, 50)
    with pytest.raises(ValueError, match="train.conditions_curriculum needs scale_from"):
        conditions_curriculum_of(load_config(["env.sim2real=sim2real",
                                              "train.conditions_curriculum={scale_from:2,env_steps:1}"]))
    with pytest.raises(ValueError, match="none are on; set env.sim2real=sim2real"):
        conditions_curriculum_of(load_config(["train.conditions_curriculum={scale_from:0,env_steps:1}"]))


# ---- the evaluation suites --------------------------------------------------------------------

def test_nominal_suite_turns_off_the_training_conditions_and_robust_suite_sets_its_own():
    from quad_mj.eval.evaluation import suite_task
    from quad_mj.tasks.sim2real import ROBUST_SUITE
    trained = get_task("goal3d").with_options(sim2real=SIM2REAL, alpha_thrust=0.5)
    nominal = suite_task(trained, "nominal")
    assert nominal.sim2real == NOMINAL and not nominal.sim2real.active
    assert nominal.alpha_thrust == 0.5 and nominal.observation_dim == trained.observation_dim
    robust = suite_task(get_task("goal3d"), "robust")
    assert robust.sim2real == ROBUST_SUITE and robust.sim2real.plant.active
    with pytest.raises(ValueError, match="unknown suite 'windy'; known: nominal, robust"):
        suite_task(trained, "windy")


def test_robust_suite_writes_each_flights_draw_and_a_breakdown(tmp_path):
    import json

    from quad_mj.cli.evaluate import main as eval_main
    assert eval_main(["policy=pid", "suite=robust", "episodes=6", f"out={tmp_path}", "record=false"]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    draws = [m["perturbation"] for m in metrics["episodes"]]
    assert len(draws) == 6
    masses = np.array([d["mass"] for d in draws])
    assert ((masses >= 0.8) & (masses <= 1.2)).all() and masses.std() > 0.01   # drawn per flight, in range
    assert all(d["wind_N"] <= 0.3 + 1e-9 for d in draws)
    for name in ("mass", "ct", "motor_time_constant", "wind_N", "pushed"):
        assert sum(b["flights"] for b in metrics["breakdown"][name].values()) == 6, name
    # the same held-out draws on a second run (a fixed seed no training uses)
    assert eval_main(["policy=pid", "suite=robust", "episodes=6", f"out={tmp_path / 'again'}", "record=false"]) == 0
    again = json.loads((tmp_path / "again" / "metrics.json").read_text())
    assert [m["perturbation"] for m in again["episodes"]] == draws


def test_leave_one_out_switches_off_one_family_and_keeps_the_rest():
    variants = leave_one_out(SIM2REAL)
    assert set(variants) == {"plant", "sensors", "sensor noise", "wind", "gusts", "action latency", "motor noise"}
    fields = ("plant", "sensors", "wind", "action_latency", "motor_noise")
    changed = {name: {f for f in fields if getattr(v, f) != getattr(SIM2REAL, f)} for name, v in variants.items()}
    assert changed == {"plant": {"plant"}, "sensors": {"sensors"}, "sensor noise": {"sensors"}, "wind": {"wind"},
                       "gusts": {"wind"}, "action latency": {"action_latency"}, "motor noise": {"motor_noise"}}
    assert not variants["plant"].plant.active and not variants["wind"].wind.active
    assert variants["sensor noise"].sensors.bias == SIM2REAL.sensors.bias and not any(variants["sensor noise"].sensors.noise)
    assert variants["gusts"].wind.gust == 0 and variants["gusts"].wind.constant == SIM2REAL.wind.constant
    assert leave_one_out(NOMINAL) == {}
    only_noise = Sim2Real(motor_noise=0.01)
    assert set(leave_one_out(only_noise)) == {"motor noise"} and not leave_one_out(only_noise)["motor noise"].active
