"""``optim.autocast=bf16``: the native learners' hidden layers multiply in bfloat16, their output
layers, losses, weights and optimizer states stay float32, and an update tracks the float32 one."""

from __future__ import annotations

import copy

import pytest
import torch
import torch.nn.functional as F

from quad_mj.rl.agents import make_agent
from quad_mj.rl.config import load_config
from quad_mj.rl.updates import OffPolicyLearner, PPOLearner, learner_options

from test_updates import GOAL3D, PITCH, ppo_batch, replay_batch, twins


def reference_forward(net, x: torch.Tensor) -> torch.Tensor:
    """An MLP of the learner's (weights, biases, LayerNorms, activation) by hand: each hidden
    layer's product on bfloat16 copies of its input, weight and bias, LayerNorm in float32 (as
    autocast runs it), the output layer in float32 on the hidden result."""
    last = len(net.layers) - 1
    stacked = net.stacked
    if stacked and x.dim() == 2:
        x = x.expand(net.layers[0][0].shape[0], *x.shape)
    for i, (w, b) in enumerate(net.layers):
        if i < last:
            if stacked:
                x = torch.baddbmm(b.unsqueeze(-2).bfloat16(), x.bfloat16(), w.transpose(-1, -2).bfloat16())
            else:
                x = F.linear(x.bfloat16(), w.bfloat16(), b.bfloat16())
            if i in net.layer_norms:
                g, beta, eps = net.layer_norms[i]
                if stacked:
                    x = F.layer_norm(x.float(), x.shape[-1:], eps=eps) * g.unsqueeze(-2) + beta.unsqueeze(-2)
                else:
                    x = F.layer_norm(x.float(), x.shape[-1:], g, beta, eps)
            x = net.act(x)
        else:
            x = x.float()
            x = torch.baddbmm(b.unsqueeze(-2), x, w.transpose(-1, -2)) if stacked else F.linear(x, w, b)
    return x


@pytest.mark.parametrize("algo,extra", [
    ("ddpg", ["network.critic_layer_norm=true"]),     # one critic, LayerNorms after its hidden layers
    ("td3", []),                                      # twin critics: stacked weights, batched matmuls
])
def test_hidden_layers_multiply_in_bfloat16_and_the_output_layer_in_float32(algo, extra):
    cfg = load_config([f"algo={algo}", *PITCH["overrides"], *extra])
    torch.manual_seed(0)
    agent = make_agent(algo, PITCH["obs"], PITCH["act"], cfg)
    learner = OffPolicyLearner(agent, cfg, autocast="bf16")
    x = torch.randn(256, PITCH["obs"] + PITCH["act"])
    with torch.no_grad():
        got = learner.q(x)
        learner.q.lower = None
        full = learner.q(x)
        want = reference_forward(learner.q, x)
    assert got.dtype == torch.float32
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-6)
    gap = float((got - full).abs().max() / full.abs().max())
    assert 1e-5 < gap < 3e-2, gap      # bfloat16 rounding shows, and stays small


@pytest.mark.parametrize("algo", ["ddpg", "td3", "sac"])
def test_off_policy_updates_in_bfloat16_track_float32(algo):
    cfg, a, b = twins(algo, PITCH)
    full = OffPolicyLearner(a, cfg)
    half = OffPolicyLearner(b, cfg, autocast="bf16")
    start = copy.deepcopy(b.loss.state_dict())
    for i in range(4):
        batch = replay_batch(256, PITCH["obs"], PITCH["act"], seed=i)
        torch.manual_seed(100 + i)
        full.update(batch.clone())
        torch.manual_seed(100 + i)
        half.update(batch.clone())
        for k, v in full.stats().items():
            assert abs(half.stats()[k] - v) <= 5e-2 * max(1.0, abs(v)), (algo, i, k, half.stats()[k], v)
    after = b.loss.state_dict()
    assert all(t.dtype == start[k].dtype for k, t in after.items())            # weights stay float32
    assert max(float((after[k].float() - start[k].float()).abs().max()) for k in start) > 1e-4
    for opt in b.optimizers.values():
        for state in opt.state.values():
            assert all(t.dtype == torch.float32 for t in state.values() if t.is_floating_point())


def test_ppo_updates_in_bfloat16_track_float32():
    cfg, a, b = twins("ppo", GOAL3D, ["algo.epochs=1", "algo.minibatch_size=512"])
    data = ppo_batch(a)
    torch.manual_seed(5)
    expected = PPOLearner(a, cfg).update(data.clone())
    torch.manual_seed(5)
    got = PPOLearner(b, cfg, autocast="bf16").update(data.clone())
    assert set(got) == set(expected)
    for k in got:
        assert abs(got[k] - expected[k]) <= 5e-2 * max(1.0, abs(expected[k])), (k, got[k], expected[k])
    sa, sb = a.loss.state_dict(), b.loss.state_dict()
    assert all(sb[k].dtype == sa[k].dtype for k in sa)
    diff = max(float((sa[k].float() - sb[k].float()).abs().max()) for k in sa)
    assert 0 < diff < 1e-2          # a different rounding, the same step


def test_autocast_errors_name_the_option():
    with pytest.raises(ValueError, match="optim.autocast must be null or one of bf16"):
        learner_options(load_config(["algo=td3", "optim.autocast=fp8"]))
    with pytest.raises(ValueError, match="optim.autocast needs the native learner"):
        learner_options(load_config(["algo=td3", "optim.autocast=bf16", "optim.learner=torchrl"]))
    assert learner_options(load_config(["algo=td3"])).autocast is None
    assert learner_options(load_config(["algo=td3", "optim.autocast=bf16"])).autocast == "bf16"
