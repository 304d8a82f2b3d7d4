"""The FLOP limit of ``quad-mj bench``'s learner rows (benchmarks/reference_learners.py): the
count of an update's matmul FLOPs against the count written out by hand."""

from __future__ import annotations

import torch
from torch import nn

from reference_learners import matmul_rate, update_flops


def test_update_flops_counts_forward_and_backward_matmuls_of_an_mlp():
    batch, d_in, h = 64, 20, 32
    net = nn.Sequential(nn.Linear(d_in, h), nn.ReLU(), nn.Linear(h, h), nn.ReLU(), nn.Linear(h, 1))
    x = torch.randn(batch, d_in)

    def step():
        net.zero_grad()
        net(x).sum().backward()

    macs_forward = batch * (d_in * h + h * h + h * 1)
    # backward: the weight gradient of every layer, the input gradient of all but the first
    # (x does not require a gradient)
    macs_backward = macs_forward + batch * (h * h + h * 1)
    assert update_flops(step) == 2 * (macs_forward + macs_backward)
    assert update_flops(step, units=4) == 2 * (macs_forward + macs_backward) / 4


def test_update_flops_counts_the_stacked_critics_batched_matmuls():
    k, batch, d, h = 2, 16, 8, 12
    w1, w2 = torch.randn(k, h, d, requires_grad=True), torch.randn(k, 1, h, requires_grad=True)
    b1, b2 = torch.zeros(k, 1, h), torch.zeros(k, 1, 1)
    x = torch.randn(batch, d).expand(k, batch, d)

    def forward():
        torch.baddbmm(b2, torch.relu(torch.baddbmm(b1, x, w1.transpose(-1, -2))), w2.transpose(-1, -2))

    assert update_flops(forward) == 2 * k * batch * (d * h + h)


def test_matmul_rate_is_a_positive_flop_rate():
    rate = matmul_rate(64, 64, 64, min_s=0.02, repeats=1)
    assert 1e6 < rate < 1e14


def test_profile_split_assigns_each_stack_to_its_part_and_native_activity():
    from profile_split import split

    train = "<module> (quad-mj:6);train (quad_mj/rl/train.py:320)"
    upd = train + ";OffPolicyLearner.sample_and_update (quad_mj/rl/updates.py:634)"
    raw = "\n".join([
        upd + ";OffPolicyLearner._step (quad_mj/rl/updates.py:593);OffPolicyLearner._native_losses "
              "(quad_mj/rl/updates.py:537);_MLP.__call__ (quad_mj/rl/updates.py:270);mkl_blas_def_sgemm_kernel_0_zen "
              "(libtorch_cpu.so) 30",
        upd + ";OffPolicyLearner._step (quad_mj/rl/updates.py:607);Tensor.backward (torch/_tensor.py:623);"
              "backward (torch/autograd/__init__.py:395);at::native::relu (libtorch_cpu.so) 20",
        upd + ";OffPolicyLearner._step (quad_mj/rl/updates.py:613);Adam.step (torch/optim/adam.py:248);"
              "gomp_team_barrier_wait_end (libgomp.so.1) 10",
        upd + ";_sample_tensors (quad_mj/rl/updates.py:655) 5",
        upd + ";OffPolicyLearner._step (quad_mj/rl/updates.py:716);grad (torch/autograd/__init__.py:503);"
              "at::native::add (libtorch_cpu.so) 4",
        upd + ";OffPolicyLearner._step (quad_mj/rl/updates.py:717);DirectAdam.step (quad_mj/rl/updates.py:250);"
              "at::native::_fused_adam_kernel (libtorch_cpu.so) 3",
        train + ";Collector.rollout (torchrl/collectors/_single.py:2153);QuadVectorEnv.step (quad_mj/envs/vector.py:10) 25",
        train + ";evaluate (quad_mj/rl/evaluate.py:40);fly (quad_mj/eval/rollouts.py:12) 10",
        "<module> (quad-mj:6);main (quad_mj/cli/__init__.py:101);_find_and_load (<frozen importlib._bootstrap>:1176);"
        "<module> (torchrl/modules/__init__.py:1) 7",
        upd + ";OffPolicyLearner._step (quad_mj/rl/updates.py:716);_MLP.grad_fn (quad_mj/rl/updates.py:1) 2",
        "garbage line without a count",
    ])
    r = split(raw)
    assert r["samples"] == 116 and r["native_frames"]
    assert r["parts"] == {"start-up (imports)": 7, "env": 25, "replay sampling": 5, "update: forward": 30, "update: backward": 24,
                          "update: optimizer step": 13, "update: other Python": 2, "evaluation": 10}
    assert r["native"]["update: forward"] == {"matmul arithmetic": 30}
    assert r["native"]["update: backward"] == {"dispatch, autograd, elementwise, allocation": 24}
    assert r["native"]["update: optimizer step"] == {"thread synchronization": 10,
                                                     "dispatch, autograd, elementwise, allocation": 3}
