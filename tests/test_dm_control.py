"""The dm_control front end on the shared decision core: the same episodes as the gymnasium env.

``suite.load("quadcopter", task, task_kwargs={"random": SEED})`` resets and decides through a
one-drone :class:`~quad_mj.envs.core.QuadTaskCore` seeded with SEED, so for the same actions its
observations (concatenated in the observation layout's order), rewards and episode ends are
``QuadEnv(task).reset(seed=SEED)``'s and its resets', to the bit, under every task option.
"""

import dataclasses

import mujoco
import numpy as np
import pytest

from quad_mj import suite
from quad_mj.envs.core import model_options
from quad_mj.envs.gym_env import QuadEnv
from quad_mj.rl.config import load_config, train_task
from quad_mj.sim.model import BODY_NAME, ROTOR_NAMES
from quad_mj.sim.airframe import get_airframe
from quad_mj.sim.physics import PLANT_FIELDS
from quad_mj.tasks.sim2real import SIM2REAL, SIM2REAL_PLANT, Sim2Real
from quad_mj.tasks.task import Bounds, EndReason, InitialStateSampler, get_task

RUNNING, TERMINATED, TRUNCATED = 0, 1, 2


def calm_then_wild(t: int, obs: np.ndarray, rng: np.random.Generator, dim: int) -> np.ndarray:
    """Small random actions (the episode runs to its time limit), then full torques (it tips over
    and crashes), in turns of 150 decisions."""
    small = 0.05 * rng.uniform(-1, 1, dim)
    return small if (t // 150) % 2 == 0 else np.clip(small + 1.0, -1, 1)


def hold_altitude(t: int, obs: np.ndarray, rng: np.random.Generator, dim: int) -> np.ndarray:
    """A PD thrust law on the observed height error and vertical speed: it settles in the goal
    ball and the episode ends in success."""
    return np.clip([-3.0 * obs[2] - 1.0 * obs[8]], -1, 1)


def fly_gym(task, seed: int, policy, steps: int, **plant) -> dict:
    env = QuadEnv(task, **plant)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(1)
    out = {"obs": [obs], "reward": [], "end": [], "reason": [], "decision": []}
    decision = 0
    for t in range(steps):
        obs, reward, terminated, truncated, info = env.step(policy(t, obs, rng, task.action_dim))
        decision += 1
        out["obs"].append(obs)
        out["reward"].append(reward)
        out["end"].append(TERMINATED if terminated else TRUNCATED if truncated else RUNNING)
        out["reason"].append(info["end_reason"])
        out["decision"].append(decision)
        if terminated or truncated:
            obs, _ = env.reset()
            out["obs"].append(obs)
            decision = 0
    return {k: np.array(v) for k, v in out.items()}


def fly_dm(task, seed, policy, steps: int, time_limit=None, **plant) -> dict:
    kwargs = {"random": seed, **plant} if time_limit is None else {"random": seed, "time_limit": time_limit, **plant}
    env = suite.load("quadcopter", task, task_kwargs=kwargs)
    ts = env.reset()
    assert ts.first()
    rng = np.random.default_rng(1)

    def flat(ts):
        return np.concatenate(list(ts.observation.values()))
    obs = flat(ts)
    out = {"obs": [obs], "reward": [], "end": [], "reason": []}
    for t in range(steps):
        ts = env.step(policy(t, obs, rng, task.action_dim))
        obs = flat(ts)
        out["obs"].append(obs)
        out["reward"].append(ts.reward)
        out["end"].append(RUNNING if not ts.last() else TERMINATED if ts.discount == 0.0 else TRUNCATED)
        out["reason"].append(int(env.task.end_reason))
        if ts.last():
            ts = env.reset()
            obs = flat(ts)
            out["obs"].append(obs)
    return {k: np.array(v) for k, v in out.items()}


def assert_same_flights(dm: dict, gym: dict, task) -> None:
    """The same observations, rewards, end reasons and episode ends; dm_control's discount is 0.0
    where the gymnasium env terminates, except at dm_control's time limit (the task horizon's
    decision), where its Environment gives 1.0 whatever the task says."""
    limit = -(-task.max_steps // task.action_repeat)
    expected_end = np.where((gym["end"] == TERMINATED) & (gym["decision"] >= limit), TRUNCATED, gym["end"])
    np.testing.assert_array_equal(dm["end"], expected_end, err_msg="end")
    for key in ("reason", "reward", "obs"):
        assert dm[key].shape == gym[key].shape, key
        np.testing.assert_array_equal(dm[key], gym[key], err_msg=key)


SHORT = dict(horizon=0.5, bounds=Bounds(max_position_error=8.0, max_tilt=0.5, max_rate=12.0))
"""100 decisions an episode, and a tilt bound full torques cross in a fraction of one: several
episodes a run, ended by the time limit and by crashes."""


@pytest.mark.parametrize("action_repeat", [1, 3])
def test_dm_control_equals_the_gym_env_under_the_sim2real_preset_with_memory(action_repeat):
    task = get_task("goal3d").with_options(sim2real=SIM2REAL, action_history=2, error_integral=0.5,
                                           action_repeat=action_repeat, **SHORT)
    assert task.sim2real.active and task.observation_dim == 16 + 8 + 3
    steps = 600 if action_repeat == 1 else 250
    dm, gym = fly_dm(task, 7, calm_then_wild, steps), fly_gym(task, 7, calm_then_wild, steps)
    assert_same_flights(dm, gym, task)
    ends = list(gym["reason"][gym["end"] != RUNNING])
    assert EndReason.TIME_LIMIT in ends and any(r in (EndReason.OUT_OF_BOUNDS, EndReason.NON_FINITE) for r in ends)
    assert len(ends) >= 3                                      # crossed episode ends and resets
    assert np.abs(gym["obs"][:, 16:]).max() > 0                # the history and integral are in it


def test_dm_control_equals_the_gym_env_under_the_training_configs_sim2real():
    task = train_task(load_config(["algo=ppo", "task=goal3d", "profile=fast3d", "env.sim2real=sim2real"]))
    task = task.with_options(**SHORT)
    assert task.sim2real.active
    assert_same_flights(fly_dm(task, 3, calm_then_wild, 400), fly_gym(task, 3, calm_then_wild, 400), task)


def test_dm_control_equals_the_gym_env_on_a_crazyflies_command_motors():
    """env.motor_model=command (the lag on L2F's normalized motor command) under the sim-to-real
    preset, in proportion to the Crazyflie: both front ends fly the same plant to the bit."""
    cf = get_airframe("crazyflie")
    task = get_task("goal3d").for_airframe(cf).with_options(sim2real=SIM2REAL.for_airframe(cf), **SHORT)
    plant = {"airframe": cf, "motor_model": "command"}
    dm, gym = fly_dm(task, 5, calm_then_wild, 400, **plant), fly_gym(task, 5, calm_then_wild, 400, **plant)
    assert_same_flights(dm, gym, task)
    assert {TERMINATED, TRUNCATED} <= set(gym["end"])


def test_dm_control_equals_the_gym_env_on_the_nominal_plant():
    task = get_task("goal3d").with_options(**SHORT)
    dm, gym = fly_dm(task, 11, calm_then_wild, 600), fly_gym(task, 11, calm_then_wild, 600)
    assert_same_flights(dm, gym, task)
    assert {TERMINATED, TRUNCATED} <= set(gym["end"])


def test_dm_control_equals_the_gym_env_through_a_success():
    task = get_task("hover").with_options(
        initial_state=InitialStateSampler(position_mean=(0.0, 0.0, 1.0), position_std=(0.5, 0.0, 0.3)),
        horizon=3.0, dwell_time=0.5)
    dm, gym = fly_dm(task, 2, hold_altitude, 800), fly_gym(task, 2, hold_altitude, 800)
    assert_same_flights(dm, gym, task)
    assert (gym["reason"] == EndReason.SUCCESS).sum() >= 2     # get_termination 1.0: truncated, not terminal


def test_dm_control_time_limit_other_than_the_horizon_counts_every_period():
    # The Environment's time limit (1 s) ends the episodes; the core, whose task horizon is 0.5 s,
    # ends none at its horizon, so each decision's reward counts as under a 1 s horizon.
    task = get_task("goal3d").with_options(**SHORT)
    dm = fly_dm(task, 4, lambda t, o, r, d: 0.05 * r.uniform(-1, 1, d), 450, time_limit=1.0)
    gym = fly_gym(task.with_options(horizon=1.0), 4, lambda t, o, r, d: 0.05 * r.uniform(-1, 1, d), 450)
    np.testing.assert_array_equal(dm["obs"], gym["obs"])
    np.testing.assert_array_equal(dm["reward"], gym["reward"])
    np.testing.assert_array_equal(dm["end"], gym["end"])
    assert list(np.flatnonzero(dm["end"])) == [199, 399]
    assert (dm["reason"] == EndReason.RUNNING).all()      # dm_control's limit, not the core's


def test_dm_control_random_state_seeds_reproducibly():
    task = get_task("goal3d").with_options(sim2real=SIM2REAL, **SHORT)
    runs = [fly_dm(task, np.random.RandomState(5), calm_then_wild, 150)["obs"] for _ in range(2)]
    np.testing.assert_array_equal(*runs)
    assert not np.array_equal(runs[0], fly_dm(task, np.random.RandomState(6), calm_then_wild, 150)["obs"])


def rows(model: mujoco.MjModel, field: str):
    """The drone's rows of a model field: its body, its rotor sites, or every actuator."""
    if field.startswith("body_"):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, BODY_NAME)
    if field.startswith("site_"):
        return [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name) for name in ROTOR_NAMES]
    return slice(None)


def test_plant_draws_are_in_the_physics_own_model_and_undone_for_a_nominal_task():
    plant_only = Sim2Real(plant=dataclasses.replace(SIM2REAL_PLANT, com_offset=None))
    task = get_task("goal3d").with_options(sim2real=plant_only)
    env = suite.load("quadcopter", task, task_kwargs={"random": 0})
    gym = QuadEnv(task)
    gym.reset(seed=0)
    env.reset()
    physics = env.physics
    assert physics.model.nmocap == 1                               # the scene model
    for _ in range(2):
        for name in PLANT_FIELDS:       # the drone's rows: the scene model has more bodies and sites
            mine, theirs = (getattr(m, name)[rows(m, name)] for m in (physics.model.ptr, gym.core.sim.batch.model))
            np.testing.assert_array_equal(mine, theirs, err_msg=name)
        assert not np.array_equal(physics.model.ptr.body_mass, physics.nominal_plant["body_mass"])
        env.reset(), gym.reset()
    env.task.task = get_task("goal3d")                             # a nominal task on the same physics
    env.reset()
    for name in PLANT_FIELDS:
        np.testing.assert_array_equal(getattr(physics.model.ptr, name), physics.nominal_plant[name], err_msg=name)
    # the model options of the task's conditions are the physics' too
    env.task.task = get_task("goal3d").with_options(sim2real=SIM2REAL)
    with pytest.raises(ValueError, match="needs a Physics built with"):
        env.reset()
    assert model_options(get_task("goal3d").with_options(sim2real=SIM2REAL)) == suite.load(
        "quadcopter", get_task("goal3d").with_options(sim2real=SIM2REAL)).physics.model_options


def test_physics_step_without_a_decision_is_plain_mj_step():
    env = suite.load("quadcopter", "hover", task_kwargs={"random": 0})
    env.reset()
    physics, core = env.physics, env.task.core
    time, count = physics.data.time, core.step_count.copy()
    physics.step(3)
    assert physics.data.time == pytest.approx(time + 3 * physics.timestep())
    np.testing.assert_array_equal(core.step_count, count)
