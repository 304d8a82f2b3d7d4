"""Every private member of TorchRL and torch that quad_mj reads, each behind one named function.

The native learner (:mod:`quad_mj.rl.updates`) computes the losses of TorchRL's loss modules as
plain tensor code, on those modules' own parameters. Where TorchRL 0.14.1 (or torch 2.13.0)
offers a public way to get what it needs, the learner uses that (``buffer.transform``,
``loss.loss_mask_key``, ``loss.clip_epsilon``, ``loss.entropy_coeff``, ``loss.critic_coeff``,
``SACLoss.value_network_params``, a distribution's ``event_shape``, ``Tensor.normal_``). What
is left has no public counterpart in the pinned versions and is read here, and only here: no
other quad_mj module touches a ``_private`` member of a TorchRL or torch object.

Each function checks that the member is still there and still has the type it had in the
pinned version (:data:`PINNED`, the versions ``pyproject.toml`` pins); when it is not, it raises
:class:`PrivateAPIChanged` naming the member, the pinned and the installed version and the
function to update, instead of letting an upgrade fail later with an unrelated error (or not
at all, with other numbers). tests/test_torchrl_private.py calls each one on the objects
:func:`quad_mj.rl.agents.make_agent` builds.
"""

from __future__ import annotations

import importlib.metadata
from typing import Callable

import torch
from tensordict import TensorDictBase
from torch import Tensor

__all__ = ["PINNED", "PrivateAPIChanged", "foreach_lerp_", "fused_adam_", "optimizer_step_hooks",
           "ppo_entropy", "ppo_entropy_coeff_map",
           "sampler_generator", "soft_update_pairs", "tensor_storage_data", "transform_cache_size",
           "value_estimator_if_made", "format1_checkpoint_types"]

PINNED = {"torchrl": "0.14.1", "torch": "2.13.0", "tensordict": "0.14.3", "numpy": "2.4.6"}
"""The versions whose private members this module reads (as pinned in ``pyproject.toml``)."""


class PrivateAPIChanged(RuntimeError):
    """A private TorchRL or torch member read here is gone or has changed shape."""


def _installed(package: str) -> str:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def changed(package: str, member: str, function: str, how: str = "is gone") -> PrivateAPIChanged:
    """The error for ``member`` of ``package`` (``"torchrl"`` or ``"torch"``) read by
    ``function`` of this module: ``how`` it differs from the pinned version."""
    return PrivateAPIChanged(f"{package} {PINNED[package]}'s {member} {how} (installed {package} "
                             f"{_installed(package)}): quad_mj.rl.torchrl_private.{function} needs updating")


_MISSING = object()


def _member(obj, name: str, package: str, owner: str, function: str):
    value = getattr(obj, name, _MISSING)
    if value is _MISSING:
        raise changed(package, f"{owner}.{name}", function)
    return value


# ---- target networks ---------------------------------------------------------------------------

def soft_update_pairs(updater) -> tuple[list[Tensor], list[Tensor]]:
    """The tensors ``SoftUpdate.step()`` moves: (sources, targets), the ``.data`` of each
    parameter and of its target, in the same order, leaf by leaf.

    Reads ``SoftUpdate._sources`` and ``SoftUpdate._targets`` (TensorDicts of the loss module's
    ``*_params`` and ``target_*_params``, keyed ``name`` and ``target_name``). TorchRL 0.14.1
    keeps there, after ``init_()``, only the pairs it really updates (a target distinct from a
    trainable source); it offers no public list of them (the loss module's ``target_*_params``
    also hold targets ``SoftUpdate`` leaves alone), so the one foreach lerp of
    :class:`quad_mj.rl.updates` would otherwise have to repeat that filtering.
    """
    sources = _member(updater, "_sources", "torchrl", "SoftUpdate", "soft_update_pairs")
    targets = _member(updater, "_targets", "torchrl", "SoftUpdate", "soft_update_pairs")
    for name, td in (("_sources", sources), ("_targets", targets)):
        if not isinstance(td, TensorDictBase):
            raise changed("torchrl", f"SoftUpdate.{name}", "soft_update_pairs",
                          f"is no longer a TensorDict (got {type(td).__name__})")
    src, dst = [], []
    for key in sources.keys(True, True):
        k = (key,) if isinstance(key, str) else key
        target = targets.get(("target_" + k[0], *k[1:]), None)
        if not isinstance(target, Tensor):
            raise changed("torchrl", "SoftUpdate._targets", "soft_update_pairs",
                          f"no longer holds 'target_{k[0]}' for the source {key!r}")
        src.append(sources.get(k).data)
        dst.append(target.data)
    return src, dst


def foreach_lerp_(targets: list[Tensor], sources: list[Tensor], weight: float) -> None:
    """``target.lerp_(source, weight)`` for every pair, in one call (in place; returns None).

    Calls ``torch._foreach_lerp_``, the multi-tensor kernel torch's own optimizers use. torch
    2.13.0 has no public multi-tensor lerp: ``Tensor.lerp_`` per tensor (what TorchRL's
    ``SoftUpdate`` does) gives the same numbers at one dispatch per tensor.
    """
    lerp = getattr(torch, "_foreach_lerp_", None)
    if not callable(lerp):
        raise changed("torch", "torch._foreach_lerp_", "foreach_lerp_")
    lerp(targets, sources, weight)


# ---- loss modules ------------------------------------------------------------------------------

def fused_adam_(params: list[Tensor], grads: list[Tensor], exp_avgs: list[Tensor], exp_avg_sqs: list[Tensor],
                steps: list[Tensor], *, lr: float, beta1: float, beta2: float, weight_decay: float,
                eps: float) -> None:
    """One Adam step of every parameter in place, with its moments and its (already counted)
    step: ``torch._fused_adam_``, the kernel that ``torch.optim.Adam(fused=True).step()`` ends in,
    called as :func:`torch.optim.adam._fused_adam` calls it (no amsgrad, no maximize, no grad
    scaling). :class:`quad_mj.rl.updates.DirectAdam` calls it without the rest of
    ``Optimizer.step``."""
    kernel = getattr(torch, "_fused_adam_", None)
    if not callable(kernel):
        raise changed("torch", "torch._fused_adam_", "fused_adam_")
    kernel(params, grads, exp_avgs, exp_avg_sqs, [], steps, amsgrad=False, lr=lr, beta1=beta1, beta2=beta2,
           weight_decay=weight_decay, eps=eps, maximize=False, grad_scale=None, found_inf=None)


def optimizer_step_hooks(optimizer) -> int:
    """How many step hooks (pre and post, ``Optimizer._optimizer_step_pre_hooks`` and
    ``_optimizer_step_post_hooks``) ``optimizer`` has: a learner that steps it without
    ``step()`` must not skip any."""
    pre = _member(optimizer, "_optimizer_step_pre_hooks", "torch", "Optimizer", "optimizer_step_hooks")
    post = _member(optimizer, "_optimizer_step_post_hooks", "torch", "Optimizer", "optimizer_step_hooks")
    return len(pre) + len(post)


def value_estimator_if_made(loss):
    """The value estimator of ``loss`` if one has been made (``make_value_estimator``), else None.

    Reads ``LossModule._value_estimator``. The public ``loss.value_estimator`` property builds
    TorchRL's default estimator (with its default gamma) when none was made, changing the loss
    module; TorchRL 0.14.1 has no public way to ask whether one exists.
    """
    from torchrl.objectives.value import ValueEstimatorBase

    est = _member(loss, "_value_estimator", "torchrl", "LossModule", "value_estimator_if_made")
    if est is not None and not isinstance(est, ValueEstimatorBase):
        raise changed("torchrl", "LossModule._value_estimator", "value_estimator_if_made",
                      f"is no longer a ValueEstimatorBase or None (got {type(est).__name__})")
    return est


def ppo_entropy_coeff_map(loss) -> dict | None:
    """The per-action-head entropy coefficients of a PPO loss, or None for one scalar
    coefficient (the ``entropy_coeff`` buffer).

    Reads ``PPOLoss._entropy_coeff_map``. Built with a mapping, TorchRL 0.14.1 sets the public
    ``entropy_coeff`` buffer to 0.0, so a mapping cannot be told from a scalar 0 without it.
    """
    coeffs = _member(loss, "_entropy_coeff_map", "torchrl", "PPOLoss", "ppo_entropy_coeff_map")
    if coeffs is not None and not isinstance(coeffs, dict):
        raise changed("torchrl", "PPOLoss._entropy_coeff_map", "ppo_entropy_coeff_map",
                      f"is no longer a dict or None (got {type(coeffs).__name__})")
    return coeffs


def ppo_entropy(loss, dist, adv_shape: torch.Size) -> Tensor:
    """PPO's entropy estimate of ``dist`` as ``loss.forward`` computes it: the analytic entropy
    where the distribution has one, else (TanhNormal) minus the mean log-probability of
    ``loss.samples_mc_entropy`` reparameterised draws (random numbers are drawn). A tensor of
    shape ``adv_shape + (1,)`` for one action head.

    Calls ``PPOLoss._get_entropy(dist, adv_shape=...)``: TorchRL 0.14.1 computes PPO's entropy
    only inside the loss's forward and has no public function for it.
    """
    get_entropy = _member(loss, "_get_entropy", "torchrl", "PPOLoss", "ppo_entropy")
    if not callable(get_entropy):
        raise changed("torchrl", "PPOLoss._get_entropy", "ppo_entropy", "is no longer a method")
    return get_entropy(dist, adv_shape=adv_shape)


# ---- distributions -----------------------------------------------------------------------------

def transform_cache_size(transform) -> int:
    """The cache size of a torch distribution transform: 0 (no cache) or 1 (the last x, y).

    Reads ``torch.distributions.Transform._cache_size``. torch 2.13.0 takes the cache size as a
    constructor argument and in ``with_cache()`` but has no public getter for it.
    """
    size = _member(transform, "_cache_size", "torch", "distributions.Transform", "transform_cache_size")
    if not isinstance(size, int):
        raise changed("torch", "distributions.Transform._cache_size", "transform_cache_size",
                      f"is no longer an int (got {type(size).__name__})")
    return size


# ---- replay buffers ----------------------------------------------------------------------------

def tensor_storage_data(storage) -> TensorDictBase | None:
    """The TensorDict a ``TensorStorage`` (``LazyTensorStorage``) keeps its entries in, at full
    capacity (rows from ``len(storage)`` on are not written yet); None while the storage is not
    initialized or when it holds something other than a TensorDict.

    Reads ``TensorStorage._storage``. TorchRL 0.14.1's public reads (``storage.get(index)``,
    ``storage[index]``) gather every entry the collector wrote, and ``storage[:]`` slices all of
    them: about 0.9 ms per call for a 100k-row buffer of 20 entries that is not full, on
    the 2-core CPU of docs/training.md, a fifth of one update; the learner gathers only the six
    entries a loss reads.
    """
    data = _member(storage, "_storage", "torchrl", "TensorStorage", "tensor_storage_data")
    return data if isinstance(data, TensorDictBase) else None


def sampler_generator(sampler) -> torch.Generator | None:
    """The ``torch.Generator`` a replay buffer's sampler draws with (``ReplayBuffer(generator=)``
    or ``set_rng``), or None for torch's global generator.

    Reads ``Sampler._rng``. TorchRL 0.14.1 sets it through ``ReplayBuffer.set_rng`` (the same
    generator on the storage, sampler and writer) but has no public getter.
    """
    rng = _member(sampler, "_rng", "torchrl", "Sampler", "sampler_generator")
    if rng is not None and not isinstance(rng, torch.Generator):
        raise changed("torchrl", "Sampler._rng", "sampler_generator",
                      f"is no longer a torch.Generator or None (got {type(rng).__name__})")
    return rng


FENCED: dict[str, Callable] = {f.__name__: f for f in (
    soft_update_pairs, foreach_lerp_, fused_adam_, optimizer_step_hooks, value_estimator_if_made,
    ppo_entropy_coeff_map, ppo_entropy, transform_cache_size, tensor_storage_data, sampler_generator)}
"""Every function of this module that reads a private member (tests/test_torchrl_private.py)."""


# ---- checkpoints of format 1 ---------------------------------------------------------------------

def format1_checkpoint_types() -> list:
    """What ``torch.load(weights_only=True)`` must allow, beyond tensors, to read a checkpoint that
    quad_mj 0.1 wrote (format 1): numpy arrays and dtypes (its numpy RNG state) and a TensorDict
    (its replay buffer), and nothing else (:func:`quad_mj.rl.checkpoint.safe_torch_load`).

    Reads numpy's ``numpy._core.multiarray._reconstruct`` (how an ndarray pickles) and
    tensordict's ``tensordict._reductions._make_td`` (how a TensorDict pickles): the names such a
    file asks the unpickler for, which neither package exposes publicly.
    """
    import numpy as np
    from tensordict import TensorDict

    try:
        from numpy._core.multiarray import _reconstruct
    except ImportError:
        raise changed("numpy", "numpy._core.multiarray._reconstruct", "format1_checkpoint_types") from None
    try:
        from tensordict._reductions import _make_td
    except ImportError:
        raise changed("tensordict", "tensordict._reductions._make_td", "format1_checkpoint_types") from None
    dtypes = [type(np.dtype(t)) for t in (np.uint32, np.int64, np.float32, np.float64, np.bool_)]
    return [_reconstruct, np.ndarray, np.dtype, *dtypes, TensorDict, _make_td]
