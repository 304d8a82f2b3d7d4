"""n-step transitions for the off-policy learners (``optim.n_steps``, 1 = off).

A transition at decision t becomes (o_t, a_t, R_t, o_{t+m}, terminated_{t+m-1}, m) with
R_t = sum_{k<m} gamma^k r_{t+k} and m = min(n, steps to the episode's end, steps left in the
collected batch): the target is R_t + gamma^m (1 - terminated) Q'(o_{t+m}, pi'(o_{t+m})), the
learners raise gamma to the power ``steps_to_next_obs`` (TorchRL's key for it, which its TD(0)
estimator reads as well). Cutting at the batch end keeps every transition's target exact: a
shorter lookahead is still an unbiased bootstrap, only a less far-sighted one. The returns are
computed off-policy without correction (as in Rainbow, D4PG): the bias is small for small n.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase

NEXT_KEYS = ("observation", "state", "terminated", "done")


def n_step_indices(reward: torch.Tensor, done: torch.Tensor, gamma: float, n: int):
    """(returns, last, steps) of the n-step transitions of a [drones, time] batch.

    ``reward``, ``done``: [N, T] (``done`` true where an episode ended at that step).
    ``returns[i, t]`` = sum_{k<m} gamma^k reward[i, t+k]; ``last[i, t]`` = t + m - 1, the step
    whose ``next`` values the transition bootstraps from; ``steps[i, t]`` = m."""
    N, T = reward.shape
    t = torch.arange(T, device=reward.device).expand(N, T)
    returns = torch.zeros_like(reward)
    last = t.clone()
    steps = torch.zeros(N, T, dtype=torch.int64, device=reward.device)
    alive = torch.ones(N, T, dtype=torch.bool, device=reward.device)
    for k in range(n):
        idx = t + k
        valid = alive & (idx < T)
        idx = idx.clamp(max=T - 1)
        returns = returns + torch.where(valid, (gamma ** k) * reward.gather(1, idx), 0.0)
        last = torch.where(valid, idx, last)
        steps = torch.where(valid, k + 1, steps)
        alive = valid & ~done.gather(1, idx)
    return returns, last, steps


def n_step_transitions(data: TensorDictBase, n: int, gamma: float) -> TensorDictBase:
    """The n-step transitions of a collected ``[drones, time]`` batch: the keys the off-policy
    learners read (``observation``, ``action``, ``state`` if present, and ``next``:
    ``observation``, ``reward``, ``terminated``, ``done``, ``state``), plus
    ``steps_to_next_obs`` [N, T, 1]. ``n`` = 1 returns ``data`` itself."""
    if n <= 1:
        return data
    if data.batch_dims != 2:
        raise ValueError(f"n_step_transitions: expected a [drones, time] batch, got batch size {tuple(data.batch_size)}")
    reward = data.get(("next", "reward"))
    done = data.get(("next", "done"))
    returns, last, steps = n_step_indices(reward.squeeze(-1), done.squeeze(-1), float(gamma), int(n))
    nxt = data.get("next")

    def at_last(x):
        index = last.view(*last.shape, *([1] * (x.dim() - 2))).expand_as(x)
        return x.gather(1, index)

    out = {"observation": data.get("observation"), "action": data.get("action"),
           "steps_to_next_obs": steps.unsqueeze(-1)}
    if "state" in data.keys():
        out["state"] = data.get("state")
    nxt_out = {"reward": returns.unsqueeze(-1).to(reward.dtype)}
    for key in NEXT_KEYS:
        if key in nxt.keys():
            nxt_out[key] = at_last(nxt.get(key))
    return TensorDict({**out, "next": TensorDict(nxt_out, batch_size=data.batch_size)}, batch_size=data.batch_size)
