"""quad-mj export: the trained actor as ONNX (checked with onnxruntime) and as one C99 file
(compiled with cc), each within 1e-5 of the torch actor on 1000 observations."""

from __future__ import annotations

import ctypes
import shutil
import subprocess

import numpy as np
import pytest
import yaml

from quad_mj.deploy.export import export, exported_policy
from quad_mj.sim.mixer import Mixer
from quad_mj.rl.agents import numpy_policy
from quad_mj.rl.checkpoint import load_actor, run_task
from quad_mj.rl.config import load_config
from quad_mj.rl.train import train

TINY = ["env.num_envs=4", "env.horizon=0.25", "collector.frames_per_batch=64", "collector.init_random_frames=128",
        "optim.batch_size=32", "network.hidden_sizes=[24,16]", "replay.size=5000", "eval.every_episodes=8",
        "eval.rollouts=2", "eval.record=false", "logger.tensorboard=false", "train.progress=false",
        "train.max_minutes=null", "train.stop_on_success=false", "train.episodes=8", "train.quiet=true"]
RUNS = {"ppo": ["algo=ppo", "task=goal3d", "env.rotor_speed_observation=true", "network.action_limit=[1,0.2,0.2,0.2]",
                "algo.steps_per_env=16", "algo.epochs=1", "algo.minibatch_size=64"],
        "td3": ["algo=td3", "task=pitch", "env.error_integral=0.5", "env.action_history=2"],
        # the statistics are exported too; clip 2 so that the clamp is exercised
        "sac_norm": ["algo=sac", "task=goal3d", "network.observation_norm=true", "network.observation_norm_clip=2"]}


@pytest.fixture(scope="module", params=list(RUNS))
def run(request, tmp_path_factory):
    out = tmp_path_factory.mktemp(request.param) / "run"
    train(load_config(TINY + RUNS[request.param] + [f"out={out}"]))
    return out


def observations(run, n=1000):
    task = run_task(run)
    return np.random.default_rng(0).normal(0, 0.5, (n, task.observation_dim)).astype(np.float32), task


def test_onnx_export_matches_the_actor(run, tmp_path):
    ort = pytest.importorskip("onnxruntime")
    path = export(run, "onnx", tmp_path / "policy.onnx")
    obs, task = observations(run)
    session = ort.InferenceSession(str(path))
    got = session.run(["action"], {"observation": obs})[0]
    want = numpy_policy(load_actor(run)[0])(obs)
    assert got.shape == (1000, task.action_dim)
    np.testing.assert_allclose(got, want, atol=1e-5, rtol=0)
    assert np.abs(want).max() > 1e-3                       # the comparison is not of zeros
    import onnx
    assert "position_error" in onnx.load(str(path)).doc_string


@pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None, reason="no C compiler")
def test_c_export_compiles_and_matches_the_actor_and_the_mixer(run, tmp_path):
    path = export(run, "c", tmp_path / "policy.c")
    text = path.read_text()
    assert "#include <math.h>" in text and "quad_mj_policy" in text and "obs[0:3]  position_error" in text
    cc = shutil.which("cc") or shutil.which("gcc")
    lib = tmp_path / "policy.so"
    subprocess.run([cc, "-std=c99", "-O2", "-Wall", "-Werror", "-shared", "-fPIC", str(path), "-o", str(lib), "-lm"],
                   check=True, capture_output=True, text=True)
    so = ctypes.CDLL(str(lib))
    obs, task = observations(run)
    got = np.zeros((1000, task.action_dim), np.float32)
    for i in range(1000):
        so.quad_mj_policy(obs[i].ctypes.data_as(ctypes.c_void_p), got[i].ctypes.data_as(ctypes.c_void_p))
    want = numpy_policy(load_actor(run)[0])(obs)
    np.testing.assert_allclose(got, want, atol=1e-5, rtol=0)
    # the action-to-rpm path: the mixer of the run's task, in float32
    mixer = task.mixer()
    full = np.random.default_rng(1).uniform(-1.2, 1.2, (200, 4)).astype(np.float32)
    rpm = np.zeros((200, 4), np.float32)
    for i in range(200):
        so.quad_mj_action_to_rpm(full[i].ctypes.data_as(ctypes.c_void_p), rpm[i].ctypes.data_as(ctypes.c_void_p))
    np.testing.assert_allclose(rpm, Mixer(mixer.airframe, (0, 1, 2, 3), task.alpha_thrust, task.tau_scale)(full),
                               rtol=1e-5)


def test_export_refuses_a_checkpoint_whose_layout_does_not_match(run, tmp_path):
    broken = tmp_path / "run"
    shutil.copytree(run, broken)
    cfg = yaml.safe_load((broken / "config.yaml").read_text())
    cfg["env"]["rotor_speed_observation"] = not cfg["env"]["rotor_speed_observation"]
    (broken / "config.yaml").write_text(yaml.safe_dump(cfg))
    with pytest.raises(ValueError, match="holds an actor of observation size .* layout"):
        export(broken, "c", tmp_path / "x.c")
    with pytest.raises(ValueError, match="format must be one of onnx, c"):
        export(run, "tflite", tmp_path / "x")


def test_exported_module_is_the_deterministic_actor(run):
    actor, saved = load_actor(run)
    obs, task = observations(run, 64)
    import torch
    exported = exported_policy(actor, task.action_dim)
    got = exported(torch.as_tensor(obs)).detach().numpy()
    np.testing.assert_allclose(got, numpy_policy(actor)(obs), atol=1e-6)
    assert exported.normalizes == saved["config"]["network"]["observation_norm"]
    if exported.normalizes:                  # trained statistics, not the identity
        assert (exported.obs_scale - 1).abs().max() > 1e-3 and exported.obs_loc.abs().max() > 1e-3


def test_the_layout_tells_a_firmware_how_the_error_integral_grows():
    from quad_mj.deploy.export import layout_lines
    from quad_mj.tasks.task import get_task
    line = layout_lines(get_task("goal3d").with_options(error_integral=0.5, error_integral_radius=0.3))[-1]
    assert line.startswith("obs[16:19]  error_integral") and "+-0.5" in line and "<= 0.3 m" in line
    assert "norm" not in layout_lines(get_task("goal3d").with_options(error_integral=0.5))[-1]
