"""The visual scene (quad_mj.sim.model.add_scene): what a dm_control render shows, and that it is
visual only (no contacts, the dynamics bit for bit unchanged).

The render tests run in one child process with ``MUJOCO_GL`` set to a software GL backend that
works here (``egl``, else ``osmesa``; MuJoCo and dm_control pick their GL when first imported,
so the parent, which runs with whatever ``MUJOCO_GL`` CI sets, cannot render itself); they skip,
saying why, only where neither backend loads.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from quad_mj.sim import model as qm
from quad_mj import suite
from quad_mj.sim.airframe import Airframe
from quad_mj.envs.gym_env import QuadEnv
from quad_mj.tasks.task import get_task
from quad_mj.viz import video

TASKS = ("hover", "pitch", "goal3d")
SEEDS = {"hover": 0, "pitch": 5, "goal3d": 1}     # goal3d and pitch: the goal in the chase view, clear of the drone
HEIGHT, WIDTH = 480, 640
BACKENDS = ("egl", "osmesa")
GREEN_MARGIN = 20          # [0..255]: "greener than red and blue" by at least this much


# ---- the model: visual only --------------------------------------------------------------------

def scene_model(**kwargs) -> mujoco.MjModel:
    return qm.build_model(scene=True, **kwargs)


def test_scene_elements_are_there_and_visual_only():
    m = scene_model()
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, qm.FLOOR_GEOM)
    goal = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, qm.GOAL_BODY)
    marker = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, qm.GOAL_GEOM)
    assert min(floor, goal, marker) >= 0
    assert m.geom_type[floor] == mujoco.mjtGeom.mjGEOM_PLANE and m.geom_matid[floor] >= 0
    assert m.geom_pos[floor, 2] == qm.SCENE_FLOOR_HEIGHT
    assert m.body_mocapid[goal] == 0 and m.nmocap == 1 and m.geom_bodyid[marker] == goal
    assert m.geom_type[marker] == mujoco.mjtGeom.mjGEOM_SPHERE and m.geom_size[marker, 0] == 0.10
    assert 0.3 <= m.geom_rgba[marker, 3] <= 0.4                       # translucent
    assert m.geom_rgba[marker, 1] > max(m.geom_rgba[marker, [0, 2]])  # green
    assert (m.geom_contype == 0).all() and (m.geom_conaffinity == 0).all()
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT   # <flag contact="disable"/>
    assert m.ntex == 2 and mujoco.mjtTexture.mjTEXTURE_SKYBOX in m.tex_type
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, qm.OVERVIEW_CAMERA) >= 0
    visible = mujoco.MjvOption().geomgroup                           # the groups drawn by default
    assert visible[m.geom_group[floor]] and visible[m.geom_group[marker]]
    # the default (training, batched) model is built without it
    plain = qm.build_model()
    assert plain.nmocap == 0 and plain.ntex == 0 and (plain.nbody, plain.ngeom) == (m.nbody - 1, m.ngeom - 2)


def test_dm_control_physics_has_the_scene_and_the_goal_marker_follows_the_goal():
    for task in TASKS:
        env = suite.load("quadcopter", task, task_kwargs={"random": 3})
        for _ in range(2):
            env.reset()
            physics = env.physics
            assert physics.model.nmocap == 1
            np.testing.assert_array_equal(physics.data.mocap_pos[0], env.task.goal)
            np.testing.assert_array_equal(physics.named.data.xpos[qm.GOAL_BODY], env.task.goal)
            assert physics.named.model.geom_size[qm.GOAL_GEOM][0] == env.task.task.goal_radius


def test_goal_marker_takes_the_task_goal_radius():
    task = get_task("pitch").with_options(goal_radius=0.25)
    env = suite.load("quadcopter", task, task_kwargs={"random": 0})
    env.reset()
    assert env.physics.named.model.geom_size[qm.GOAL_GEOM][0] == 0.25
    assert env.physics.named.model.geom_rbound[qm.GOAL_GEOM] == 0.25


def fall(physics, seconds: float) -> int:
    """Rotors at their minimum speed for ``seconds``; returns the most contacts seen in a step."""
    physics.set_rpm_command(np.zeros(4))                      # clamped to rpm_min: falls
    most = 0
    for _ in range(int(round(seconds / physics.model.opt.timestep))):
        physics.step()
        most = max(most, int(physics.data.ncon))
    return most


@pytest.mark.parametrize("contacts", ["as built", "flag enabled"])
def test_the_drone_falls_through_the_floor_without_contact(contacts):
    env = suite.load("quadcopter", "hover", task_kwargs={"random": 0})
    env.reset()
    physics = env.physics
    if contacts == "flag enabled":   # even with MuJoCo's contact flag on, no geom may collide
        physics.model.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    physics.set_state(position=[0.0, 0.0, qm.SCENE_FLOOR_HEIGHT + 0.5], euler=np.zeros(3),
                      velocity=np.zeros(3), body_rates=np.zeros(3))
    physics.forward()
    assert fall(physics, 2.0) == 0 and physics.data.ncon == 0
    assert physics.position()[2] < qm.SCENE_FLOOR_HEIGHT - 1.0       # went through it
    assert physics.data.qvel[2] < -5.0                               # unslowed (free fall ~ -9 m/s)


def test_dynamics_are_bit_identical_with_and_without_the_scene():
    rng = np.random.default_rng(0)
    for motor_model in ("rpm", "thrust"):
        plain, scene = qm.build_model(motor_model=motor_model), scene_model(motor_model=motor_model)
        datas = [mujoco.MjData(plain), mujoco.MjData(scene)]
        for m, d in zip((plain, scene), datas):
            mujoco.mj_resetDataKeyframe(m, d, 0)
            d.qvel[3:6] = [0.5, -0.3, 0.8]               # tumbling: the gyroscopic torque is on
        lo, hi = plain.actuator_ctrlrange[:, 0], plain.actuator_ctrlrange[:, 1]
        for step in range(3000):
            if step % 20 == 0:
                ctrl = rng.uniform(lo, hi)
            for m, d in zip((plain, scene), datas):
                d.ctrl[:] = ctrl
                mujoco.mj_step(m, d)
        a, b = datas
        assert np.abs(a.qpos[:3] - [0.0, 0.0, 1.0]).max() > 0.1 and abs(a.qpos[3]) < 0.999   # it flew
        for field in ("qpos", "qvel", "act", "qacc", "time"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)


def test_dm_control_env_flies_bit_identically_to_a_model_without_the_scene():
    env = suite.load("quadcopter", "goal3d", task_kwargs={"random": 4})
    env.reset()
    physics = env.physics
    plain = qm.build_model()
    d = mujoco.MjData(plain)
    d.qpos[:], d.qvel[:], d.act[:] = physics.data.qpos, physics.data.qvel, physics.data.act
    rng = np.random.default_rng(1)
    for steps in range(1, 201):
        ts = env.step(0.3 * rng.uniform(-1, 1, 4))
        d.ctrl[:] = physics.data.ctrl                 # the command the task just gave the scene model
        while d.time < physics.data.time:             # as many mj_steps as the env took
            mujoco.mj_step(plain, d)
        assert d.time == physics.data.time
        np.testing.assert_array_equal(physics.data.qpos, d.qpos)
        np.testing.assert_array_equal(physics.data.act, d.act)
        if ts.last():
            break
    assert steps >= 50 and physics.model.nmocap == 1


def test_video_scene_is_the_shared_scene():
    position = np.stack([np.linspace(-0.5, 1.0, 50), np.zeros(50), np.linspace(0.2, 1.0, 50)], 1)
    goal = np.array([1.0, 0.0, 1.0])
    m = video.build_scene(Airframe(), position, goal)
    body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, qm.GOAL_BODY)
    np.testing.assert_array_equal(m.body_pos[body], goal)
    assert m.body_mocapid[body] >= 0
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, qm.FLOOR_GEOM)
    assert m.geom_pos[floor, 2] == pytest.approx(-0.1)                 # below the flight's lowest point
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "side") >= 0
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "quad_mj_path0") >= 0
    assert (m.geom_contype == 0).all() and (m.geom_conaffinity == 0).all()


# ---- rendering (in a child process with a software GL) -----------------------------------------

def focal(physics, camera: str) -> float:
    """The focal length [pixels] of ``camera`` in a HEIGHT-pixel-high image."""
    return 0.5 * HEIGHT / math.tan(math.radians(float(physics.named.model.cam_fovy[camera])) / 2)


def project(physics, camera: str, point) -> tuple[float, float, float]:
    """(column, row, depth) of world ``point`` in a HEIGHT x WIDTH image from ``camera``: the
    pinhole model from the camera's pose (cam_xpos, cam_xmat: x right, y up, looking along -z)
    and its vertical field of view."""
    pos = physics.named.data.cam_xpos[camera]
    rot = physics.named.data.cam_xmat[camera].reshape(3, 3)
    local = rot.T @ (np.asarray(point, dtype=float) - pos)
    depth = -local[2]
    f = focal(physics, camera)
    return WIDTH / 2 + f * local[0] / depth, HEIGHT / 2 - f * local[1] / depth, depth


def patch(img: np.ndarray, col: float, row: float) -> list[float]:
    """Mean colour of the 3 x 3 pixels around (col, row)."""
    r, c = int(row), int(col)
    return img[r - 1:r + 2, c - 1:c + 2].reshape(-1, 3).mean(0).tolist()


def changed(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Where two renders differ (by more than 30 of 255 in a channel)."""
    return np.abs(a.astype(int) - b.astype(int)).max(-1) > 30


def nonblack(img: np.ndarray) -> float:
    return float((img.max(-1) > 10).mean())


def render_worker(out: str) -> None:
    """Runs in the child (MUJOCO_GL set): renders, measures and writes the numbers as JSON."""
    from dm_control.mujoco.wrapper import MjvOption

    results = {}
    for task in TASKS:
        env = suite.load("quadcopter", task, task_kwargs={"random": SEEDS[task]})
        env.reset()
        physics = env.physics
        goal = env.task.goal.copy()
        res = {"goal": goal.tolist(), "position": physics.position().tolist()}
        res["nonblack_default"] = nonblack(physics.render(HEIGHT, WIDTH))   # the call
        for camera in ("chase", "overview"):
            res[f"nonblack_{camera}"] = nonblack(physics.render(HEIGHT, WIDTH, camera_id=camera))
        # the goal marker where the goal projects into the overview camera; then moved away
        col, row, depth = project(physics, qm.OVERVIEW_CAMERA, goal)
        radius_px = focal(physics, qm.OVERVIEW_CAMERA) * env.task.task.goal_radius / depth
        img = physics.render(HEIGHT, WIDTH, camera_id=qm.OVERVIEW_CAMERA)
        beside = col + 3 * radius_px + 3
        res["overview"] = {"col": col, "row": row, "radius_px": radius_px, "at_goal": patch(img, col, row),
                           "beside_goal": patch(img, beside, row)}
        physics.data.mocap_pos[0] = goal + [0.0, 0.0, 50.0]               # out of the picture
        physics.forward()
        res["overview"]["moved_away"] = patch(physics.render(HEIGHT, WIDTH, camera_id=qm.OVERVIEW_CAMERA),
                                              col, row)
        physics.data.mocap_pos[0] = goal
        physics.forward()
        # the chase camera: the drone, the floor and (where in view, clear of the drone) the goal
        chase = physics.render(HEIGHT, WIDTH, camera_id="chase")
        no_drone = MjvOption()
        no_drone.geomgroup[2] = 0                                           # the airframe's geoms
        no_scene = MjvOption()
        no_scene.geomgroup[0] = 0                                           # floor and goal marker
        hidden_drone = physics.render(HEIGHT, WIDTH, camera_id="chase", scene_option=no_drone)
        hidden_floor = physics.render(HEIGHT, WIDTH, camera_id="chase", scene_option=no_scene)
        dcol, drow, _ = project(physics, "chase", physics.position())
        drone = changed(chase, hidden_drone)
        rows, cols = np.nonzero(drone)
        res["chase"] = {"drone_px": [dcol, drow], "drone_changed": float(drone.mean()),
                        "drone_centroid": [float(cols.mean()), float(rows.mean())] if rows.size else None,
                        "floor_changed": float(changed(chase, hidden_floor).mean()),
                        "bottom_std": float(chase[-120:].astype(float).std())}
        gcol, grow, gdepth = project(physics, "chase", goal)
        gradius = focal(physics, "chase") * env.task.task.goal_radius / gdepth if gdepth > 0 else 0.0
        clear = gdepth > 0 and 2 <= gcol < WIDTH - 2 and 2 <= grow < HEIGHT - 2 \
            and math.hypot(gcol - dcol, grow - drow) > gradius + 60           # not behind the drone
        res["chase"]["goal"] = patch(chase, gcol, grow) if clear else None
        # the gymnasium env renders the same scene, with its drone's state and goal
        genv = QuadEnv(task, render_mode="rgb_array")
        genv.reset(seed=0)
        genv.core.goal[0] = genv.core.sim.qpos[0, 0:3] + [1.0, 0.0, 0.0]    # ahead of the chase camera
        frame = genv.render()
        genv.core.goal[0] += 50.0
        res["gym"] = {"nonblack": nonblack(frame), "shape": list(frame.shape),
                      "goal_moved_changes": float(changed(frame, genv.render()).mean())}
        results[task] = res
    Path(out).write_text(json.dumps(results))


@pytest.fixture(scope="module")
def gl_backend() -> str:
    notes = []
    for backend in BACKENDS:
        ok, why = video._probe(backend)  # a child process with MUJOCO_GL=backend renders a frame
        if ok:
            return backend
        notes.append(f"MUJOCO_GL={backend}: {why}")
    pytest.skip("no software OpenGL loads here (" + "; ".join(notes) + "); install EGL "
                "(apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0) or OSMesa "
                "(libosmesa6)")


@pytest.fixture(scope="module")
def renders(gl_backend, tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("scene") / "renders.json"
    code = (f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); "
            "import test_scene; test_scene.render_worker(sys.argv[1])")
    res = subprocess.run([sys.executable, "-c", code, str(out)], env=video._env_for(gl_backend),
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, f"render worker failed (MUJOCO_GL={gl_backend}):\n{res.stderr[-3000:]}"
    return json.loads(out.read_text())


def greener(rgb, margin=GREEN_MARGIN) -> bool:
    r, g, b = rgb
    return g > r + margin and g > b + margin


@pytest.mark.parametrize("task", TASKS)
def test_render_is_not_a_black_void(renders, task):
    res = renders[task]
    for view in ("default", "chase", "overview"):
        assert res[f"nonblack_{view}"] > 0.30, (view, res[f"nonblack_{view}"])


@pytest.mark.parametrize("task", TASKS)
def test_goal_marker_appears_where_the_goal_projects(renders, task):
    res = renders[task]["overview"]
    assert 0 < res["col"] < WIDTH and 0 < res["row"] < HEIGHT and res["radius_px"] > 3
    assert greener(res["at_goal"]), res
    assert not greener(res["beside_goal"], 0), res        # only there: not beside the ball
    assert not greener(res["moved_away"], 0), res         # the marker made that pixel green
    assert np.abs(np.subtract(res["at_goal"], res["moved_away"])).max() > GREEN_MARGIN


@pytest.mark.parametrize("task", TASKS)
def test_chase_camera_shows_the_drone_and_the_floor(renders, task):
    res = renders[task]["chase"]
    assert res["drone_changed"] > 0.01, res                          # hiding the drone changes >1 %
    assert np.hypot(*np.subtract(res["drone_centroid"], res["drone_px"])) < 40, res   # ... around it
    assert res["floor_changed"] > 0.30, res                          # the floor fills the lower view
    assert res["bottom_std"] > 5, res                                # chequered
    if res["goal"] is not None:
        assert greener(res["goal"]), res


@pytest.mark.parametrize("task", TASKS)
def test_gym_render_shows_the_scene_and_its_goal(renders, task):
    res = renders[task]["gym"]
    assert res["shape"] == [480, 640, 3] and res["nonblack"] > 0.30, res
    assert res["goal_moved_changes"] > 0.0005, res           # the goal marker is in the frame


def test_chase_camera_goal_check_ran(renders):
    assert any(renders[t]["chase"]["goal"] is not None for t in TASKS), \
        "no task had its goal in the chase view clear of the drone: pick other seeds"
