"""The three front ends (dm_control, gymnasium, TorchRL) on the one physics core."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode
from torchrl.envs.utils import check_env_specs

import quad_mj
from quad_mj import suite
from quad_mj.envs.core import QuadTaskCore
from quad_mj.envs.gym_env import GYM_IDS, QuadEnv, QuadVectorEnv
from quad_mj.envs.periods import kinematics_now
from quad_mj.sim.airframe import get_airframe
from quad_mj.sim.physics import BatchSimulator, body_velocity, euler_zyx
from quad_mj.rl.config import load_config, train_task
from quad_mj.tasks.sim2real import SIM2REAL
from quad_mj.tasks.task import EndReason, FixedGoal, InitialStateSampler, get_task

TASKS = ("hover", "pitch", "goal3d")


# ---- dm_control (suite_test.py style) ---------------------------------------------------------

@pytest.mark.parametrize("task", TASKS)
def test_dm_control_conforms_to_spec(task):
    env = suite.load("quadcopter", task, task_kwargs={"random": 1})
    obs_spec, act_spec = env.observation_spec(), env.action_spec()
    assert act_spec.shape == (get_task(task).action_dim,)
    ts = env.reset()
    assert ts.first() and ts.reward is None
    for _ in range(20):
        for name, spec in obs_spec.items():
            spec.validate(ts.observation[name])
        ts = env.step(np.random.default_rng(0).uniform(-1, 1, act_spec.shape))
        assert np.isfinite(ts.reward) and ts.discount in (0.0, 1.0)


@pytest.mark.parametrize("task", TASKS)
def test_dm_control_deterministic_for_seed(task):
    def run(seed):
        env = suite.load("quadcopter", task, task_kwargs={"random": seed})
        ts, obs = env.reset(), []
        rng = np.random.default_rng(7)
        for _ in range(50):
            ts = env.step(rng.uniform(-1, 1, env.action_spec().shape))
            obs.append(np.concatenate(list(ts.observation.values())))
        return np.array(obs)
    np.testing.assert_array_equal(run(3), run(3))


@pytest.mark.parametrize("task", TASKS)
def test_dm_control_initial_state_randomized(task):
    starts = []
    for seed in range(4):
        env = suite.load("quadcopter", task, task_kwargs={"random": seed})
        starts.append(np.concatenate(list(env.reset().observation.values())))
    assert len({tuple(s.round(9)) for s in starts}) == 4


def test_dm_control_unknown_names():
    with pytest.raises(ValueError, match="unknown task"):
        suite.load("quadcopter", "loop")
    with pytest.raises(ValueError, match="unknown domain"):
        suite.load("plane", "hover")
    assert set(suite.SUITE.tagged("benchmarking")) == set(TASKS)


# ---- gymnasium --------------------------------------------------------------------------------

@pytest.mark.parametrize("task", TASKS)
def test_gym_check_env(task):
    env = gym.make(GYM_IDS[task])
    check_env(env.unwrapped, skip_render_check=True)
    assert env.action_space.shape == (get_task(task).action_dim,)
    assert env.spec.max_episode_steps == 2000


def test_make_vec_returns_batched_env_with_next_step_autoreset():
    task = get_task("hover").with_options(horizon=0.05)  # 10-step episodes
    env = gym.make_vec(GYM_IDS["hover"], num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(env.unwrapped, QuadVectorEnv)
    venv = QuadVectorEnv(task, 3)
    obs, _ = venv.reset(seed=0)
    first = obs.copy()
    for k in range(10):
        obs, rew, term, trunc, info = venv.step(np.zeros((3, 1)))
    assert trunc.all() and (info["end_reason"] == EndReason.TIME_LIMIT).all()
    obs, rew, term, trunc, _ = venv.step(np.ones((3, 1)))  # NEXT_STEP: this step resets
    assert not (term | trunc).any() and (rew == 0).all()
    assert not np.array_equal(obs, first)  # fresh samples from the continuing row streams
    np.testing.assert_array_equal(obs[:, 12:], 0.0)  # previous action cleared


def test_same_step_autoreset_reports_final_obs():
    task = get_task("hover").with_options(horizon=0.05)
    venv = QuadVectorEnv(task, 2, autoreset_mode=AutoresetMode.SAME_STEP)
    venv.reset(seed=1)
    for _ in range(10):
        obs, rew, term, trunc, info = venv.step(np.full((2, 1), 0.5))
    assert trunc.all() and info["_final_obs"].all()
    np.testing.assert_allclose(info["final_obs"][:, 12], 0.5)  # the last obs saw the action
    np.testing.assert_array_equal(obs[:, 12:], 0.0)            # the returned obs is a reset one


def test_partial_reset_keeps_what_the_decision_showed_the_other_drones():
    """Only the reset rows change: the others keep the step's observation, sensor latency and
    noise included (the whole-batch observe() they got before drew fresh noise and no latency)."""
    task = get_task("goal3d").with_options(sim2real=SIM2REAL)
    for mode in (AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP):
        venv = QuadVectorEnv(task, 6, autoreset_mode=mode)
        venv.reset(seed=3)
        rng = np.random.default_rng(0)
        for _ in range(3):
            returned = venv.step(rng.uniform(-0.05, 0.05, (6, 4)))[0]
        step_obs = returned.copy()
        returned[:] = 99.0                                             # the caller's array: changing it changes nothing
        mask = np.array([False, True, False, False, True, False])
        obs, _ = venv.reset(options={"reset_mask": mask})
        np.testing.assert_array_equal(obs[~mask], step_obs[~mask])
        assert not np.isclose(obs[mask], step_obs[mask]).all()
        np.testing.assert_array_equal(obs[mask][:, 12:16], 0.0)    # fresh episodes: no previous action
        # the reset rows are what the sensors show of the new state: the true one plus bias and noise
        truth = venv.core.kinematics()[mask]
        sigma = np.array(task.sim2real.sensors.per_component("noise")) + np.array(
            task.sim2real.sensors.per_component("bias"))
        shown = np.concatenate([obs[mask][:, 0:3], obs[mask][:, 3:6], obs[mask][:, 6:9], obs[mask][:, 9:12]], 1)
        assert (np.abs(shown - truth) <= 6 * sigma + 1e-6).all()


def test_kinematics_kernel_equals_the_numpy_forms():
    """The C kinematics a reset shows, against (12) and (22)-(23) in numpy, on tumbling states.

    To the bit but for the Euler angles: numpy's arctan2 and arcsin take SIMD paths on CPUs with
    AVX-512, which differ from the C library's by an ulp or two, so those get 4 ulp."""
    rng = np.random.default_rng(7)
    sim = BatchSimulator(num_drones=32)
    sim.reset(None, position=rng.normal(size=(32, 3)), euler=rng.uniform(-3, 3, (32, 3)),
              velocity=rng.normal(size=(32, 3)), body_rates=rng.normal(size=(32, 3)))
    goal = rng.normal(size=(32, 3))
    quat = sim.qpos[:, 3:7]
    numpy_form = np.concatenate([sim.qpos[:, 0:3] - goal, euler_zyx(quat), body_velocity(quat, sim.qvel[:, 0:3]),
                                 sim.qvel[:, 3:6]], 1)
    exact = np.r_[0:3, 6:12]
    kernel = kinematics_now(sim.qpos, sim.qvel, goal)
    np.testing.assert_array_equal(kernel[:, exact], numpy_form[:, exact])
    np.testing.assert_array_max_ulp(kernel[:, 3:6], numpy_form[:, 3:6], maxulp=4)
    rows = np.array([31, 0, 7])
    np.testing.assert_array_equal(kinematics_now(sim.qpos, sim.qvel, goal, rows), kernel[rows])
    with pytest.raises(IndexError, match="rows"):
        kinematics_now(sim.qpos, sim.qvel, goal, np.array([32]))


def test_initial_state_draws_keep_their_documented_order():
    """position, euler, rates, velocity, three numbers each, one drone at a time: the stream the
    seeded episodes (and every reported run) were drawn from."""
    sampler = InitialStateSampler(position_mean=(0.5, -1, 1), position_std=(1, 2, 0.5), euler_std=(0.1, 0.2, 0.3),
                                  rate_std=(1, 1, 2), velocity_std=(0.3, 0.2, 0.1))
    for distribution in ("normal", "uniform"):
        s = dataclasses.replace(sampler, distribution=distribution)
        got, ref = np.random.default_rng(5), np.random.default_rng(5)
        for _ in range(3):
            sample = s.sample(got)
            for name, spread in (("position", s.position_std), ("euler", s.euler_std),
                                 ("body_rates", s.rate_std), ("velocity", s.velocity_std)):
                z = ref.uniform(-1.0, 1.0, 3) if distribution == "uniform" else \
                    np.clip(ref.standard_normal(3), -s.clip, s.clip)
                want = z * np.asarray(spread) + (np.asarray(s.position_mean) if name == "position" else 0.0)
                np.testing.assert_array_equal(sample[name], want, err_msg=f"{distribution} {name}")


def test_dm_control_refuses_a_nan_action_naming_it_and_steps_nothing():
    env = suite.load("quadcopter", "goal3d", task_kwargs={"random": 2})
    env.reset()
    qpos = env.physics.data.qpos.copy()
    previous = env.task.previous_action.copy()
    with pytest.raises(ValueError, match=r"NaN or inf at index \(0, 2\)"):
        env.step(np.array([0.0, 0.0, np.nan, 0.0]))
    np.testing.assert_array_equal(env.physics.data.qpos, qpos)
    np.testing.assert_array_equal(env.task.previous_action, previous)
    with pytest.raises(ValueError, match=r"action must have shape \(4,\)"):
        env.step(np.zeros(3))


# ---- TorchRL ----------------------------------------------------------------------------------

@pytest.mark.parametrize("task", TASKS)
def test_torchrl_check_env_specs(task):
    env = quad_mj.make_torchrl_env(task, 4, seed=0)
    check_env_specs(env)
    assert env.batch_size == torch.Size([4])


def test_torchrl_partial_reset_touches_only_masked_rows():
    env = quad_mj.make_torchrl_env("pitch", 4, seed=0)
    td = env.reset()
    td["action"] = torch.full((4, 2), 0.5)
    for _ in range(5):
        td = env.step(td)["next"].clone().set("action", torch.full((4, 2), 0.5))
    before_obs, before_qpos = td["observation"].clone(), env.core.sim.qpos.copy()
    mask = torch.tensor([[False], [True], [False], [False]])
    out = env.reset(td.clone().set("_reset", mask))
    np.testing.assert_array_equal(env.core.sim.qpos[[0, 2, 3]], before_qpos[[0, 2, 3]])
    assert not np.array_equal(env.core.sim.qpos[1], before_qpos[1])
    torch.testing.assert_close(out["observation"][[0, 2, 3]], before_obs[[0, 2, 3]], rtol=0, atol=0)
    np.testing.assert_array_equal(out["observation"][1].numpy(), env.core.observe()[1])
    assert torch.all(out["observation"][1, 12:] == 0)


# ---- one core: bit-for-bit equivalence ---------------------------------------------------------

@pytest.mark.parametrize("task", ("pitch", "goal3d"))
def test_batched_row_reproduces_single_env_bit_for_bit(task):
    seed, n, k, steps = 11, 6, 4, 400
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps, n, get_task(task).action_dim)).astype(np.float32)
    batched = quad_mj.make_torchrl_env(task, n, seed=seed)
    td = batched.reset()
    single = QuadEnv(task, row_offset=k)
    obs_single, _ = single.reset(seed=seed)
    np.testing.assert_array_equal(td["observation"][k].numpy(), obs_single)
    for t in range(steps):
        td["action"] = torch.from_numpy(actions[t])
        nxt = batched.step(td)["next"]
        obs_single, rew, term, trunc, info = single.step(actions[t, k])
        np.testing.assert_array_equal(nxt["observation"][k].numpy(), obs_single)
        assert nxt["reward"][k].item() == np.float32(rew)
        assert bool(nxt["terminated"][k]) == term and bool(nxt["truncated"][k]) == trunc
        if term or trunc:
            break
        td = nxt.clone()


def test_dm_control_and_batched_core_share_the_physics_bit_for_bit():
    env = suite.load("quadcopter", "goal3d", task_kwargs={"random": 5})
    env.reset()
    physics, task = env.physics, env.task
    core = QuadTaskCore("goal3d", 3, seed=0)
    core.reset()
    core.goal[1] = task.goal
    core.sim.qpos[1], core.sim.qvel[1] = physics.data.qpos, physics.data.qvel
    core.sim.act[1] = physics.data.act
    rng = np.random.default_rng(2)
    for _ in range(300):
        a = rng.uniform(-1, 1, (3, 4))
        ts = env.step(a[1])
        obs, rew, *_ = core.step(a)
        np.testing.assert_array_equal(np.concatenate(list(ts.observation.values())), obs[1])
        assert ts.reward == rew[1]
        if ts.last():
            break
    np.testing.assert_array_equal(physics.data.qpos, core.sim.qpos[1])


# ---- episode ends and bad input -----------------------------------------------------------------

def test_success_is_truncation_after_dwell():
    task = get_task("hover").with_options(
        initial_state=InitialStateSampler(position_mean=(0, 0, 1.0), position_std=(0, 0, 0)),
        dwell_time=0.5)
    core = QuadTaskCore(task, 2, seed=0)
    core.reset()
    for step in range(1, 101):
        obs, rew, term, trunc, info = core.step(np.zeros((2, 1)))
        if step < 100:
            assert not (term | trunc).any()
    assert trunc.all() and not term.any() and (info["end_reason"] == EndReason.SUCCESS).all()


@pytest.mark.parametrize("dwell, ends_at", [("0.5", 0.5), ("inf", None)])
def test_env_dwell_time_sets_when_a_held_goal_ends_training_episodes(dwell, ends_at):
    """``env.dwell_time``: inf keeps a drone in its goal ball flying to the horizon, as evaluations do."""
    task = train_task(load_config(["task=hover", f"env.dwell_time={dwell}"])).with_options(
        initial_state=InitialStateSampler(position_mean=(0, 0, 1.0), position_std=(0, 0, 0)), horizon=1.0)
    core = QuadTaskCore(task, 2, seed=0)
    core.reset()
    decisions = round((ends_at or task.horizon) / (task.control_period * task.action_repeat))
    for step in range(1, 2 * decisions):
        *_, term, trunc, info = core.step(np.zeros((2, 1)))
        if (term | trunc).any():
            break
    assert not term.any() and trunc.all()
    assert step == decisions
    assert (info["end_reason"] == (EndReason.SUCCESS if ends_at else EndReason.TIME_LIMIT)).all()


def test_out_of_bounds_is_terminal():
    task = get_task("hover").with_options(
        initial_state=InitialStateSampler(position_mean=(0, 0, 1.0), position_std=(0, 0, 0)))
    core = QuadTaskCore(task, 1, seed=0)
    core.reset()
    for _ in range(2000):
        obs, rew, term, trunc, info = core.step(np.ones((1, 1)))  # full thrust: climbs away
        if term[0] or trunc[0]:
            break
    assert term[0] and info["end_reason"][0] == EndReason.OUT_OF_BOUNDS
    assert info["distance"][0] > task.bounds.max_position_error


def test_bad_actions_raise_and_lose_nothing():
    core = QuadTaskCore("pitch", 3, seed=0)
    core.reset()
    core.step(np.full((3, 2), 0.3))
    qpos, steps = core.sim.qpos.copy(), core.step_count.copy()
    with pytest.raises(ValueError, match="NaN or inf"):
        core.step(np.array([[0.0, 0.0], [np.nan, 0.0], [0.0, 0.0]]))
    with pytest.raises(ValueError, match="shape"):
        core.step(np.zeros((3, 4)))
    with pytest.raises(ValueError, match="shape"):
        QuadEnv("pitch").step(np.zeros(3))
    np.testing.assert_array_equal(core.sim.qpos, qpos)
    np.testing.assert_array_equal(core.step_count, steps)
    history = QuadTaskCore(get_task("pitch").with_options(action_history=2), 3, seed=0)
    history.reset()
    history.step(np.full((3, 2), 0.3))
    history.step(np.full((3, 2), -0.2))
    kept = history.action_history.copy(), history.previous_action.copy(), history.end_observation()
    with pytest.raises(ValueError, match="NaN or inf"):
        history.step(np.array([[0.0, 0.0], [0.0, np.inf], [0.0, 0.0]], np.float32))
    for before, now in zip(kept, (history.action_history, history.previous_action, history.end_observation())):
        np.testing.assert_array_equal(now, before)
    assert np.any(kept[0] != 0)                # the history had moved before the refused action
    with pytest.raises(ValueError, match="unknown task"):
        QuadTaskCore("loop", 1)


def test_a_diverging_drone_ends_only_its_own_episode():
    def run(poison):
        core = QuadTaskCore("goal3d", 4, seed=3)
        core.reset()
        rng = np.random.default_rng(0)
        out = []
        for t in range(40):
            if poison and t == 20:
                core.sim.qvel[2, 3] = np.inf
            out.append(core.step(rng.uniform(-0.2, 0.2, (4, 4))))
        return core, out
    clean_core, clean = run(False)
    core, poisoned = run(True)
    obs, rew, term, trunc, info = poisoned[20]
    assert term[2] and info["end_reason"][2] == EndReason.NON_FINITE and rew[2] == 0.0
    assert np.isfinite(obs).all()
    for t in range(40):
        for i in (0, 1, 3):
            np.testing.assert_array_equal(poisoned[t][0][i], clean[t][0][i])
    core.reset([2])
    assert not core.sim.diverged().any()


def test_user_defined_task_without_editing_the_package():
    far = dataclasses.replace(get_task("pitch"), name="pitch_far", goal=FixedGoal((2.0, 0.0, 1.0)))
    env = quad_mj.make_torchrl_env(far, 2, seed=0)
    env.reset()
    core_goal = env.core.goal
    np.testing.assert_array_equal(core_goal, [[2.0, 0.0, 1.0]] * 2)
    dm = suite.load("quadcopter", far, task_kwargs={"random": 0})
    assert dm.reset().observation["position_error"].shape == (3,)
    with pytest.raises(ValueError, match="channels"):
        dataclasses.replace(far, channels=(0, 0))


def test_rotor_speed_observation_option():
    task = get_task("goal3d").with_options(rotor_speed_observation=True)
    env = QuadEnv(task)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (20,) and env.observation_space.shape == (20,)
    np.testing.assert_allclose(obs[16:], 0.0, atol=1e-6)  # at hover speed after reset
    obs, *_ = env.step(np.array([1.0, 0.0, 0.0, 0.0]))
    assert (obs[16:] > 0).all()



def test_position_error_clip_changes_only_the_observed_error():
    plain = QuadTaskCore("goal3d", 64, seed=3)
    clipped = QuadTaskCore(get_task("goal3d").with_options(position_error_clip=0.5), 64, seed=3)
    obs_p, obs_c = plain.reset(), clipped.reset()
    rng = np.random.default_rng(0)
    for _ in range(20):
        error = plain.sim.qpos[:, 0:3] - plain.goal  # the true error, recomputed here
        norm = np.linalg.norm(error, axis=1)
        assert (norm > 0.5).sum() > 10
        expected = np.where(norm[:, None] > 0.5, 0.5 * error / norm[:, None], error)
        np.testing.assert_allclose(obs_c[:, 0:3], expected, rtol=1e-6, atol=1e-7)
        np.testing.assert_array_equal(obs_c[:, 3:], obs_p[:, 3:])
        a = rng.uniform(-0.05, 0.05, (64, 4))
        obs_p, r_p, term_p, trunc_p, _ = plain.step(a)
        obs_c, r_c, term_c, trunc_c, _ = clipped.step(a)
        np.testing.assert_array_equal(r_c, r_p)  # the reward sees the true distance
        np.testing.assert_array_equal(term_c, term_p)
    env = suite.load("quadcopter", "goal3d", task_kwargs={"random": 5})
    env.task.task = clipped.task
    ts = env.reset()
    err = env.physics.position() - env.task.goal
    np.testing.assert_allclose(ts.observation["position_error"], err * min(1.0, 0.5 / np.linalg.norm(err)),
                               rtol=1e-6)
    with pytest.raises(ValueError, match="position_error_clip must be > 0"):
        get_task("goal3d").with_options(position_error_clip=0.0)

# ---- action repeat ----------------------------------------------------------------------------

def test_action_repeat_equals_held_actions_with_summed_rewards():
    k = 10
    repeated = QuadTaskCore(get_task("goal3d").with_options(action_repeat=k), 3, seed=5)
    plain = QuadTaskCore("goal3d", 3, seed=5)
    repeated.reset(), plain.reset()
    rng = np.random.default_rng(0)
    for _ in range(20):
        action = rng.uniform(-0.3, 0.3, (3, 4))
        obs_r, rew_r, term_r, trunc_r, info_r = repeated.step(action)
        total, terms = 0.0, 0.0
        for _ in range(k):
            obs_p, rew_p, term_p, trunc_p, info_p = plain.step(action)
            total, terms = total + rew_p, terms + info_p["reward/attitude"]
        np.testing.assert_array_equal(obs_r, obs_p)
        np.testing.assert_allclose(rew_r, total, rtol=1e-12)
        np.testing.assert_allclose(info_r["reward/attitude"], terms, rtol=1e-12)
        assert not (term_r | trunc_r).any()


def test_action_repeat_stops_each_drone_at_the_period_that_ends_it():
    # drone 0 climbs out of bounds at full thrust; drone 1 idles at hover
    task = get_task("hover").with_options(
        initial_state=InitialStateSampler(position_mean=(0, 0, 1.0), position_std=(0, 0, 0)),
        action_repeat=7)
    plain_task = task.with_options(action_repeat=1)
    repeated, plain = QuadTaskCore(task, 2, seed=0), QuadTaskCore(plain_task, 2, seed=0)
    repeated.reset(), plain.reset()
    action = np.array([[1.0], [0.0]])
    history = []
    for _ in range(7 * 400):
        history.append(plain.step(action))
        if history[-1][2][0]:
            break
    end = len(history)              # the control period that ended drone 0
    assert history[-1][4]["end_reason"][0] == EndReason.OUT_OF_BOUNDS and end % 7 != 0
    for _ in range(end // 7 + 1):
        obs, rew, term, trunc, info = repeated.step(action)
    assert term[0] and not term[1] and info["end_reason"][0] == EndReason.OUT_OF_BOUNDS
    np.testing.assert_array_equal(obs[0], history[-1][0][0])
    expected = sum(h[1][0] for h in history[7 * (end // 7):])
    np.testing.assert_allclose(rew[0], expected, rtol=1e-12)


def test_action_repeat_flights_are_recorded_per_control_period():
    task = get_task("pitch").with_options(action_repeat=5)
    calls = []

    def policy(obs):
        calls.append(obs.copy())
        return np.full((obs.shape[0], 2), 0.1 * len(calls))

    from quad_mj.eval.rollouts import fly_batch
    rec = fly_batch(policy, task, [np.zeros(3)], np.array([1.0, 0, 1.0]), 0.5)
    assert rec["action"].shape[0] == 100 and len(calls) == 20
    np.testing.assert_allclose(rec["action"][:5, 0], 0.1)     # held for 5 periods
    np.testing.assert_allclose(rec["action"][5:10, 0], 0.2)


@pytest.mark.parametrize("bad", [0, -1, 2.5, True])
def test_action_repeat_rejects_bad_values(bad):
    with pytest.raises(ValueError, match="action_repeat"):
        get_task("pitch").with_options(action_repeat=bad)


@pytest.mark.parametrize("task", TASKS)
def test_dm_control_with_action_repeat_equals_the_gym_env(task):
    """dm_control steps one decision per agent step (n_sub_steps = action_repeat) through the
    batched env's bookkeeping: the same observations, summed rewards and episode end as the
    gymnasium env on the same start, to the bit."""
    t = get_task(task).with_options(action_repeat=4)
    denv = suite.load("quadcopter", t, task_kwargs={"random": 2})
    genv = QuadEnv(t)
    ts = denv.reset()
    genv.reset(seed=0)
    genv.core.sim.qpos[0], genv.core.sim.qvel[0] = denv.physics.data.qpos, denv.physics.data.qvel
    genv.core.goal[0] = denv.task.goal
    rng = np.random.default_rng(1)
    for _ in range(60):
        action = rng.uniform(-0.4, 0.4, t.action_dim)
        ts = denv.step(action)
        obs, reward, terminated, truncated, info = genv.step(action)
        np.testing.assert_array_equal(np.concatenate(list(ts.observation.values())), obs)
        assert ts.reward == reward
        if terminated or truncated:
            assert ts.last() and ts.discount == (0.0 if terminated else 1.0)
            break
    assert denv.physics.data.time == pytest.approx(genv.core.sim.time[0])


def test_wider_starts_draw_l2fs_rotation_and_rotor_speeds_after_the_documented_stream():
    """rotation_max: an angle uniform in [0, max] about a uniform axis (checked through the
    rotation matrix of the Euler angles the sampler returns); rotor_speed: each rotor in
    [low, high] x hover. The position, rate and velocity draws come first, as without them."""
    base = InitialStateSampler(position_mean=(0, 0, 1), position_std=(1, 1, 1), rate_std=(1, 1, 1),
                               velocity_std=(1, 1, 1), distribution="uniform")
    wide = dataclasses.replace(base, rotation_max=1.0, rotor_speed=(0.2, 0.7))
    angles, axes = [], []
    for seed in range(400):
        plain, drawn = base.sample(np.random.default_rng(seed)), wide.sample(np.random.default_rng(seed), 1000.0)
        for key in ("position", "body_rates", "velocity"):
            np.testing.assert_array_equal(drawn[key], plain[key])
        assert drawn["rotor_rpm"].shape == (4,) and np.all((drawn["rotor_rpm"] >= 200) & (drawn["rotor_rpm"] <= 700))
        phi, theta, psi = drawn["euler"]                  # R = Rz(psi) Ry(theta) Rx(phi), written out
        cx, sx, cy, sy, cz, sz = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
        rot = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]]) @ np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]]) \
            @ np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
        angle = np.arccos(np.clip((np.trace(rot) - 1) / 2, -1, 1))
        angles.append(angle)
        axes.append(np.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]]) / (2 * np.sin(angle)))
    angles = np.array(angles)
    assert angles.max() <= 1.0 + 1e-9 and angles.max() > 0.97
    assert abs(np.mean(angles) - 0.5) < 0.05            # uniform in [0, 1]
    assert np.all(np.abs(np.mean(axes, axis=0)) < 0.1)  # no preferred axis
    with pytest.raises(ValueError, match="hover_rpm"):
        wide.sample(np.random.default_rng(0))
    with pytest.raises(ValueError, match="euler_std"):
        dataclasses.replace(wide, euler_std=(0.1, 0.1, 0.1))
    with pytest.raises(ValueError, match="rotor_speed"):
        dataclasses.replace(wide, rotor_speed=(0.7, 0.2))


def test_env_initial_state_sets_the_training_starts_and_the_suites_keep_the_tasks():
    from quad_mj.eval.evaluation import suite_task
    task = train_task(load_config(["task=goal3d", "env.airframe=crazyflie",
                                   "env.initial_state={rotation_max: 1.0, rotor_speed: [0.2, 0.7]}"]))
    assert task.initial_state.rotation_max == 1.0 and task.initial_state.euler_std == (0.0, 0.0, 0.0)
    assert task.initial_state.rate_std == get_task("goal3d").initial_state.rate_std
    core = QuadTaskCore(task, 16, airframe=get_airframe("crazyflie"), seed=3)
    core.reset()
    hover = core.airframe.hover_rpm
    assert np.all(core.sim.rotor_rpm >= 0.2 * hover - 1e-6) and np.all(core.sim.rotor_rpm <= 0.7 * hover + 1e-6)
    assert np.ptp(core.sim.rotor_rpm) > 0.2 * hover       # drawn per rotor, not one speed for all
    for suite_name in ("nominal", "robust"):
        assert suite_task(task, suite_name).initial_state == get_task("goal3d").initial_state
    with pytest.raises(ValueError, match=r"env.initial_state has unknown keys \['tilt'\]"):
        train_task(load_config(["task=goal3d", "env.initial_state={tilt: 1.0}"]))


def test_train_starts_curriculum_ramps_the_share_of_wide_starts_and_needs_them():
    from quad_mj.rl.curriculum import starts_curriculum_of
    from quad_mj.rl.train_env import make_train_env

    wide = "env.initial_state={rotation_max: 1.0, rotor_speed: [0.2, 0.7]}"
    cfg = load_config(["task=goal3d", "env.airframe=crazyflie", wide, "env.num_envs=400", "collector.frames_per_batch=400",
                       "train.starts_curriculum={share_from: 0.0, env_steps: 1000}"])
    task = train_task(cfg)
    curriculum = starts_curriculum_of(cfg)
    assert curriculum.easy == train_task(load_config(["task=goal3d", "env.airframe=crazyflie"])).initial_state
    assert curriculum.easy.rotor_speed is None and task.initial_state.rotor_speed == (0.2, 0.7)
    hover = get_airframe("crazyflie").hover_rpm

    def wide_share(progress):
        env = make_train_env(cfg, task, starts_curriculum=starts_curriculum_of(cfg, offset={"env_steps": progress}))
        env.reset()
        rpm = env.base_env.core.sim.rotor_rpm
        at_hover = np.all(np.abs(rpm - hover) < 1e-6 * hover, axis=1)
        in_wide = np.all((rpm >= 0.2 * hover - 1e-6) & (rpm <= 0.7 * hover + 1e-6), axis=1)
        assert np.all(at_hover | in_wide)              # each start is one sampler's or the other's
        return float(in_wide.mean())

    assert wide_share(0) == 0.0                        # share_from 0: the task's own starts only
    assert wide_share(1000) == 1.0                     # the ramp's end: env.initial_state's only
    assert 0.4 < wide_share(500) < 0.6                 # halfway: 400 drones, one draw each
    with pytest.raises(ValueError, match="train.starts_curriculum ramps in the starts of env.initial_state"):
        starts_curriculum_of(load_config(["task=goal3d", "train.starts_curriculum={share_from: 0.0, env_steps: 10}"]))
    with pytest.raises(ValueError, match=r"train.starts_curriculum needs share_from in \[0, 1\]"):
        starts_curriculum_of(load_config(["task=goal3d", wide, "train.starts_curriculum={share_from: 2, env_steps: 10}"]))
