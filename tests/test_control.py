"""The cascaded baseline controller: design checks, interface, and flights on every task."""

import numpy as np
import pytest

from quad_mj.sim.airframe import Airframe
from quad_mj.eval.control import CascadedController, chain_poles, nested_poles, place_chain
from quad_mj.sim.physics import Simulator
from quad_mj.eval.rollouts import episodes, fly_batch, fly_to_goal, sample_starts
from quad_mj.tasks.task import GOAL3D, HOVER, PITCH, observation

TM = Airframe().motor_time_constant


def _final_ok(ep, tol=0.1):
    assert not ep["crashed"], f"out of bounds / diverged (end_reason {ep['end_reason']})"
    assert ep["distance"][-1] < tol, f"final error {ep['distance'][-1]:.3f} m"


# ---- design ----------------------------------------------------------------------------------

@pytest.mark.parametrize("poles", [(-1.0,) * 4, (-2 + 1.5j, -2 - 1.5j, -2.5, -2.5),
                                   (-3 + 2j, -3 - 2j), (-2.0, -2.0)])
def test_place_chain_places_the_poles_including_the_lag(poles):
    gains, extra = place_chain(poles, TM)
    assert np.all(gains > 0)
    assert extra.real == pytest.approx(-1 / TM - np.sum(poles).real)
    got = np.sort_complex(chain_poles(gains, TM))
    want = np.sort_complex(np.append(np.asarray(poles, complex), extra))
    np.testing.assert_allclose(got, want, atol=2e-3)  # repeated roots are ill-conditioned


def test_place_chain_rejects_poles_too_fast_for_the_lag():
    with pytest.raises(ValueError, match="too fast"):
        place_chain((-4.0,) * 4, TM)   # sum -16 < -1/Tm = -13.2


@pytest.mark.parametrize("task", [HOVER, PITCH, GOAL3D])
def test_default_cascades_and_all_their_inner_loops_are_stable(task):
    c = CascadedController(task)
    for gains in (c.k_xy, c.k_z, c.k_yaw):
        for poles in nested_poles(gains, TM):
            assert np.max(poles.real) < -0.1


# ---- interface -------------------------------------------------------------------------------

def _random_obs(task, n, rng, dim=16):
    obs = np.zeros((n, dim), np.float32)
    obs[:, 0:3] = rng.normal(0, 2, (n, 3))
    obs[:, 3:6] = rng.normal(0, 0.2, (n, 3))
    obs[:, 6:9] = rng.normal(0, 1, (n, 3))
    obs[:, 9:12] = rng.normal(0, 0.5, (n, 3))
    obs[:, 12:16] = rng.uniform(-1, 1, (n, 4))
    if dim == 20:
        obs[:, 16:20] = rng.normal(0, 0.05, (n, 4))
    return obs


@pytest.mark.parametrize("task", [HOVER, PITCH, GOAL3D])
def test_shapes_bounds_and_batched_equals_rowwise(task):
    rng = np.random.default_rng(0)
    c = CascadedController(task)
    obs = _random_obs(task, 9, rng)
    batch = c(obs)
    assert batch.shape == (9, task.action_dim)
    assert np.all(np.abs(batch) <= 1.0)
    rows = np.stack([c(o) for o in obs])
    assert c(obs[0]).shape == (task.action_dim,)
    np.testing.assert_allclose(batch, rows, rtol=0, atol=1e-12)
    # the optional rotor-speed observation (20 entries) is accepted and changes nothing
    obs20 = np.concatenate([obs, rng.normal(0, 0.05, (9, 4)).astype(np.float32)], -1)
    np.testing.assert_array_equal(c(obs20), batch)
    c.reset()


def test_locked_channels_are_not_used():
    rng = np.random.default_rng(1)
    obs = _random_obs(PITCH, 5, rng).astype(np.float64)
    c = CascadedController(PITCH)
    full = c.full_action(obs[:, 0:3], obs[:, 3:6], obs[:, 6:9], obs[:, 9:12])
    assert np.all(full[:, [1, 3]] == 0)                 # roll and yaw torque locked
    np.testing.assert_array_equal(c(obs), full[:, [0, 2]])
    full = CascadedController(HOVER).full_action(obs[:, 0:3], obs[:, 3:6], obs[:, 6:9], obs[:, 9:12])
    assert np.all(full[:, 1:] == 0)


def test_bad_input_and_unknown_gain():
    c = CascadedController(PITCH)
    with pytest.raises(ValueError, match="obs_dim"):
        c(np.zeros(15))
    with pytest.raises(ValueError, match="NaN"):
        c(np.full(16, np.nan))
    with pytest.raises(TypeError, match="unknown gain"):
        CascadedController(PITCH, kp=1.0)
    with pytest.raises(ValueError, match="poles"):
        CascadedController(PITCH, xy_poles=(1.0, -1.0, -1.0, -1.0))


# ---- flights ---------------------------------------------------------------------------------

def test_hover_three_starts():
    starts = [(0.0, 0.0, 0.0), (1.0, 0.0, -1.5), (-0.5, 0.0, 2.5)]
    goals = [(x, y, 1.0) for x, y, _ in starts]
    rec = fly_batch(CascadedController(HOVER), HOVER, starts, goals, 8.0)
    for ep in episodes(rec):
        _final_ok(ep, 0.01)
        assert np.all(ep["full_action"][:, 1:] == 0)


def test_pitch_three_starts_including_nominal():
    starts = [(0.0, 0.0, 0.0), (-1.0, 0.0, 2.0), (1.5, 0.0, -0.5)]
    rec = fly_batch(CascadedController(PITCH), PITCH, starts, (1.0, 0.0, 1.0), 15.0)
    for ep in episodes(rec):
        _final_ok(ep, 0.02)
        assert ep["action"].shape[1] == 2
        assert np.all(ep["full_action"][:, [1, 3]] == 0)
        assert np.max(np.abs(ep["position"][:, 1])) < 1e-6      # stays in the x-z plane
        assert np.max(np.abs(ep["euler"][:, [0, 2]])) < 1e-6   # no roll, no yaw
        assert np.max(np.abs(ep["euler"][:, 1])) < PITCH.bounds.max_tilt


def test_goal3d_random_pairs_with_initial_attitude_and_rates():
    starts, goals = sample_starts(GOAL3D, 3, seed=7)
    assert all(np.all(s["euler"] != 0) and np.all(s["body_rates"] != 0) for s in starts)
    rec = fly_batch(CascadedController(GOAL3D), GOAL3D, starts, goals, 10.0)
    for ep in episodes(rec):
        _final_ok(ep, 0.02)
        assert abs(ep["euler"][-1, 2]) < 0.01   # heading brought back to 0


def test_fly_to_goal_matches_a_hand_loop_on_the_simulator():
    """fly_to_goal() is Simulator + task.mixer + tasks.observation, nothing else."""
    c = CascadedController(PITCH)
    ep = fly_to_goal(c, PITCH, (0.0, 0.0, 0.0), (1.0, 0.0, 1.0), 1.0)
    sim = Simulator(mixer=PITCH.mixer())
    sim.reset(position=(0.0, 0.0, 0.0))
    previous = np.zeros(4)
    goal = np.array([1.0, 0.0, 1.0])
    positions = [sim.state().position]
    for _ in range(200):
        s = sim.state()
        obs = observation(s.position - goal, s.euler, s.body_velocity, s.body_rates, previous)
        action = c(obs)
        sim.step_action(action)
        previous = np.zeros(4)
        previous[list(PITCH.channels)] = np.clip(action, -1, 1)
        positions.append(sim.state().position)
    np.testing.assert_array_equal(ep["position"], np.array(positions))
    assert ep["time"][-1] == pytest.approx(1.0)


def test_sample_starts_are_the_envs_episodes():
    from quad_mj.envs.core import QuadTaskCore

    core = QuadTaskCore(PITCH, 4, seed=3)
    core.reset()
    starts, goals = sample_starts(PITCH, 4, seed=3)
    np.testing.assert_array_equal(core.goal, goals)
    np.testing.assert_array_equal(core.state().position, np.stack([s["position"] for s in starts]))


def test_fly_batch_matches_the_env_core_step_for_step():
    from quad_mj.envs.core import QuadTaskCore

    c = CascadedController(GOAL3D)
    core = QuadTaskCore(GOAL3D, 3, seed=11)
    obs = core.reset()
    positions = [core.state().position]
    for _ in range(100):
        obs, *_ = core.step(c(obs))
        positions.append(core.state().position)
    starts, goals = sample_starts(GOAL3D, 3, seed=11)
    rec = fly_batch(c, GOAL3D, starts, goals, 0.5)
    np.testing.assert_array_equal(rec["position"], np.array(positions))
