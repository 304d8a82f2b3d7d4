"""The off-policy options of issue 14, off by default: n-step returns, observation
normalization, critic LayerNorm and width, asymmetric critics, against independent
computations (a Python loop over the time steps, numpy moments) and end to end in training."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from quad_mj.envs.core import PRIVILEGED_DIM
from quad_mj.rl.agents import make_agent
from quad_mj.rl.config import load_config
from quad_mj.rl.normalization import ObservationNorm, merge_moments, norms_of, update_observation_norms
from quad_mj.rl.nstep import n_step_indices, n_step_transitions
from quad_mj.rl.train import train

from test_training import tiny


def _brute_force_n_step(reward, done, gamma, n):
    N, T = reward.shape
    returns, last, steps = np.zeros((N, T)), np.zeros((N, T), int), np.zeros((N, T), int)
    for i in range(N):
        for t in range(T):
            total, k = 0.0, 0
            while True:
                total += gamma ** k * reward[i, t + k]
                if done[i, t + k] or k + 1 == n or t + k + 1 == T:
                    break
                k += 1
            returns[i, t], last[i, t], steps[i, t] = total, t + k, k + 1
    return returns, last, steps


@pytest.mark.parametrize("n", [1, 2, 3, 7])
def test_n_step_returns_match_a_loop_over_time(n):
    g = torch.Generator().manual_seed(n)
    reward = torch.randn(6, 20, generator=g, dtype=torch.float64)
    done = torch.rand(6, 20, generator=g) < 0.15
    got = n_step_indices(reward, done, 0.97, n)
    want = _brute_force_n_step(reward.numpy(), done.numpy(), 0.97, n)
    np.testing.assert_allclose(got[0].numpy(), want[0], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(got[1].numpy(), want[1])
    np.testing.assert_array_equal(got[2].numpy(), want[2])
    assert n == 1 or (got[2] > 1).any()                  # some transitions do look ahead


def test_n_step_transitions_bootstrap_from_the_right_step():
    N, T, n = 3, 12, 4
    g = torch.Generator().manual_seed(0)
    done = torch.zeros(N, T, 1, dtype=torch.bool)
    done[0, 5] = True                       # an episode ends (terminated) at step 5 of drone 0
    data = TensorDict({
        "observation": torch.arange(N * T, dtype=torch.float32).view(N, T, 1).expand(N, T, 3).clone(),
        "state": torch.randn(N, T, PRIVILEGED_DIM, generator=g),
        "action": torch.randn(N, T, 2, generator=g),
        "next": {"observation": 1000 + torch.arange(N * T, dtype=torch.float32).view(N, T, 1).expand(N, T, 3),
                 "state": torch.randn(N, T, PRIVILEGED_DIM, generator=g),
                 "reward": torch.ones(N, T, 1), "done": done, "terminated": done.clone(),
                 "episode_reward": torch.zeros(N, T, 1)}}, [N, T])
    out = n_step_transitions(data, n, 0.5)
    assert n_step_transitions(data, 1, 0.5) is data
    steps = out["steps_to_next_obs"].squeeze(-1)
    assert steps[0, 2].item() == 4 and steps[0, 3].item() == 3 and steps[0, 5].item() == 1   # cut at the end
    assert steps[1, T - 1].item() == 1 and steps[1, T - 2].item() == 2                          # cut at the batch end
    assert out["next", "observation"][0, 3, 0].item() == 1000 + 5                              # o_{t+m} = next of step 5
    assert out["next", "terminated"][0, 3].item() and not out["next", "terminated"][0, 1].item()
    torch.testing.assert_close(out["next", "state"][1, 4], data["next", "state"][1, 7])
    torch.testing.assert_close(out["next", "reward"][1, 0, 0], torch.tensor(1 + 0.5 + 0.25 + 0.125))
    assert "episode_reward" not in out["next"].keys()


def test_running_moments_match_numpy_over_batches():
    rng = np.random.default_rng(0)
    batches = [rng.normal(3.0, 2.0, size=(k, 5)) * np.arange(1, 6) for k in (1, 17, 300, 2)]
    count, mean, m2 = torch.zeros((), dtype=torch.float64), torch.zeros(5, dtype=torch.float64), \
        torch.zeros(5, dtype=torch.float64)
    for b in batches:
        count, mean, m2 = merge_moments(count, mean, m2, torch.as_tensor(b))
    allx = np.concatenate(batches)
    assert count.item() == len(allx)
    np.testing.assert_allclose(mean.numpy(), allx.mean(0), rtol=1e-12)
    np.testing.assert_allclose((m2 / count).numpy(), allx.var(0), rtol=1e-10)


@pytest.mark.parametrize("algo", ["td3", "sac"])
def test_normalized_actor_sees_standardized_observations(algo):
    cfg = load_config([f"algo={algo}", "task=pitch", "network.observation_norm=true", "network.asymmetric_critic=true"])
    agent = make_agent(algo, 16, 2, cfg)
    plain = make_agent(algo, 16, 2, load_config([f"algo={algo}", "task=pitch"]))
    rng = np.random.default_rng(1)
    obs = rng.normal(5.0, 3.0, size=(4, 50, 16)).astype(np.float32)
    state = rng.normal(-2.0, 0.5, size=(4, 50, PRIVILEGED_DIM)).astype(np.float32)
    assert update_observation_norms(agent, TensorDict({"observation": torch.as_tensor(obs),
                                                       "state": torch.as_tensor(state)}, [4, 50]))
    assert not update_observation_norms(plain, TensorDict({"observation": torch.as_tensor(obs)}, [4, 50]))
    norm = norms_of(agent.actor)["observation"]
    flat = obs.reshape(-1, 16).astype(np.float64)
    np.testing.assert_allclose(norm.stat("loc").numpy(), flat.mean(0), rtol=1e-5)
    np.testing.assert_allclose(norm.stat("scale").numpy(), flat.std(0), rtol=1e-5)
    # the actor's own MLP behind it sees (x - mean) / std
    x = torch.as_tensor(obs[0, :5])
    mlp = norm_owner = next(m for m in agent.actor.modules() if hasattr(m, "norm") and isinstance(m.norm, ObservationNorm))
    expected = norm_owner.mlp(torch.as_tensor((obs[0, :5] - flat.mean(0)) / flat.std(0), dtype=torch.float32))
    torch.testing.assert_close(mlp(x), expected, rtol=1e-4, atol=1e-5)
    # the critics' copies (twin, target) carry the state's statistics
    for params in (agent.loss.qvalue_network_params, agent.loss.target_qvalue_network_params):
        loc = params.flatten_keys(".")["module.norm.state_loc"]
        assert loc.shape == (2, PRIVILEGED_DIM)
        np.testing.assert_allclose(loc[1].numpy(), state.reshape(-1, PRIVILEGED_DIM).mean(0), rtol=1e-5)


def test_critic_width_and_layer_norm_shape_the_critics_only():
    cfg = load_config(["algo=sac", "task=pitch", "network.critic_hidden_sizes=[512,512]", "network.critic_layer_norm=true"])
    agent = make_agent("sac", 16, 2, cfg)
    q = agent.loss.qvalue_network
    assert [m.normalized_shape for m in q.modules() if isinstance(m, torch.nn.LayerNorm)] == [(512,), (512,)]
    assert [m.out_features for m in q.modules() if isinstance(m, torch.nn.Linear)] == [512, 512, 1]
    actor_sizes = [m.out_features for m in agent.actor.modules() if isinstance(m, torch.nn.Linear)]
    assert actor_sizes == [*cfg.network.hidden_sizes, 4] and 512 not in actor_sizes
    assert not any(isinstance(m, torch.nn.LayerNorm) for m in agent.actor.modules())
    with pytest.raises(ValueError, match="critic_hidden_sizes"):
        make_agent("sac", 16, 2, load_config(["algo=sac", "network.critic_hidden_sizes=[0]"]))


def test_bad_option_values_name_the_field(tmp_path):
    with pytest.raises(ValueError, match="optim.n_steps"):
        train(tiny(tmp_path / "a", "algo=td3", "optim.n_steps=0"))
    with pytest.raises(ValueError, match="optim.n_steps is for ddpg"):
        train(tiny(tmp_path / "b", "algo=ppo", "optim.n_steps=3"))
    with pytest.raises(ValueError, match="observation_norm_clip"):
        train(tiny(tmp_path / "c", "algo=td3", "network.observation_norm_clip=-1"))


@pytest.mark.parametrize("algo,backend", [("td3", "inprocess"), ("sac", "async"), ("ppo", "inprocess")])
def test_options_train_end_to_end_and_resume(tmp_path, algo, backend):
    """A run with the options on: the buffer holds n-step transitions with the state, the
    statistics follow the collected observations, the best policy and the resumed run carry them."""
    from quad_mj.rl.checkpoint import load_actor
    extra = ["network.observation_norm=true", "network.asymmetric_critic=true", f"collector.backend={backend}"]
    if algo == "ppo":
        extra += ["algo.steps_per_env=50", "algo.epochs=1", "algo.minibatch_size=100"]
    else:
        extra += ["optim.n_steps=3", "network.critic_layer_norm=true", "network.critic_hidden_sizes=[24,24]"]
    cfg = tiny(tmp_path, f"algo={algo}", "task=goal3d", "train.episodes=16", *extra)
    summary = train(cfg)
    assert summary["episodes"] >= 16
    saved = torch.load(tmp_path / "checkpoint.pt", weights_only=False)
    counts = [v for k, v in saved["loss"].items() if k.endswith("norm.observation_count")]
    assert counts and all(c.item() == summary["env_steps"] for c in counts)   # every collected observation, once
    if algo != "ppo":
        data = saved["buffer"]["data"]
        assert "state" in data.keys() and data["steps_to_next_obs"].max().item() == 3
    actor, _ = load_actor(tmp_path)
    loc = norms_of(actor)["observation"].stat("loc")
    assert loc.abs().sum() > 0 and torch.isfinite(loc).all()
    resumed = train(tiny(tmp_path, f"algo={algo}", "task=goal3d", "train.episodes=24", "resume=true", *extra))
    saved = torch.load(tmp_path / "checkpoint.pt", weights_only=False)
    key = [k for k in saved["loss"] if k.endswith("norm.observation_count")][0]
    assert saved["loss"][key].item() == resumed["env_steps"]
