"""Observation normalization inside the networks (``network.observation_norm``).

The actor and the critics start with an :class:`ObservationNorm`: ``(x - mean) / std``,
clipped to ``+-clip``, with the running mean and standard deviation of every observation the
trainer has collected so far. Inside the network, rather than as an env transform, so that the
replay buffer keeps raw observations (old transitions are read with the current statistics), and so
that the statistics travel with the policy: checkpoints, ``quad-mj eval``, the collector
workers (their weight sync copies buffers too) and ``quad-mj export`` all see them.

Off by default. The trainer calls :func:`update_observation_norms` after each learning phase
on the batch it has just collected; one call updates every copy (actor, twin critics, target
networks), so all of them normalize alike.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torch import Tensor, nn

STAT_NAMES = ("loc", "scale", "count", "mean", "m2")


class ObservationNorm(nn.Module):
    """``(x[..., :size] - loc) / scale`` clipped to ``+-clip``; the rest of ``x`` (a critic's
    action input) passes unchanged. ``key`` names the input it normalizes (``observation`` or
    the privileged ``state``); its statistics are buffers ``<key>_loc``, ``<key>_scale`` and the
    running ``<key>_count``, ``<key>_mean``, ``<key>_m2`` (float64)."""

    def __init__(self, key: str, size: int, clip: float = 10.0, min_std: float = 1e-3):
        super().__init__()
        if size < 1 or not clip > 0 or not min_std > 0:
            raise ValueError(f"ObservationNorm: size {size}, clip {clip} and min_std {min_std} must be positive")
        self.key, self.size, self.clip, self.min_std = key, int(size), float(clip), float(min_std)
        self.register_buffer(f"{key}_loc", torch.zeros(size))
        self.register_buffer(f"{key}_scale", torch.ones(size))
        self.register_buffer(f"{key}_count", torch.zeros((), dtype=torch.float64))
        self.register_buffer(f"{key}_mean", torch.zeros(size, dtype=torch.float64))
        self.register_buffer(f"{key}_m2", torch.zeros(size, dtype=torch.float64))

    def stat(self, name: str) -> Tensor:
        return getattr(self, f"{self.key}_{name}")

    def forward(self, x: Tensor) -> Tensor:
        return normalize(x, self.stat("loc"), self.stat("scale"), self.clip)

    def extra_repr(self) -> str:
        return f"key={self.key!r}, size={self.size}, clip={self.clip}"


def normalize(x: Tensor, loc: Tensor, scale: Tensor, clip: float) -> Tensor:
    """The normalized head of ``x`` (its first ``loc.shape[-1]`` entries), the tail as it is."""
    n = loc.shape[-1]
    head = ((x[..., :n] - loc) / scale).clamp(-clip, clip)
    return head if x.shape[-1] == n else torch.cat([head, x[..., n:].expand(*head.shape[:-1], -1)], -1)


class NormalizedMLP(nn.Module):
    """An :class:`ObservationNorm` in front of an MLP; several inputs (a critic's observation
    and action) are concatenated first, as TorchRL's ``MLP`` does."""

    def __init__(self, norm: ObservationNorm, mlp: nn.Module):
        super().__init__()
        self.norm, self.mlp = norm, mlp

    def forward(self, *inputs: Tensor) -> Tensor:
        x = inputs[0] if len(inputs) == 1 else torch.cat(inputs, -1)
        return self.mlp(self.norm(x))


def merge_moments(count: Tensor, mean: Tensor, m2: Tensor, batch: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Running (count, mean, M2) with ``batch`` [B, n] merged in: Chan et al.'s parallel form
    of Welford's update (exact, in float64)."""
    batch = batch.reshape(-1, mean.shape[-1]).to(torch.float64)
    nb = batch.shape[0]
    if nb == 0:
        return count, mean, m2
    b_mean = batch.mean(0)
    b_m2 = ((batch - b_mean) ** 2).sum(0)
    total = count + nb
    delta = b_mean - mean
    new_mean = mean + delta * (nb / total)
    new_m2 = m2 + b_m2 + delta ** 2 * (count * nb / total)
    return total, new_mean, new_m2


def _param_sets(loss_module: nn.Module):
    """Every TensorDict of parameters a TorchRL loss module holds (``*_params``)."""
    for name in dir(loss_module):
        if name.endswith("_params") and not name.startswith("_"):
            value = getattr(loss_module, name, None)
            if isinstance(value, TensorDictBase):
                yield value


def norms_of(module: nn.Module) -> dict[str, ObservationNorm]:
    """The :class:`ObservationNorm` of each input key in ``module`` (the first one found)."""
    found: dict[str, ObservationNorm] = {}
    for m in module.modules():
        if isinstance(m, ObservationNorm):
            found.setdefault(m.key, m)
    return found


def _norm_modules(agent) -> dict[str, ObservationNorm]:
    """One :class:`ObservationNorm` per input key, from the agent's actor and the networks of
    its loss module (which keeps them outside its ``modules()``)."""
    found = norms_of(agent.actor)
    for name in ("actor_network", "qvalue_network", "value_network", "critic_network"):
        net = getattr(agent.loss, name, None)
        if isinstance(net, nn.Module):
            for key, norm in norms_of(net).items():
                found.setdefault(key, norm)
    return found


def _stat_tensors(agent) -> dict[tuple[str, str], list[Tensor]]:
    """Every copy of every statistic: (input key, stat name) -> tensors, from the agent's actor
    (what the collector runs) and every parameter set of its loss module (actor, critics,
    targets; twin critics hold theirs stacked, [2, ...])."""
    keys = set(_norm_modules(agent))
    suffixes = {f"{k}_{n}": (k, n) for k in keys for n in STAT_NAMES}
    found: dict[tuple[str, str], list[Tensor]] = {}
    sources = [dict(agent.actor.named_buffers())]
    sources += [{k: p.get(k) for k in p.keys(True, True)} for p in _param_sets(agent.loss)]
    for source in sources:
        for key, tensor in source.items():
            last = key if isinstance(key, str) else key[-1]
            last = last.rsplit(".", 1)[-1]
            if last in suffixes and tensor.device.type != "meta":
                found.setdefault(suffixes[last], []).append(tensor)
    return found


@torch.no_grad()
def update_observation_norms(agent, data) -> bool:
    """Merge the ``observation`` (and ``state``) of ``data`` (a collected batch) into the
    running statistics and write the new ones into every copy the agent holds: its actor (which
    the collector runs), the loss module's actor, critics and target networks. Returns whether
    the agent normalizes at all."""
    tensors = _stat_tensors(agent)
    if not tensors:
        return False
    norms = _norm_modules(agent)
    for key, norm in norms.items():
        if key not in data.keys() or (key, "count") not in tensors:
            continue

        def master(name):
            t = tensors[(key, name)][0]
            return t.reshape(-1)[0] if name == "count" else t.reshape(-1, t.shape[-1])[0]

        count, mean, m2 = merge_moments(master("count"), master("mean"), master("m2"), data.get(key))
        std = (m2 / count.clamp_min(1.0)).sqrt().clamp_min(norm.min_std)
        values = {"count": count, "mean": mean, "m2": m2, "loc": mean, "scale": std}
        for name, value in values.items():
            for t in tensors.get((key, name), []):
                t.data.copy_(value.to(t.dtype).expand_as(t))
    return True
