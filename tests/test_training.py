"""Training with TorchRL: every algorithm end to end, checkpoints, resume, SIGKILL, warm start."""

import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from quad_mj.rl import checkpoint as ckpt
from quad_mj.rl.agents import make_agent, numpy_policy
from quad_mj.rl.checkpoint import BEST_POLICY, channel_command_scale, restore, save_checkpoint, warm_start
from quad_mj.rl.config import load_config, train_task
from quad_mj.envs.core import GoalCurriculum, QuadTaskCore
from quad_mj.rl.train import set_threads, train
from quad_mj.rl.updates import OffPolicyLearner
from quad_mj.rl.train_env import make_train_env
from quad_mj.tasks.task import get_task

TINY = ["env.num_envs=4", "env.horizon=0.25", "collector.frames_per_batch=64",
        "collector.init_random_frames=128", "optim.batch_size=32", "optim.utd_ratio=0.25",
        "network.hidden_sizes=[16,16]", "replay.size=5000", "eval.every_episodes=8", "eval.rollouts=2",
        "eval.record=false", "logger.tensorboard=false", "train.progress=false", "train.max_minutes=null",
        "train.stop_on_success=false"]


def tiny(tmp_path, *extra):
    return load_config(TINY + [f"out={tmp_path}", *extra])


@pytest.mark.parametrize("algo", ["ddpg", "td3", "sac", "ppo"])
def test_each_algorithm_trains_end_to_end(tmp_path, algo):
    extra = ["algo.steps_per_env=50", "algo.epochs=2", "algo.minibatch_size=64"] if algo == "ppo" else []
    cfg = tiny(tmp_path / algo, f"algo={algo}", "task=pitch", "train.episodes=24", *extra)
    summary = train(cfg)
    assert summary["episodes"] >= 24 and summary["updates"] > 0
    assert 0 < summary["eval_wall_time"] < summary["wall_time"]     # evaluations timed apart from learning
    assert summary["last_losses"] and all(math.isfinite(v) for v in summary["last_losses"].values())
    run = Path(summary["run_dir"])
    for name in ("config.yaml", "checkpoint.pt", "best_policy.pt", "train.csv", "eval.csv", "summary.json"):
        assert (run / name).is_file(), name
    evals = (run / "eval.csv").read_text().strip().splitlines()
    assert len(evals) >= 1 + 3  # header + an evaluation every 8 episodes
    policy = ckpt.load_policy(run, get_task("pitch"))
    action = policy(np.zeros((3, 16), dtype=np.float32))
    assert action.shape == (3, 2) and np.all(np.abs(action) <= 1)


def test_checkpoint_round_trip_is_exact(tmp_path):
    from torchrl.data import LazyTensorStorage, ReplayBuffer

    cfg = tiny(tmp_path, "algo=sac", "task=hover")
    task = get_task("hover")
    agent = make_agent("sac", 16, 1, cfg)
    env = make_train_env(cfg, task)
    buffer = ReplayBuffer(storage=LazyTensorStorage(5000), batch_size=32)
    buffer.extend(env.rollout(40, break_when_any_done=False).reshape(-1))
    OffPolicyLearner(agent, cfg).sample_and_update(buffer, 5)
    counters = {"env_steps": 160, "episodes": 3, "updates": 5, "wall_time": 1.0, "next_eval": 8,
                "best_eval": -1.0, "solved_at": None}
    save_checkpoint(tmp_path, agent, buffer, counters, cfg, task)
    expected_draw = torch.rand(3)                       # the RNG stream right after the save

    other = make_agent("sac", 16, 1, cfg)
    buffer2 = ReplayBuffer(storage=LazyTensorStorage(5000), batch_size=32)
    restored = restore(tmp_path, other, buffer2, cfg)
    assert restored == counters
    torch.testing.assert_close(torch.rand(3), expected_draw, rtol=0, atol=0)
    for (k, a), (_, b) in zip(agent.loss.state_dict().items(), other.loss.state_dict().items()):
        torch.testing.assert_close(a, b, rtol=0, atol=0, msg=k)
    for name, opt in agent.optimizers.items():
        sa, sb = opt.state_dict()["state"], other.optimizers[name].state_dict()["state"]
        assert sa.keys() == sb.keys()
        for k in sa:
            torch.testing.assert_close(sa[k]["exp_avg"], sb[k]["exp_avg"], rtol=0, atol=0)
    assert len(buffer2) == len(buffer) == 160
    torch.testing.assert_close(buffer2.storage[:160]["observation"], buffer.storage[:160]["observation"])


def test_a_checkpoint_holds_the_transitions_in_the_buffer_not_its_capacity(tmp_path):
    from torchrl.data import LazyTensorStorage, ReplayBuffer

    cfg = tiny(tmp_path, "algo=td3", "task=hover")
    task = get_task("hover")
    agent = make_agent("td3", 16, 1, cfg)
    env = make_train_env(cfg, task)
    data = env.rollout(50, break_when_any_done=False).reshape(-1)       # 200 transitions
    row_bytes = sum(t[0].numel() * t.element_size() for t in data.values(True, True))
    sizes = {}
    for capacity in (1_000, 200_000):
        buffer = ReplayBuffer(storage=LazyTensorStorage(capacity), batch_size=32)
        buffer.extend(data)
        counters = {"env_steps": 200, "episodes": 0, "updates": 0, "wall_time": 1.0, "next_eval": 8,
                    "best_eval": -1.0, "solved_at": None}
        save_checkpoint(tmp_path / str(capacity), agent, buffer, counters, cfg, task)
        sizes[capacity] = (tmp_path / str(capacity) / ckpt.CHECKPOINT).stat().st_size
    # the 200 rows (and the networks) whatever the capacity: 200k rows would be > 200k x row_bytes
    assert abs(sizes[200_000] - sizes[1_000]) < 1_000
    assert sizes[200_000] < 200 * row_bytes + 1_000_000
    restored = ReplayBuffer(storage=LazyTensorStorage(200_000), batch_size=32)
    restore(tmp_path / "200000", make_agent("td3", 16, 1, cfg), restored, cfg)
    assert len(restored) == 200
    torch.testing.assert_close(restored.storage[:200]["observation"], data["observation"], rtol=0, atol=0)


def test_corrupt_and_mismatched_checkpoints_give_clear_errors(tmp_path):
    cfg = tiny(tmp_path, "algo=td3", "task=hover", "train.episodes=8")
    train(cfg)
    good = (tmp_path / "checkpoint.pt").read_bytes()
    mismatched = tiny(tmp_path, "algo=td3", "task=pitch", "resume=true")
    with pytest.raises(ValueError, match="task: checkpoint has 'hover'"):
        train(mismatched)
    (tmp_path / "checkpoint.pt").write_bytes(good[: len(good) // 2])
    with pytest.raises(ValueError, match="corrupt or truncated"):
        train(tiny(tmp_path, "algo=td3", "task=hover", "resume=true"))
    with pytest.raises(ValueError, match="already holds a run"):
        train(tiny(tmp_path, "algo=td3", "task=hover"))


def test_sigkilled_run_resumes(tmp_path):
    run = tmp_path / "run"
    args = [sys.executable, "-m", "quad_mj.cli", "train", "algo=td3", "task=hover", "train.episodes=400",
            f"out={run}", *TINY]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while not (run / "checkpoint.pt").exists() and time.time() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)  # let it get past its first checkpoint, then kill it mid-flight
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    saved = ckpt.safe_torch_load(run / "checkpoint.pt")
    assert saved["counters"]["episodes"] < 400
    out = subprocess.run([*args, "resume=true"], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "resumed" in out.stdout
    final = ckpt.safe_torch_load(run / "checkpoint.pt")["counters"]
    assert final["episodes"] >= 400 and final["env_steps"] > saved["counters"]["env_steps"]
    lines = (run / "train.csv").read_text().strip().splitlines()[1:]
    steps = [int(float(line.split(",")[1])) for line in lines]
    assert steps == sorted(steps) and len(set(steps)) == len(steps)  # no duplicated or cut rows


def test_warm_start_maps_action_channels(tmp_path):
    hover = tiny(tmp_path / "hover", "algo=td3", "task=hover", "train.episodes=8")
    train(hover)
    pitch = tiny(tmp_path / "pitch", "algo=td3", "task=pitch", "train.episodes=8",
                 f"init_from={tmp_path / 'hover'}")
    task = get_task("pitch")
    agent = make_agent("td3", 16, 2, pitch)
    warm_start(agent, tmp_path / "hover", task, pitch)
    src = ckpt.safe_torch_load(tmp_path / "hover" / "checkpoint.pt")["loss"]
    dst = agent.loss.state_dict()
    out_w = [k for k in dst if k.startswith("actor_network_params") and k.endswith("weight")][-1]
    torch.testing.assert_close(dst[out_w][0], src[out_w][0])     # thrust row copied
    assert torch.all(dst[out_w][1] == 0)                          # new tau_y row starts at zero
    q_in = [k for k in dst if k.startswith("qvalue_network_params") and k.endswith("weight")][0]
    torch.testing.assert_close(dst[q_in][..., :17], src[q_in][..., :17])  # obs + thrust columns
    assert torch.all(dst[q_in][..., 17] == 0)
    summary = train(pitch)
    assert summary["episodes"] >= 8


@pytest.mark.parametrize("algo", ["ppo", "td3"])
def test_warm_start_into_a_run_that_observes_more_acts_as_the_source(tmp_path, algo):
    """init_from a run without the error integral: the new entries' input weights start at zero,
    so the warm-started actor (and critic) give the source's outputs on any observation."""
    from quad_mj.rl.checkpoint import load_actor, observation_columns
    extra = ["algo.steps_per_env=50", "algo.epochs=2", "algo.minibatch_size=64"] if algo == "ppo" else []
    train(tiny(tmp_path / "src", f"algo={algo}", "task=goal3d", "train.episodes=8", *extra))
    cfg = tiny(tmp_path / "dst", f"algo={algo}", "task=goal3d", "train.episodes=8", "env.error_integral=0.5",
               f"init_from={tmp_path / 'src'}", *extra)
    src_task, dst_task = ckpt.run_task(tmp_path / "src"), train_task(cfg)
    assert dst_task.observation_dim == src_task.observation_dim + 3
    agent = make_agent(algo, dst_task.observation_dim, dst_task.action_dim, cfg)
    warm_start(agent, tmp_path / "src", dst_task, cfg)
    src_actor, _ = load_actor(tmp_path / "src")
    obs = torch.randn(64, src_task.observation_dim)
    with_integral = torch.cat([obs, torch.randn(64, 3)], dim=1)      # any integral: no effect yet
    src_cols, dst_cols = observation_columns(src_task, dst_task)
    assert src_cols == dst_cols == list(range(src_task.observation_dim))   # the integral comes last
    np.testing.assert_allclose(numpy_policy(agent.actor)(with_integral.numpy()),
                               numpy_policy(src_actor)(obs.numpy()), atol=1e-6)
    with pytest.raises(ValueError, match="does not observe \\['error_integral'\\]"):
        observation_columns(dst_task, src_task)
    assert train(cfg)["episodes"] >= 8


def critic_values(agent, state: torch.Tensor) -> np.ndarray:
    from tensordict import TensorDict
    loss = agent.loss
    with loss.critic_network_params.to_module(loss.critic_network), torch.no_grad():
        return loss.critic_network(TensorDict({"state": state}, [len(state)]))["state_value"].numpy()


def test_critic_memory_shows_the_critic_the_actors_integral_and_warm_starts_as_its_source(tmp_path):
    """network.critic_memory: the privileged state gains the actor's error integral (and action
    history), as the env keeps them; a warm start from a run whose critic did not see them starts
    with zero weights there, so the critic values any state as the source's did."""
    from quad_mj.envs.core import PRIVILEGED_DIM, privileged_dim
    from quad_mj.envs.torchrl_env import QuadTorchEnv
    task = get_task("goal3d").with_options(error_integral=0.5, action_history=2)
    env = QuadTorchEnv(task, 3, seed=4, privileged_state=True, privileged_memory=True)
    td = env.reset()
    for _ in range(5):
        td = env.step(td.set("action", 0.3 * torch.rand(3, 4) - 0.15))["next"]
    state = td["state"].numpy()
    assert state.shape == (3, privileged_dim(task, True)) == (3, PRIVILEGED_DIM + 8 + 3)
    np.testing.assert_allclose(state[:, :PRIVILEGED_DIM], env.core.privileged_state()[:, :PRIVILEGED_DIM])
    np.testing.assert_allclose(state[:, PRIVILEGED_DIM:PRIVILEGED_DIM + 8], env.core.action_history.reshape(3, 8),
                               atol=1e-7)
    np.testing.assert_allclose(state[:, -3:], env.core.error_integral, atol=1e-7)
    assert np.abs(state[:, -3:]).max() > 0                       # the integral has moved
    with pytest.raises(ValueError, match="needs privileged_state=True"):
        QuadTorchEnv(task, 1, privileged_memory=True)

    extra = ["algo.steps_per_env=50", "algo.epochs=2", "algo.minibatch_size=64", "network.asymmetric_critic=true"]
    train(tiny(tmp_path / "src", "algo=ppo", "task=goal3d", "train.episodes=8", *extra))
    cfg = tiny(tmp_path / "dst", "algo=ppo", "task=goal3d", "train.episodes=8", "env.error_integral=0.5",
               "network.critic_memory=true", f"init_from={tmp_path / 'src'}", *extra)
    dst_task = train_task(cfg)
    agent = make_agent("ppo", dst_task.observation_dim, 4, cfg, state_dim=privileged_dim(dst_task, True))
    warm_start(agent, tmp_path / "src", dst_task, cfg)
    source = make_agent("ppo", dst_task.observation_dim - 3, 4, tiny(tmp_path / "x", "algo=ppo", "task=goal3d", *extra))
    source.loss.load_state_dict(ckpt.safe_torch_load(tmp_path / "src" / ckpt.CHECKPOINT)["loss"])
    plain = torch.randn(64, PRIVILEGED_DIM)
    values = critic_values(agent, torch.cat([plain, torch.randn(64, 3)], dim=1))
    np.testing.assert_allclose(values, critic_values(source, plain), rtol=1e-5, atol=1e-5)
    assert np.abs(values).max() > 0
    summary = train(cfg)                                         # and it trains on from there
    assert summary["episodes"] >= 8 and all(np.isfinite(v) for v in summary["last_losses"].values())
    for bad, match in ((["network.critic_memory=true", "env.error_integral=0.5"], "needs network.asymmetric_critic"),
                       (["network.critic_memory=true", "network.asymmetric_critic=true"], "this actor has none")):
        with pytest.raises(ValueError, match=match):
            load_config(["algo=ppo", "task=goal3d", *bad])
    wrong = tiny(tmp_path / "wrong", "algo=ppo", "task=goal3d", "train.episodes=8", "env.error_integral=0.5",
                 f"init_from={tmp_path / 'src'}", *extra[:3])
    with pytest.raises(ValueError, match="network.asymmetric_critic=true, this run with false"):
        warm_start(make_agent("ppo", dst_task.observation_dim, 4, wrong), tmp_path / "src", train_task(wrong), wrong)


def test_init_integral_gain_starts_the_actor_as_a_pi_form_of_its_source(tmp_path):
    """train.init_integral_gain=k: the warm-started actor answers (e, I) as its source answers a
    position error of e + k I (the first layer sees the PI form), on random observations; it is
    refused where no error integral is added."""
    from quad_mj.rl.checkpoint import load_actor
    extra = ["algo.steps_per_env=50", "algo.epochs=2", "algo.minibatch_size=64"]
    train(tiny(tmp_path / "src", "algo=ppo", "task=goal3d", "train.episodes=8", *extra))
    cfg = tiny(tmp_path / "dst", "algo=ppo", "task=goal3d", "train.episodes=8", "env.error_integral=0.5",
               "train.init_integral_gain=0.4", f"init_from={tmp_path / 'src'}", *extra)
    src_task, dst_task = ckpt.run_task(tmp_path / "src"), train_task(cfg)
    agent = make_agent("ppo", dst_task.observation_dim, dst_task.action_dim, cfg)
    warm_start(agent, tmp_path / "src", dst_task, cfg)
    src_actor, _ = load_actor(tmp_path / "src")
    obs, integral = torch.randn(64, src_task.observation_dim), torch.randn(64, 3)
    as_pi = obs.clone()
    as_pi[:, 0:3] += 0.4 * integral
    np.testing.assert_allclose(numpy_policy(agent.actor)(torch.cat([obs, integral], dim=1).numpy()),
                               numpy_policy(src_actor)(as_pi.numpy()), atol=1e-5)
    same = tiny(tmp_path / "same", "algo=ppo", "task=goal3d", "train.episodes=8", "train.init_integral_gain=0.4",
                f"init_from={tmp_path / 'src'}", *extra)
    with pytest.raises(ValueError, match="init_integral_gain applies to a warm start"):
        warm_start(make_agent("ppo", src_task.observation_dim, 4, same), tmp_path / "src", train_task(same), same)


def test_warm_start_with_init_rescale_commands_what_the_source_commanded(tmp_path):
    """init_from into a wider thrust channel, torque limit and torque scale: without init_rescale the actor's
    outputs are the source's, so its commands grow with the scale; with it the mean rows are
    scaled down and, where the tanh is linear, it commands the source's thrust and torques."""
    extra = ["algo.steps_per_env=50", "algo.epochs=2", "algo.minibatch_size=64"]
    train(tiny(tmp_path / "src", "algo=ppo", "task=goal3d", "train.episodes=8", *extra,
               "network.action_limit=[1.0,0.2,0.2,0.2]"))
    wider = ["env.alpha_thrust=0.4", "network.action_limit=[1.0,0.5,0.5,0.5]", "env.torque_scale=[2,2,1]"]
    src_task = ckpt.run_task(tmp_path / "src")
    src_actor, _ = ckpt.load_actor(tmp_path / "src")
    obs = 0.01 * torch.randn(256, src_task.observation_dim)        # near hover: small outputs
    src_cmd = numpy_policy(src_actor)(obs.numpy()) * channel_command_scale(src_task, torch.ones(4))
    for rescale in (False, True):
        cfg = tiny(tmp_path / f"dst{rescale}", "algo=ppo", "task=goal3d", "train.episodes=8", *extra, *wider,
                   f"init_from={tmp_path / 'src'}", f"train.init_rescale={str(rescale).lower()}")
        dst_task = train_task(cfg)
        np.testing.assert_allclose(dst_task.tau_scale, np.array(src_task.tau_scale) * [2, 2, 1], rtol=1e-12)
        agent = make_agent("ppo", dst_task.observation_dim, dst_task.action_dim, cfg)
        warm_start(agent, tmp_path / "src", dst_task, cfg)
        cmd = numpy_policy(agent.actor)(obs.numpy()) * channel_command_scale(dst_task, torch.ones(4))
        gain = np.median(np.abs(cmd) / np.maximum(np.abs(src_cmd), 1e-9), axis=0)
        if rescale:
            np.testing.assert_allclose(gain, 1.0, rtol=0.05)
        else:
            np.testing.assert_allclose(gain, [2.0, 5.0, 5.0, 2.5], rtol=0.05)   # 0.4/0.2, 2 x 0.5/0.2, 0.5/0.2


def test_sigterm_stops_cleanly_with_a_final_checkpoint(tmp_path):
    import json

    run = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "quad_mj.cli", "train", "algo=sac", "task=hover",
                             "train.episodes=100000", f"out={run}", *TINY],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while not (run / "checkpoint.pt").exists() and time.time() < deadline:
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err[-2000:]
    summary = json.loads((run / "summary.json").read_text())
    assert summary["stop_reason"] == "terminated"
    assert ckpt.safe_torch_load(run / "checkpoint.pt")["counters"]["episodes"] == summary["episodes"]


def test_a_run_killed_between_evaluations_resumes_from_the_clock_checkpoint(tmp_path):
    """SIGKILL (no chance to save) after several checkpoint cadences and no evaluation: the run
    resumes from its last clock checkpoint, having lost at most one cadence (plus the batch in
    flight) of progress."""
    run, cadence_s = tmp_path / "run", 1.5
    argv = [sys.executable, "-m", "quad_mj.cli", "train", "algo=td3", "task=hover", f"out={run}", *TINY,
            "train.episodes=1000000", "eval.every_episodes=1000000", f"train.checkpoint_minutes={cadence_s / 60}"]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if (run / "checkpoint.pt").exists() and (run / "train.csv").exists() \
                and len((run / "train.csv").read_text().splitlines()) > 40:
            break
        time.sleep(0.2)
    time.sleep(2.2 * cadence_s)
    proc.kill()
    proc.communicate(timeout=60)
    assert not (run / "eval.csv").read_text().strip().splitlines()[1:]      # no evaluation happened
    rows = (run / "train.csv").read_text().strip().splitlines()[1:]
    last_logged = float(rows[-1].split(",")[2])                              # wall_time of the last batch
    saved = ckpt.safe_torch_load(run / "checkpoint.pt")["counters"]
    assert saved["env_steps"] > 0
    assert saved["wall_time"] >= last_logged - cadence_s - 1.0, (saved["wall_time"], last_logged)
    resumed = train(load_config(TINY + [f"out={run}", "algo=td3", "task=hover", "resume=true",
                                        f"train.episodes={saved['episodes'] + 8}", "eval.every_episodes=1000000"]))
    assert resumed["env_steps"] > saved["env_steps"] and resumed["episodes"] >= saved["episodes"] + 8


def test_resume_without_a_checkpoint_says_so_and_starts_fresh(tmp_path, capsys):
    summary = train(tiny(tmp_path / "run", "algo=td3", "task=hover", "resume=true", "train.episodes=8"))
    assert "holds no checkpoint" in capsys.readouterr().out
    assert summary["episodes"] >= 8


def test_quiet_run_prints_the_summary_only(tmp_path, capfd):
    proc = subprocess.run([sys.executable, "-m", "quad_mj.cli", "train", "--quiet", "algo=ppo", "task=hover",
                           f"out={tmp_path / 'run'}", *[a for a in TINY if not a.startswith("train.progress")],
                           "train.progress=true", "train.episodes=16", "logger.tensorboard=true",
                           "algo.steps_per_env=50", "algo.epochs=1", "algo.minibatch_size=64"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = proc.stdout.strip().splitlines()
    assert len(out) == 1 and out[0].startswith("quad-mj train: reached its episode budget after"), proc.stdout
    assert "tensorboard" not in proc.stdout + proc.stderr and "it/s" not in proc.stderr and "ep/s" not in proc.stderr


def test_default_run_shows_progress_evaluations_and_summary_only(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "quad_mj.cli", "train", "algo=ppo", "task=hover",
                           f"out={tmp_path / 'run'}", *[a for a in TINY if not a.startswith("train.progress")],
                           "train.episodes=16", "logger.tensorboard=true",
                           "algo.steps_per_env=50", "algo.epochs=1", "algo.minibatch_size=64"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = [line for line in (proc.stdout + proc.stderr.replace("\r", "\n")).splitlines() if line.strip()]
    unexpected = [line for line in lines if not (line.startswith(("eval @", "quad-mj train: reached its episode budget", "ppo/hover")))]
    assert not unexpected, unexpected
    assert any(line.startswith("eval @") for line in lines) and any(line.startswith("ppo/hover") for line in lines)


def test_goal_curriculum_pulls_goals_towards_starts():
    full, near = QuadTaskCore("goal3d", 6, seed=4), QuadTaskCore("goal3d", 6, seed=4)
    near.goal_scale = 0.25
    full.reset(), near.reset()
    start = full.sim.qpos[:, 0:3]
    np.testing.assert_allclose(near.sim.qpos[:, 0:3], start)
    np.testing.assert_allclose(near.goal, start + 0.25 * (full.goal - start), atol=1e-12)


def test_goal_curriculum_ramps_with_episodes_and_evaluates_on_the_task(tmp_path):
    cfg = tiny(tmp_path, "algo=ddpg", "task=goal3d", "train.episodes=16",
               "train.curriculum={goal_scale_from:0.2,episodes:40}")
    summary = train(cfg)
    assert summary["episodes"] >= 16
    curriculum = GoalCurriculum(0.2, 40, "episodes")
    assert curriculum.scale(0) == pytest.approx(0.2) and curriculum.scale(20) == pytest.approx(0.6)
    assert curriculum.scale(40) == 1.0 and curriculum.scale(400) == 1.0
    with pytest.raises(ValueError, match="goal_scale_from in"):
        train(tiny(tmp_path / "c", "algo=ddpg", "task=goal3d", "train.curriculum={goal_scale_from:2}"))
    with pytest.raises(ValueError, match="exactly one of episodes"):
        train(tiny(tmp_path / "d", "algo=ddpg", "task=goal3d",
                   "train.curriculum={goal_scale_from:0.2,episodes:40,env_steps:100}"))


def test_goal_curriculum_runs_in_the_env_on_its_own_clock():
    """The env ramps the goal scale from its own decision (or episode) count at each reset,
    times its share of a split batch, from a resumed run's offset: no trainer message needed."""
    core = QuadTaskCore("goal3d", 4, seed=0)
    core.curriculum = GoalCurriculum(0.1, 1000, "env_steps", share=2, offset=100)
    core.reset()
    assert core.goal_scale == pytest.approx(0.1 + 0.9 * 100 / 1000)
    for _ in range(50):                                  # 200 decisions of this env = 400 of the batch
        core.step(np.zeros((4, 4)))
    core.reset([0])
    assert core.goal_scale == pytest.approx(0.1 + 0.9 * 500 / 1000)
    assert core.episodes == 1
    by_episodes = QuadTaskCore("goal3d", 4, seed=0)
    by_episodes.curriculum = GoalCurriculum(0.2, 10, "episodes")
    by_episodes.reset()
    for _ in range(3):
        by_episodes.reset([0, 1])
    assert by_episodes.episodes == 6 and by_episodes.goal_scale == pytest.approx(0.2 + 0.8 * 6 / 10)
    with pytest.raises(ValueError, match="unit in"):
        GoalCurriculum(0.1, 1000, "seconds")


def test_goal_curriculum_trains_with_worker_processes(tmp_path):
    cfg = tiny(tmp_path, "algo=ddpg", "task=goal3d", "train.episodes=8", "collector.backend=multisync",
               "collector.workers=2", "train.curriculum={goal_scale_from:0.2,env_steps:100000}")
    summary = train(cfg)
    assert summary["episodes"] >= 8


def test_action_repeat_config_trains_and_evaluates_through_held_actions(tmp_path):
    cfg = tiny(tmp_path, "algo=td3", "task=pitch", "train.episodes=12", "env.action_repeat=5",
               "env.horizon=0.5")
    summary = train(cfg)
    saved = ckpt.safe_torch_load(Path(summary["run_dir"]) / ckpt.CHECKPOINT)
    assert saved["config"]["env"]["action_repeat"] == 5
    # 0.5 s episodes at 5 periods per decision: 20 decisions each
    assert summary["env_steps"] <= 20 * summary["episodes"] + cfg.collector.frames_per_batch
    with pytest.raises(ValueError, match="env.action_repeat: checkpoint has 5, this run has 1"):
        train(tiny(tmp_path, "algo=td3", "task=pitch", "train.episodes=24", "resume=true"))


def test_resume_with_a_new_learning_rate_uses_it(tmp_path, capsys):
    train(tiny(tmp_path, "algo=sac", "task=pitch", "train.episodes=8"))
    cfg = tiny(tmp_path, "algo=sac", "task=pitch", "train.episodes=16", "resume=true", "optim.lr=1e-5")
    from torchrl.data import LazyTensorStorage, ReplayBuffer
    task = get_task("pitch")
    agent = make_agent("sac", task.observation_dim, task.action_dim, cfg)
    restore(tmp_path, agent, ReplayBuffer(storage=LazyTensorStorage(5000)), cfg)
    assert all(g["lr"] == 1e-5 for o in agent.optimizers.values() for g in o.param_groups)
    assert "learning rate 0.001 -> 1e-05" in capsys.readouterr().out
    assert "optim.lr 0.001 -> 1e-05" in (tmp_path / "resumes.txt").read_text()


@pytest.mark.parametrize("algo", ["td3", "sac"])
def test_action_limit_bounds_the_actor_its_exploration_and_the_loaded_policy(tmp_path, algo):
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type
    limit = [1.0, 0.2, 0.2, 0.1]
    cfg = tiny(tmp_path, f"algo={algo}", "task=goal3d", "train.episodes=8", f"network.action_limit={limit}")
    agent = make_agent(algo, 16, 4, cfg)
    obs = TensorDict({"observation": 100.0 * torch.randn(2000, 16)}, [2000])  # drives the tanh to its ends
    with set_exploration_type(ExplorationType.RANDOM):
        explored = agent.collector_policy(obs.clone())["action"].detach()
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        mean = agent.actor(obs.clone())["action"].detach()
    for actions in (explored, mean):
        peak = actions.abs().amax(0)
        assert torch.all(peak <= torch.tensor(limit) + 1e-6)
        assert torch.all(peak >= 0.95 * torch.tensor(limit))  # the bound is reached, not just respected
    summary = train(cfg)
    policy = ckpt.load_policy(Path(summary["run_dir"]), get_task("goal3d"))
    out = policy(100.0 * np.random.default_rng(0).standard_normal((500, 16)).astype(np.float32))
    assert np.all(np.abs(out) <= np.array(limit) + 1e-6)
    with pytest.raises(ValueError, match="network.action_limit"):  # a resume may not change it
        train(tiny(tmp_path, f"algo={algo}", "task=goal3d", "train.episodes=16", "resume=true"))
    with pytest.raises(ValueError, match=r"network.action_limit must be null, one number or 4 numbers"):
        make_agent(algo, 16, 4, tiny(tmp_path, "network.action_limit=[1,0.2]"))
    with pytest.raises(ValueError, match=r"in \(0, 1\]"):
        make_agent(algo, 16, 4, tiny(tmp_path, "network.action_limit=0"))


def test_profile_per_algo_blocks_and_command_line_precedence(tmp_path):
    """A profile holds one recipe per stage and each algorithm's own settings keyed by algorithm
    (``per_algo.<algo>``); the command line still has the last word."""
    import shutil
    exp = tmp_path / "experiments"
    shutil.copytree(Path(__file__).resolve().parents[1] / "experiments", exp)
    profile = exp / "profile" / "fast.yaml"
    profile.write_text(profile.read_text().split("per_algo:")[0]
                       + "per_algo:\n  ppo:\n    algo: {epochs: 3}\n    optim: {lr: 5.0e-4}\n")
    ppo = load_config(["algo=ppo", "profile=fast"], exp)
    assert ppo.algo.epochs == 3 and ppo.optim.lr == 5.0e-4 and "per_algo" not in ppo
    mine = load_config(["algo=ppo", "profile=fast", "algo.epochs=7", "optim.lr=1e-3"], exp)
    assert mine.algo.epochs == 7 and mine.optim.lr == 1e-3
    assert load_config(["algo=td3", "profile=fast"], exp).optim.lr != 5.0e-4     # other algorithms: untouched
    profile.write_text(profile.read_text() + "  a2c:\n    optim: {lr: 1.0}\n")
    with pytest.raises(ValueError, match="per_algo has blocks for unknown algorithms"):
        load_config(["algo=ppo", "profile=fast"], exp)


@pytest.mark.parametrize("algo", ["ddpg", "td3", "sac", "ppo"])
def test_shipped_stage_profiles_hold_each_stages_criterion_for_every_algorithm(algo):
    """One command line per matrix cell: profile fast/fast_pitch/fast3d carry the stage's
    criterion and stop at it; an algorithm's own settings resolve from the profile's blocks."""
    from quad_mj.rl.config import criterion_of
    hover = load_config([f"algo={algo}", "task=hover", "profile=fast"])
    pitch = load_config([f"algo={algo}", "task=pitch", "profile=fast_pitch"])
    goal3d = load_config([f"algo={algo}", "task=goal3d", "profile=fast3d"])
    assert [criterion_of(c) for c in (hover, pitch, goal3d)] == ["final_error", "table2", "held_goals"]
    assert all(c.train.stop_on_success for c in (hover, pitch, goal3d))
    assert goal3d.train.success_rate == 0.9 and goal3d.eval.rollouts == 100
    assert {c.env.action_repeat for c in (hover, pitch, goal3d)} == {10}
    if algo == "ppo":
        assert goal3d.collector.backend == "async" and hover.algo.steps_per_env == 64
    else:
        assert goal3d.env.num_envs == 32 and goal3d.network.asymmetric_critic and goal3d.optim.n_steps == 3


def test_stage_criterion_counts_final_errors_or_held_goals():
    from quad_mj.rl.evaluate import evaluation_score, stage_criterion
    stage1 = load_config(TINY)
    err, held, crash = np.array([0.01, 0.04]), np.array([True, True]), np.array([False, False])
    assert stage_criterion(stage1, err, held, crash)
    assert not stage_criterion(stage1, np.array([0.01, 0.06]), held, crash)
    assert not stage_criterion(stage1, err, held, np.array([False, True]))
    stage3 = load_config(TINY + ["train.success_rate=0.9"])
    many = np.ones(100, bool)
    many[:10] = False                                   # 90 of 100 held
    assert stage_criterion(stage3, np.ones(100), many, np.zeros(100, bool))
    many[10] = False
    assert not stage_criterion(stage3, np.zeros(100), many, np.zeros(100, bool))
    better = {"eval_success_rate": 0.95, "eval_crash_rate": 0.0, "eval_return_mean": -5.0, "eval_final_error_mean": 0.2}
    worse = {"eval_success_rate": 0.90, "eval_crash_rate": 0.0, "eval_return_mean": 9.0, "eval_final_error_mean": 0.1}
    assert evaluation_score(better, stage3) > evaluation_score(worse, stage3)
    assert evaluation_score(better, stage1) < evaluation_score(worse, stage1)
    closer = dict(better, eval_final_error_mean=0.006, eval_return_mean=-6.0)   # as many held, held closer
    assert evaluation_score(closer, stage3) > evaluation_score(better, stage3)


def test_a_crazyflie_run_trains_evaluates_and_exports_on_its_airframe(tmp_path):
    from quad_mj.rl.checkpoint import run_airframe
    summary = train(tiny(tmp_path / "cf", "algo=td3", "task=goal3d", "env.airframe=crazyflie", "train.episodes=8"))
    run = Path(summary["run_dir"])
    assert run_airframe(run).mass == pytest.approx(0.0306)
    task = ckpt.run_task(run)
    from quad_mj.sim.airframe import AIRFRAMES
    assert task.tau_scale[0] == pytest.approx(0.05 * AIRFRAMES["crazyflie"].max_body_torques()[0]
                                              / AIRFRAMES["table1"].max_body_torques()[0])
    with pytest.raises(ValueError, match="env.airframe: unknown airframe"):
        tiny(tmp_path / "x", "env.airframe=mavic")
    # Flown on another plant: the policy keeps its mixer (L2F's identification) on cf2x's rotors
    from quad_mj.cli import main as cli
    assert cli(["eval", f"checkpoint={run}", "airframe=crazyflie_foerster", "episodes=2", "record=false",
                f"out={tmp_path / 'cf2x'}"]) == 0
    assert (tmp_path / "cf2x" / "metrics.json").is_file()


def test_a_policy_on_another_airframe_keeps_its_mixer_and_flies_the_plants_rotors():
    from quad_mj.envs.core import QuadTaskCore
    from quad_mj.sim.airframe import AIRFRAMES
    l2f, cf2x = AIRFRAMES["crazyflie"], AIRFRAMES["crazyflie_foerster"]
    task = get_task("goal3d").for_airframe(l2f)
    core = QuadTaskCore(task, 2, airframe=cf2x, controller_airframe=l2f, seed=0)
    core.reset()
    core.step(np.zeros((2, 4)))
    # a zero action is hover thrust by the controller's model: sqrt(0.0306 g / (4 ct_l2f)) RPM on each rotor
    np.testing.assert_allclose(core.rpm_command, np.sqrt(0.0306 * 9.81 / (4 * l2f.ct)), rtol=1e-9)
    # ... turned into thrust by the plant's rotors (cf2x's ct in the model), which carry 27 g: it climbs
    np.testing.assert_allclose(core.sim.model.actuator_gainprm[:, 0], 3.16e-10)
    alone = QuadTaskCore(task, 2, airframe=l2f, seed=0)
    alone.reset()
    alone.step(np.zeros((2, 4)))
    np.testing.assert_allclose(alone.rpm_command, core.rpm_command)


def test_table2_criterion_flies_the_nominal_pitch_flight(tmp_path):
    from quad_mj.rl.config import criterion_of
    from quad_mj.rl.evaluate import stage_criterion
    cfg = tiny(tmp_path, "algo=td3", "task=pitch", "train.criterion=table2", "train.episodes=8")
    assert criterion_of(cfg) == "table2" and criterion_of(tiny(tmp_path)) == "final_error"
    good = {"final_error": 0.01, "t_reach_0_10": 5.0, "rmse_3d": 0.4, "crashed": False}
    slow = {**good, "t_reach_0_10": 14.0}
    none = np.zeros(2, bool)
    assert stage_criterion(cfg, np.zeros(2), none, none, good)
    assert not stage_criterion(cfg, np.zeros(2), none, none, slow)
    summary = train(cfg)
    rows = (Path(summary["run_dir"]) / "eval.csv").read_text().splitlines()
    assert "table2_rmse_3d" in rows[0] and rows[1].split(",")[-1] != ""     # the flight was flown and logged
    with pytest.raises(ValueError, match="train.criterion must be one of"):
        tiny(tmp_path, "train.criterion=fastest")


@pytest.mark.parametrize("algo,limit", [("ppo", "[1.0,0.2,0.2,0.2]"), ("sac", "null")])
def test_the_collectors_tanh_normal_sampler_draws_what_the_actor_draws(algo, limit):
    """The collector's fused sampler (agents.TanhNormalSampler) against TorchRL's
    ProbabilisticActor on the same random stream: loc, scale, action and log-probability equal
    bit for bit, at the actor's bounds and at full range; the deterministic numpy policy equals
    the actor under ExplorationType.DETERMINISTIC; the sampler shares the actor's parameters."""
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type
    from quad_mj.rl.agents import TanhNormalSampler

    cfg = load_config([f"algo={algo}", "task=goal3d", f"network.action_limit={limit}"])
    agent = make_agent(algo, 12, 4, cfg)
    assert isinstance(agent.collector_policy.module, TanhNormalSampler)
    with torch.no_grad():                 # a wide spread of actions, saturated tanh included
        for p in agent.actor.parameters():
            p.mul_(3.0)
    obs = torch.randn(500, 12) * 4
    torch.manual_seed(7)
    want = agent.actor(TensorDict(observation=obs, batch_size=[500]))
    torch.manual_seed(7)
    got = agent.collector_policy(TensorDict(observation=obs, batch_size=[500]))
    for key in ("loc", "scale", "action", "action_log_prob"):
        assert torch.equal(got[key], want[key]), key
    assert want["action"].abs().max() > 0.99 * float(agent.actor.spec["action"].space.high.max())
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        mean_action = agent.actor(TensorDict(observation=obs, batch_size=[500]))["action"].numpy()
    np.testing.assert_array_equal(numpy_policy(agent.actor)(obs.numpy()), mean_action.astype(np.float64))
    with torch.no_grad():                 # an optimizer step on the actor moves the sampler too
        next(agent.actor.parameters()).add_(1.0)
    torch.manual_seed(7)
    moved = agent.collector_policy(TensorDict(observation=obs, batch_size=[500]))
    torch.manual_seed(7)
    assert torch.equal(moved["action"], agent.actor(TensorDict(observation=obs, batch_size=[500]))["action"])
    assert not torch.equal(moved["action"], got["action"])


@pytest.mark.parametrize("algo,limit,norm", [("td3", "[1.0,0.2,0.2,0.5]", "false"), ("ddpg", "null", "true")])
def test_the_deterministic_numpy_policy_equals_the_actor(algo, limit, norm):
    """numpy_policy of a DDPG/TD3 actor (agents.tanh_head: no TensorDict per call) against the
    actor itself on the same observations: equal bit for bit, saturated tanh included, at the
    actor's bounds and at full range, with an observation norm in front; it follows the actor's
    parameters as they move (an optimizer step, a checkpoint loaded in place)."""
    from tensordict import TensorDict
    from quad_mj.rl.agents import tanh_head

    cfg = load_config([f"algo={algo}", "task=goal3d", f"network.action_limit={limit}",
                       f"network.observation_norm={norm}"])
    agent = make_agent(algo, 12, 4, cfg)
    assert tanh_head(agent.actor) is not None
    with torch.no_grad():
        for p in agent.actor.parameters():
            p.mul_(3.0)
    obs = torch.randn(500, 12) * 4

    def actor_action():
        with torch.no_grad():
            return agent.actor(TensorDict(observation=obs, batch_size=[500]))["action"].numpy().astype(np.float64)
    policy = numpy_policy(agent.actor)
    want = actor_action()
    np.testing.assert_array_equal(policy(obs.numpy()), want)
    assert np.abs(want).max() > 0.99 * float(agent.actor.module[1].action_high.max())
    with torch.no_grad():
        next(agent.actor.parameters()).add_(0.5)
    np.testing.assert_array_equal(policy(obs.numpy()), actor_action())
    assert not np.array_equal(policy(obs.numpy()), want)
    assert tanh_head(agent.loss) is None                  # anything else takes the TensorDict path


def test_a_narrowed_actor_narrows_td3s_target_smoothing_and_sacs_entropy_target():
    """With network.action_limit, TD3's smoothed target actions (6) are clamped to the actor's
    bounds, optionally with the noise in units of each entry's range; SAC's automatic entropy
    target moves by sum(log limit), so a narrowed channel is explored as widely, relative to
    its range, as a full one. Without a limit both are the papers' (-dim(A), the env's bounds)."""
    from quad_mj.rl.agents import sac_target_entropy

    limit = "network.action_limit=[1.0,0.2,0.2,0.5]"
    td3 = make_agent("td3", 12, 4, load_config(["algo=td3", "task=goal3d", limit]))
    assert torch.allclose(td3.loss.max_action, torch.tensor([1.0, 0.2, 0.2, 0.5]))
    assert torch.allclose(td3.loss.min_action, -torch.tensor([1.0, 0.2, 0.2, 0.5]))
    plain = make_agent("td3", 12, 4, load_config(["algo=td3", "task=goal3d"]))
    assert torch.equal(plain.loss.max_action, torch.ones(4))

    cfg = load_config(["algo=td3", "task=goal3d", limit, "algo.policy_noise_relative=true"])
    learner = OffPolicyLearner(make_agent("td3", 12, 4, cfg), cfg)
    assert torch.allclose(learner.noise_scale, torch.tensor([1.0, 0.2, 0.2, 0.5]))
    assert OffPolicyLearner(plain, load_config(["algo=td3", "task=goal3d"])).noise_scale == 1.0
    with pytest.raises(ValueError, match="policy_noise_relative=true needs the native learner"):
        OffPolicyLearner(make_agent("td3", 12, 4, cfg), cfg, learner="torchrl")

    sac_cfg = load_config(["algo=sac", "task=goal3d", limit])
    want = -4 + math.log(0.2) * 2 + math.log(0.5)
    assert sac_target_entropy(4, sac_cfg) == pytest.approx(want, abs=1e-6)
    assert float(make_agent("sac", 12, 4, sac_cfg).loss.target_entropy) == pytest.approx(want, abs=1e-6)
    assert sac_target_entropy(4, load_config(["algo=sac", "task=goal3d"])) == -4.0
    assert sac_target_entropy(4, load_config(["algo=sac", "task=goal3d", limit, "algo.target_entropy=-2"])) == -2.0


def test_torch_threads_from_the_config(monkeypatch):
    monkeypatch.delenv("QUAD_MJ_TORCH_THREADS", raising=False)
    monkeypatch.setattr("quad_mj.rl.train.usable_cores", lambda: 3)
    before = torch.get_num_threads()
    try:
        assert set_threads(load_config(["algo=td3", "train.threads=all"])) == 3 == torch.get_num_threads()
        assert set_threads(load_config(["algo=td3"])) == 1                       # in process: one
        assert set_threads(load_config(["algo=ppo", "collector.backend=async"])) == 2  # the worker has one
        assert set_threads(load_config(["algo=td3", "train.threads=2"])) == 2
        monkeypatch.setenv("QUAD_MJ_TORCH_THREADS", "1")
        assert set_threads(load_config(["algo=td3", "train.threads=all"])) == 1
        monkeypatch.delenv("QUAD_MJ_TORCH_THREADS")
        with pytest.raises(ValueError, match="train.threads must be a number, all or null"):
            set_threads(load_config(["algo=td3", "train.threads=most"]))
        with pytest.raises(ValueError, match="train.threads must be >= 1"):
            set_threads(load_config(["algo=td3", "train.threads=0"]))
    finally:
        torch.set_num_threads(before)


def test_progress_counts_toward_the_budget_that_ends_the_run_and_the_summary_is_a_sentence(tmp_path):
    from quad_mj.rl.train import budget_share, criterion_progress, summary_sentence

    counters = {"episodes": 100, "wall_time": 30.0, "env_steps": 589824,
                "solved_at": {"episodes": 90, "env_steps": 500000, "wall_time": 28.4}}
    assert budget_share(counters, 1_000_000, None) == pytest.approx(1e-4)     # episodes alone
    assert budget_share(counters, 1_000_000, 120.0) == pytest.approx(0.25)    # the clock ends it first
    assert budget_share(counters, 200, 120.0) == pytest.approx(0.5)
    cfg = load_config(["algo=ppo", "task=goal3d", "profile=fast3d"])
    result = {"eval_success_rate": 0.78, "eval_crash_rate": 0.02, "eval_final_error_mean": 0.031,
              "eval_final_error_max": 0.2}
    assert criterion_progress(cfg, result) == "criterion: 78% of goals held (needs 90%, no crash), 2% crashed"
    assert criterion_progress(cfg, None) == "criterion: no evaluation yet"
    assert "max final error 0.200 m (needs < 0.05 m)" in criterion_progress(load_config(["task=hover"]), result)
    best = {**result, "eval_success_rate": 1.0, "eval_crash_rate": 0.0}
    line = summary_sentence("solved", counters, best, tmp_path)
    assert line.startswith("quad-mj train: solved in 28 s (500,000 decisions, 90 episodes): best policy 100% "
                           "of the evaluation's goals held, 0% crashed, final error 3.1 cm mean (20.0 cm max)")
    assert "load_average" not in line and "{" not in line
    assert summary_sentence("max_minutes", {**counters, "solved_at": None}, None, tmp_path).startswith(
        "quad-mj train: reached train.max_minutes after 30 s (589,824 decisions, 100 episodes); run in")


def test_lr_end_anneals_every_optimizer_linearly_over_the_budget(tmp_path):
    """optim.lr_end: the rate of each optimizer follows lr -> lr_end with the share of the
    episode budget spent (read back from the checkpoint the run leaves)."""
    from quad_mj.rl.checkpoint import CHECKPOINT, safe_torch_load
    from quad_mj.rl.train import annealed_lr
    cfg = tiny(tmp_path, "algo=sac", "task=hover", "train.episodes=24", "optim.lr=1e-3", "optim.lr_end=1e-4")
    summary = train(cfg)
    saved = safe_torch_load(tmp_path / CHECKPOINT)
    rates = {k: [g["lr"] for g in o["param_groups"]] for k, o in saved["optimizers"].items()}
    assert set(rates) == {"actor", "critic", "alpha"}
    # set before the last update, from the counters after the last batch arrived (the final ones)
    want = 1e-3 + (1e-4 - 1e-3) * min(1.0, summary["episodes"] / 24)
    for name, groups in rates.items():
        assert groups and all(abs(r - want) < 1e-15 for r in groups), (name, groups, want)
    assert want < 1e-3
    assert annealed_lr(cfg, 0.0) == 1e-3 and annealed_lr(cfg, 1.0) == 1e-4 and annealed_lr(cfg, 2.0) == 1e-4
    assert abs(annealed_lr(cfg, 0.5) - 5.5e-4) < 1e-15
    with pytest.raises(ValueError, match="optim.lr_end"):
        train(tiny(tmp_path / "bad", "algo=sac", "task=hover", "optim.lr_end=-1"))


def test_the_policy_at_the_end_of_the_budget_is_evaluated_and_can_be_the_best(tmp_path):
    """Evaluations every 40 episodes, a budget of 60: the run evaluates after 40 and once more at
    its end (64 episodes, 16 short of the next), and best_policy.pt is whichever ranks higher."""
    import csv
    from quad_mj.rl.checkpoint import safe_torch_load
    from quad_mj.rl.evaluate import evaluation_score
    cfg = tiny(tmp_path, "algo=td3", "task=hover", "train.episodes=60", "eval.every_episodes=40")
    summary = train(cfg)
    rows = list(csv.DictReader(open(tmp_path / "eval.csv")))
    assert [int(r["episodes"]) for r in rows] == [int(rows[0]["episodes"]), summary["episodes"]]
    assert int(rows[0]["episodes"]) < summary["episodes"]
    best = safe_torch_load(tmp_path / BEST_POLICY)["evaluation"]
    scores = [evaluation_score({k: float(v) for k, v in r.items() if k.startswith("eval_") and v}, cfg) for r in rows]
    later_wins = scores[1] > scores[0] or (rows[1]["solved"] == "True" and rows[0]["solved"] != "True")
    assert int(best["episodes"]) == int(rows[1 if later_wins else 0]["episodes"])


@pytest.mark.parametrize("algo, extra", [("td3", []), ("ddpg", []), ("ddpg", ["algo.noise=ou"])])
def test_a_constant_exploration_noise_skips_its_step_and_the_step_would_change_nothing(tmp_path, algo, extra):
    from torchrl.modules import AdditiveGaussianModule

    from quad_mj.rl.agents import exploration_anneals

    cfg = tiny(tmp_path, f"algo={algo}", "task=hover", *extra)
    agent = make_agent(algo, 16, 1, cfg)
    before = {k: v.clone() for k, v in agent.exploration.state_dict().items()}
    agent.exploration.step(256)                   # what the trainer skips: TorchRL's per-frame loop
    after = agent.exploration.state_dict()
    assert before.keys() == after.keys()
    for k in before:
        torch.testing.assert_close(after[k], before[k], rtol=0, atol=0, msg=k)
    assert not exploration_anneals(agent.exploration)
    annealing = AdditiveGaussianModule(spec=agent.exploration.spec["action"], sigma_init=0.3, sigma_end=0.1,
                                       annealing_num_steps=1000)
    assert exploration_anneals(annealing) and not exploration_anneals(None)
    annealing.step(500)
    assert float(annealing.sigma) == pytest.approx(0.2, abs=1e-5)
