"""Fast learners: the gradient updates of ``quad-mj train`` without per-update overhead.

:class:`OffPolicyLearner` (DDPG, TD3, SAC) and :class:`PPOLearner` do what the trainer's former
``off_policy_update`` / ``ppo_update`` did (``benchmarks/bench_updates.py`` keeps their code as
the reference it measures and checks against), on the same parameters (those of the
agent's TorchRL loss module, ``agent.loss``), with the same optimizers
(``agent.optimizers``) and target networks, so checkpoints (``agent.loss.state_dict()``,
``agent.optimizers[k].state_dict()``) keep saving and loading as before.

Which learner runs: ``optim.learner: auto``, the default (experiments/config.yaml), runs the
native losses (below) for every loss module :func:`quad_mj.rl.agents.make_agent` builds (DDPG,
TD3, SAC v2 with twin critics, ClipPPOLoss) and calls the TorchRL loss module itself only for a
configuration the native code does not reimplement, with a warning (``optim.learner: native``
raises there instead; ``torchrl`` always calls the module). Native is the default because on
this CPU TorchRL's eager loss forward costs more than a whole hand-written update, and the
native losses give the same updates, to float rounding (tests/test_updates.py), at 2.5x to
4.5x the updates/s of TorchRL's objectives for DDPG, TD3 and SAC and 1.4x to 2.8x for PPO
(``benchmarks/bench_learner.py sections=learner``). The TorchRL and torch private members this
needs are read only through :mod:`quad_mj.rl.torchrl_private`, which names the member and the
pinned version when an upgrade removes or changes one. How an update is driven
(``benchmarks/bench_updates.py`` measures each piece):

* **Replay**: ``sample_and_update(buffer, n)`` draws the indices of all ``n`` batches at once
  and gathers only the six entries a loss reads, straight from the buffer's contiguous
  storage, instead of ``n`` calls of ``buffer.sample()`` that each gather every entry the
  collector wrote (about 20). The buffer does not change between the ``n`` updates, so the
  batches are drawn from the same distribution (uniform, with replacement).
* **Losses** (``optim.learner``): ``native`` evaluates each TorchRL objective's loss as plain
  tensor code on the loss module's own parameter tensors: the same functions (TD(0) targets on
  ``terminated``, TD3's clipped target noise, twin critics summed, SAC's entropy terms and alpha
  loss, PPO's clipped surrogate on standardised advantages), the same random draws in the same
  order, twin critics vectorised (one batched matmul per layer, like TorchRL's vmap), TorchRL's
  ``NormalParamExtractor`` module and ``TanhNormal`` transform objects. ``torchrl`` calls the
  loss module itself (``agent.loss(batch)``) and keeps the other speed-ups. ``auto``
  (default): native where the loss module is one it covers (all four of
  :func:`quad_mj.rl.agents.make_agent`), else TorchRL's, with a warning. Why native: on this
  CPU, TorchRL's loss forward alone (TensorDict dispatch, functional parameter swaps, vmap)
  costs more than a whole hand-written update, so eager TorchRL objectives stay under 0.7x of
  it even with every other speed-up here (DDPG 0.7x to 0.8x, TD3 0.45x, SAC 0.55x);
  ``torch.compile`` takes that overhead away (TorchRL's objectives then reach 0.8x to 1.5x
  with the best backend for each), after 10 s to 50 s of compiling, cold. The native losses
  run at 1.3x to 1.5x with no warm-up (``benchmarks/bench_updates.py``, one thread).
* **Optimizers**: the agent's Adam optimizers are switched to PyTorch's fused CPU kernel
  (``fused=True``: the same algorithm in one kernel per step, equal to float rounding;
  ``optim.fused_adam``), and the off-policy learners step them through :class:`DirectAdam`:
  ``torch.autograd.grad`` straight into one ``torch._fused_adam_`` call for all the optimizers
  due, without ``zero_grad`` or ``Optimizer.step``'s Python (bit-equal to ``opt.step()``;
  1.07x to 1.14x per 64x64 update, ``benchmarks/bench_levers.py --profile fast``). With
  ``optim.max_grad_norm`` (clipping reads ``.grad``) they step as PyTorch does.
* **Targets**: Polyak averaging as one foreach lerp (``torch._foreach_lerp_``, through
  :func:`quad_mj.rl.torchrl_private.foreach_lerp_`) over the tensors TorchRL's ``SoftUpdate``
  updates, with its weight ``1 - eps``.
* **TD3**: on critic-only steps the actor loss is not computed (TorchRL's ``TD3Loss`` computes
  it and the update drops it); the actor pre-activation L2 term reuses the actor forward of the
  actor loss.
* **PPO**: the tensors the loss reads (observation, action, old log-probability, advantage,
  value target, and the stored actions' tanh pre-images and log-Jacobians, which do not depend
  on the parameters) are taken out of the batch once per iteration and shuffled once per epoch
  (one gather each); minibatches are views of them, not re-wrapped TensorDicts.
* ``optim.compile`` (default off: best for runs of minutes or less): ``torch.compile`` of the
  loss computation, ``dynamic=False`` (a new batch size compiles again). ``true`` is Inductor;
  a string names a mode (``"max-autotune-no-cudagraphs"``) or a backend (``"eager"``: Dynamo
  only, ``"aot_eager"``, ``"inductor"``). On CPU it pays for PPO (1.2x to 1.4x per iteration,
  after 7 s of compiling cold, under 1 s from Inductor's on-disk cache); for DDPG, TD3 and
  SAC it gives 0.75x to 1.25x, after 9 s to 13 s cold.

Build a learner after the agent's state is final (``restore``/``warm_start``): it turns the
optimizers to fused mode then (a later ``load_state_dict`` of an optimizer only turns it back
to the slower kernel, with the same results).
"""

from __future__ import annotations

import dataclasses
import types
import warnings
from typing import Callable

import torch
import torch.nn.functional as F
from tensordict import TensorDict
from tensordict.nn import NormalParamExtractor
from torch import Tensor, nn
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.data.replay_buffers.samplers import RandomSampler
from torchrl.modules import MLP, TanhModule
from torchrl.modules.distributions import TanhNormal
from torchrl.objectives.common import AUTO_LOSS_MASK_KEYS
from torchrl.objectives.sac import compute_rsample_log_prob

from quad_mj.rl.agents import normal_log_prob, tanh_map
from quad_mj.rl.config_keys import reads_config
from quad_mj.rl.normalization import ObservationNorm, normalize
from quad_mj.rl.torchrl_private import (foreach_lerp_, fused_adam_, optimizer_step_hooks, ppo_entropy, ppo_entropy_coeff_map, sampler_generator,
                                        soft_update_pairs, tensor_storage_data, transform_cache_size,
                                        value_estimator_if_made)

__all__ = ["OffPolicyLearner", "PPOLearner", "UnsupportedLoss", "learner_options"]

_FUNCTIONAL_ACTIVATIONS = {nn.ReLU: torch.relu, nn.Tanh: torch.tanh, nn.ELU: F.elu, nn.SiLU: F.silu}
OFF_POLICY_KEYS = ("observation", "action", ("next", "observation"), ("next", "reward"),
                   ("next", "terminated"), ("next", "done"))
"""What the off-policy losses read of a replay batch (the native losses do not read ``done``:
TorchRL's TD(0) targets bootstrap on ``terminated``)."""


class UnsupportedLoss(NotImplementedError):
    """The loss module holds something the native path does not reimplement."""


# ---- options ---------------------------------------------------------------------------------

@dataclasses.dataclass
class LearnerOptions:
    """How a learner runs (``optim.learner``, ``optim.compile``, ``optim.fused_adam``).

    ``learner``: ``"native"`` | ``"torchrl"`` | ``"auto"`` (native where supported).
    ``compile``: False | True | an Inductor mode | a backend name.
    ``fused_adam``: use the fused Adam kernel (same algorithm).
    ``foreach_targets``: one foreach lerp for the target networks (else TorchRL's SoftUpdate).
    ``batched_sampling``: ``sample_and_update`` gathers all batches at once from the storage
    (else one ``buffer.sample()`` per update).
    ``direct_adam``: the off-policy learners' gradients by ``torch.autograd.grad`` into
    :class:`DirectAdam` (else ``zero_grad``, ``backward`` and each optimizer's ``step``).
    ``autocast``: None, or ``"bf16"``: the native learners' networks compute their hidden
    layers' matrix products in bfloat16 (``torch.autocast``), their output layers and everything
    after them (values, log-probabilities, targets, losses) in float32; the weights, gradients
    and optimizer states stay float32 (:class:`_MLP`).
    """

    learner: str = "auto"
    compile: bool | str = False
    fused_adam: bool = True
    foreach_targets: bool = True
    batched_sampling: bool = True
    direct_adam: bool = True
    autocast: str | None = None


AUTOCAST = {"bf16": torch.bfloat16}
"""``optim.autocast`` values -> the dtype of the hidden layers' matrix products."""


@reads_config
def learner_options(cfg, **overrides) -> LearnerOptions:
    o = cfg.optim
    autocast = o.autocast
    opts = LearnerOptions(learner=str(o.learner), compile=o.compile, fused_adam=bool(o.fused_adam),
                          autocast=None if autocast in (None, False) else str(autocast))
    opts = dataclasses.replace(opts, **overrides)
    if opts.learner not in ("native", "torchrl", "auto"):
        raise ValueError(f"config: optim.learner must be native, torchrl or auto, got {opts.learner!r}")
    if opts.autocast is not None and opts.autocast not in AUTOCAST:
        raise ValueError(f"config: optim.autocast must be null or one of {', '.join(AUTOCAST)}, got {opts.autocast!r}")
    if opts.autocast is not None and opts.learner == "torchrl":
        raise ValueError("config: optim.autocast needs the native learner (optim.learner=auto or native); "
                         "the TorchRL loss modules run in float32")
    return opts


def _set_autocast(nets, autocast: str | None) -> None:
    """``optim.autocast`` on the native networks (:class:`_MLP`, or actors holding one)."""
    dtype = AUTOCAST[autocast] if autocast is not None else None
    for net in nets:
        getattr(net, "mlp", net).lower = dtype


def _require_native_for_autocast(native: bool, opts: LearnerOptions) -> None:
    if opts.autocast is not None and not native:
        raise ValueError(f"config: optim.autocast={opts.autocast} needs the native learner, and this loss module "
                         "falls back to TorchRL's (see the warning above); set optim.autocast=null")


def _fallback_warning(err: Exception) -> None:
    warnings.warn(f"quad_mj.rl.updates: the native loss does not cover this loss module ({err}); "
                  "updates call the TorchRL loss module (optim.learner=torchrl)", stacklevel=3)


def _own_code(fn: Callable) -> Callable:
    """``fn`` (a bound method) with a code object of its own. Dynamo keeps one cache (and one
    recompile limit, 8) per code object: without this, every learner in a process would share
    the compiled graphs and guards of ``_native_losses``, and a few learners would exhaust the
    limit and silently run eagerly."""
    func = fn.__func__
    code = func.__code__.replace(co_name=f"{func.__name__}_{id(fn.__self__):x}")
    own = types.FunctionType(code, func.__globals__, code.co_name, func.__defaults__, func.__closure__)
    own.__kwdefaults__ = func.__kwdefaults__
    return types.MethodType(own, fn.__self__)


def _compiled(fn: Callable, spec) -> Callable:
    """``fn`` under ``torch.compile`` as ``optim.compile`` says (False: ``fn`` itself)."""
    if spec is None or spec is False or (isinstance(spec, str) and spec.lower() in ("false", "none", "off", "")):
        return fn
    fn = _own_code(fn)
    if spec is True or (isinstance(spec, str) and spec.lower() in ("true", "on", "default")):
        return torch.compile(fn, dynamic=False)
    spec = str(spec)
    if spec in ("eager", "aot_eager", "inductor"):
        return torch.compile(fn, backend=spec, dynamic=False)
    return torch.compile(fn, mode=spec, dynamic=False)


def _use_fused_adam(optimizers) -> None:
    for opt in optimizers:
        if not isinstance(opt, torch.optim.Adam):
            continue
        if not all(p.device.type == "cpu" or p.is_cuda for g in opt.param_groups for p in g["params"]):
            continue
        opt.defaults["fused"], opt.defaults["foreach"] = True, None
        for group in opt.param_groups:
            group["fused"], group["foreach"] = True, None


def _params_of(optimizer) -> list[Tensor]:
    return [p for g in optimizer.param_groups for p in g["params"]]


def _laid_out(grad: Tensor, param: Tensor) -> Tensor:
    """``grad`` in ``param``'s memory layout, as AccumulateGrad writes ``.grad``: a transposed
    matmul's gradient comes back from ``torch.autograd.grad`` transposed, and the fused Adam
    kernel reads memory in order."""
    return grad if grad.stride() == param.stride() else torch.empty_like(param).copy_(grad)


class DirectAdam:
    """``opt.step()`` of fused-mode ``torch.optim.Adam`` optimizers, given the gradients, as the
    kernel calls the step ends in: one ``add_`` of each optimizer's step counts, then one
    ``torch._fused_adam_`` over every parameter whose optimizers share their hyperparameters.

    It is the algorithm of :func:`torch.optim.adam._fused_adam`, on the optimizers' own state
    (``exp_avg``, ``exp_avg_sq``, ``step``: a checkpoint saves and loads it as before), without
    the per-step Python of ``Optimizer.step`` (hooks, grouping by device and dtype, the state
    checks): about 100 µs of a 3-5 ms update of 64x64 networks per optimizer, and the
    ``zero_grad`` before it (the gradients come from ``torch.autograd.grad``, no ``.grad`` is
    written). The parameters, their moments and step counts end bit-equal to ``opt.step()``'s
    (tests/test_updates.py). :meth:`covers` says which optimizers it can take: one param group,
    fused, no amsgrad, maximize, capturable or differentiable, a float learning rate. A parameter
    without state yet (the first step) goes through ``opt.step()`` itself, which creates it."""

    def __init__(self, optimizers):
        if not all(self.covers(o) for o in optimizers):
            raise ValueError("DirectAdam: an optimizer it does not cover (see DirectAdam.covers)")
        self._counts: dict[int, tuple[Tensor, list[Tensor]]] = {}

    def _step_counts(self, opt, states: list[dict]) -> Tensor:
        """The step counts of ``opt``'s parameters (their ``states``) as views of one tensor,
        which the states then hold, so that one ``add_`` counts the step of all of them
        (PyTorch's ``_foreach_add_`` on CPU adds to each 0-d count in turn). A checkpoint saves
        the same counts; a state loaded since (new tensors) is joined up again."""
        counts = [st["step"] for st in states]
        joined = self._counts.get(id(opt))
        if joined is None or len(joined[1]) != len(counts) or any(a is not b for a, b in zip(counts, joined[1])):
            whole = torch.stack(counts)
            joined = (whole, list(whole.unbind(0)))
            self._counts[id(opt)] = joined
            for st, view in zip(states, joined[1]):
                st["step"] = view
        return joined[0]

    @staticmethod
    def covers(opt) -> bool:
        if type(opt) is not torch.optim.Adam or len(opt.param_groups) != 1:
            return False
        g = opt.param_groups[0]
        return (bool(g.get("fused")) and not g["amsgrad"] and not g["maximize"] and not g["capturable"]
                and not g["differentiable"] and not g.get("decoupled_weight_decay", False)
                and isinstance(g["lr"], float) and not optimizer_step_hooks(opt)
                and all(p.device.type == "cpu" and p.dtype == torch.float32 for p in g["params"]))

    def step(self, updates) -> None:
        """One Adam step of each ``(optimizer, parameters, gradients)`` in ``updates``. An
        optimizer whose state is not made yet (its first step) or with a None gradient (a
        parameter the loss did not reach) steps through ``opt.step()`` on those gradients."""
        calls: dict[tuple, tuple[list[Tensor], ...]] = {}
        for opt, params, grads in updates:
            grads = [None if g is None else _laid_out(g, p) for p, g in zip(params, grads)]
            states = [opt.state.get(p) for p in params]
            if any(st is None for st in states) or any(g is None for g in grads):
                for p, g in zip(params, grads):
                    p.grad = g
                opt.step()
                for p in params:
                    p.grad = None
                continue
            group = opt.param_groups[0]
            beta1, beta2 = group["betas"]
            self._step_counts(opt, states).add_(1)
            ps, gs, m1, m2, steps = calls.setdefault(
                (group["lr"], beta1, beta2, group["weight_decay"], group["eps"]), ([], [], [], [], []))
            ps += params
            gs += grads
            m1 += [st["exp_avg"] for st in states]
            m2 += [st["exp_avg_sq"] for st in states]
            steps += [st["step"] for st in states]
        for (lr, beta1, beta2, weight_decay, eps), (params, grads, exp_avgs, exp_avg_sqs, steps) in calls.items():
            fused_adam_(params, grads, exp_avgs, exp_avg_sqs, steps, lr=lr, beta1=beta1, beta2=beta2,
                        weight_decay=weight_decay, eps=eps)


class _TargetLerp:
    """``SoftUpdate.step()`` as one foreach lerp (:func:`~quad_mj.rl.torchrl_private.foreach_lerp_`)
    over the same tensors (:func:`~quad_mj.rl.torchrl_private.soft_update_pairs`)."""

    def __init__(self, updater):
        self.src, self.dst = soft_update_pairs(updater)
        self.weight = 1.0 - updater.eps

    def step(self) -> None:
        foreach_lerp_(self.dst, self.src, self.weight)


# ---- the networks of a loss module, as tensors ------------------------------------------------

class _MLP:
    """An MLP of a TorchRL module as its tensors, the very tensors of the loss module's
    ``*_params`` (so the optimizers' in-place steps are seen): (weight, bias) per Linear, the
    LayerNorms after hidden layers (``network.critic_layer_norm``) and an
    :class:`~quad_mj.rl.normalization.ObservationNorm` in front (``network.observation_norm``).
    ``stacked``: the parameters carry a leading ensemble dimension (twin critics); ``forward``
    then evaluates all members at once with batched matmuls. ``lower``: None, or the dtype
    (bfloat16) in which the hidden layers' matrix products run under ``torch.autocast``
    (``optim.autocast``); LayerNorms and the output layer take their inputs in float32."""

    def __init__(self, module: nn.Module, params, detach: bool = False):
        found = [(name, m) for name, m in module.named_modules() if isinstance(m, MLP)]
        if len(found) != 1:
            raise UnsupportedLoss(f"expected one torchrl MLP in {type(module).__name__}, found {len(found)}")
        prefix, mlp = found[0]
        flat = params.flatten_keys(".")

        def get(name):
            t = flat.get(f"{prefix}.{name}" if prefix else name)
            return None if t is None else (t.detach() if detach else t)

        self.norm = None
        norms = [(name, m) for name, m in module.named_modules() if isinstance(m, ObservationNorm)]
        if len(norms) > 1:
            raise UnsupportedLoss("more than one ObservationNorm in a network")
        if norms:
            name, m = norms[0]
            loc, scale = flat.get(f"{name}.{m.key}_loc"), flat.get(f"{name}.{m.key}_scale")
            if loc is None or scale is None:
                raise UnsupportedLoss("ObservationNorm statistics not among the loss module's parameters")
            self.norm = (loc.detach(), scale.detach(), m.clip)
        children = list(mlp.children())
        self.layers, self.layer_norms, self.act = [], {}, None
        for i, child in enumerate(children):
            if isinstance(child, nn.Linear):
                w, b = get(f"{i}.weight"), get(f"{i}.bias")
                if b is None:
                    raise UnsupportedLoss("MLP layers without bias")
                self.layers.append((w, b))
            elif isinstance(child, nn.LayerNorm) and self.layers and len(child.normalized_shape) == 1 \
                    and child.elementwise_affine and child.bias is not None:
                self.layer_norms[len(self.layers) - 1] = (get(f"{i}.weight"), get(f"{i}.bias"), child.eps)
            elif _FUNCTIONAL_ACTIVATIONS.get(type(child)) is not None \
                    and self.act in (None, _FUNCTIONAL_ACTIVATIONS[type(child)]):
                if i == len(children) - 1:
                    raise UnsupportedLoss("MLP with an activation after its last layer")
                self.act = _FUNCTIONAL_ACTIVATIONS[type(child)]
            else:
                raise UnsupportedLoss(f"MLP layer {type(child).__name__}")
        if not self.layers or not isinstance(children[-1], nn.Linear):
            raise UnsupportedLoss("MLP must end with a Linear layer")
        self.act = self.act or (lambda x: x)
        self.stacked = self.layers[0][0].dim() == 3
        self.lower = None

    def member(self, i: int, detach: bool = False) -> "_MLP":
        """Ensemble member ``i`` of a stacked MLP (views of the same storage)."""
        def pick(t):
            return t[i].detach() if detach else t[i]
        out = object.__new__(_MLP)
        out.layers = [(pick(w), pick(b)) for w, b in self.layers]
        out.layer_norms = {j: (pick(w), pick(b), eps) for j, (w, b, eps) in self.layer_norms.items()}
        out.norm = None if self.norm is None else (self.norm[0][i], self.norm[1][i], self.norm[2])
        out.act, out.stacked, out.lower = self.act, False, self.lower
        return out

    def __call__(self, x: Tensor) -> Tensor:
        if self.lower is None:
            return self._forward(x, 0, len(self.layers))
        with torch.autocast("cpu", dtype=self.lower):
            x = self._forward(x, 0, len(self.layers) - 1)
        return self._forward(x.float(), len(self.layers) - 1, len(self.layers))

    def _forward(self, x: Tensor, start: int, stop: int) -> Tensor:
        """Layers ``start`` to ``stop - 1`` (the input normalization before layer 0, each
        hidden layer's LayerNorm and activation after it)."""
        last = len(self.layers) - 1
        if self.stacked:            # x: [B, in] (shared by all members) or [K, B, in]
            k = self.layers[0][0].shape[0]
            if start == 0 and self.norm is not None:
                loc, scale, clip = self.norm
                x = normalize(x, loc.unsqueeze(-2), scale.unsqueeze(-2), clip)
            if x.dim() == 2:
                x = x.expand(k, *x.shape)
            for i in range(start, stop):
                w, b = self.layers[i]
                x = torch.baddbmm(b.unsqueeze(-2), x, w.transpose(-1, -2))
                if i in self.layer_norms:
                    g, beta, eps = self.layer_norms[i]
                    x = F.layer_norm(x.float(), x.shape[-1:], eps=eps) * g.unsqueeze(-2) + beta.unsqueeze(-2)
                if i < last:
                    x = self.act(x)
            return x
        if start == 0 and self.norm is not None:
            x = normalize(x, *self.norm)
        for i in range(start, stop):
            w, b = self.layers[i]
            x = F.linear(x, w, b)
            if i in self.layer_norms:
                g, beta, eps = self.layer_norms[i]
                x = F.layer_norm(x.float(), x.shape[-1:], g, beta, eps)   # float32 under optim.autocast too
            if i < last:
                x = self.act(x)
        return x


def _tanh_bounds(actor: nn.Module, params):
    """(low, high, clamp) of the TanhModule of a deterministic actor, from the loss's params."""
    found = [(name, m) for name, m in actor.named_modules() if isinstance(m, TanhModule)]
    if len(found) != 1 or len(found[0][1].out_keys) != 1:
        raise UnsupportedLoss("deterministic actor without exactly one TanhModule")
    name, mod = found[0]
    key = mod.out_keys[0] if isinstance(mod.out_keys[0], str) else "_".join(mod.out_keys[0])
    flat = params.flatten_keys(".")
    low, high = flat.get(f"{name}.{key}_low"), flat.get(f"{name}.{key}_high")
    if low is None or high is None:
        low, high = getattr(mod, f"{key}_low"), getattr(mod, f"{key}_high")
    return low.detach(), high.detach(), bool(mod.clamp)


class _DeterministicActor:
    """MLP -> TanhModule, as TorchRL's ``TanhModule.forward`` maps it."""

    def __init__(self, actor: nn.Module, params, detach: bool = False):
        self.mlp = _MLP(actor, params, detach)
        self.low, self.high, self.clamp = _tanh_bounds(actor, params)

    def __call__(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        param = self.mlp(obs)
        return param, tanh_map(param, self.low, self.high, self.clamp)


class _StochasticActor:
    """MLP -> NormalParamExtractor -> the actor's distribution (TorchRL's TanhNormal).

    For TorchRL's ``TanhNormal`` (``tanh_loc=False``, one event dimension), sampling and
    scoring run its own steps (``rsample_and_log_prob``, ``TransformedDistribution.log_prob``)
    on its own transform objects, built once, without a distribution object per call; any
    other distribution is built and used as TorchRL does."""

    def __init__(self, actor: nn.Module, params):
        self.mlp = _MLP(actor, params)
        extractors = [m for m in actor.modules() if isinstance(m, NormalParamExtractor)]
        dists = [m for m in actor.modules() if hasattr(m, "distribution_class")]
        if len(extractors) != 1 or len(dists) != 1:
            raise UnsupportedLoss("stochastic actor must be MLP -> NormalParamExtractor -> distribution")
        self.extract = extractors[0]
        if list(dists[0].in_keys) != ["loc", "scale"]:
            raise UnsupportedLoss(f"distribution inputs {dists[0].in_keys}")
        self.dist_class = dists[0].distribution_class
        self.dist_kwargs = dict(dists[0].distribution_kwargs)
        self.transform = self._tanh_normal_transform()

    def _tanh_normal_transform(self):
        if self.dist_class is not TanhNormal or set(self.dist_kwargs) - {"low", "high"}:
            return None
        low = torch.as_tensor(self.dist_kwargs.get("low", -1.0))
        d = TanhNormal(torch.zeros(low.shape or (1,)), torch.ones(low.shape or (1,)), **self.dist_kwargs)
        # one event dimension (TanhNormal's event_dims = 1: log-probabilities sum the last axis)
        if d.tanh_loc or len(d.transforms) != 1 or len(d.event_shape) != 1 or transform_cache_size(d.transforms[0]):
            return None
        return d.transforms[0]

    def params(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        return self.extract(self.mlp(obs))

    def dist(self, obs: Tensor):
        loc, scale = self.params(obs)
        return self.dist_class(loc=loc, scale=scale, **self.dist_kwargs)

    def rsample_and_log_prob(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        """A reparameterised action and its log-probability (SAC: ``compute_rsample_log_prob``)."""
        if self.transform is None:
            return compute_rsample_log_prob(self.dist(obs))
        loc, scale = self.params(obs)
        eps = torch.empty(loc.shape, dtype=loc.dtype, device=loc.device).normal_()     # Normal.rsample's draw
        preimage = loc + eps * scale
        sample = self.transform(preimage)
        log_prob = normal_log_prob(preimage, loc, scale).sum(-1) \
            - self.transform.log_abs_det_jacobian(preimage, sample).sum(-1)
        return sample, log_prob

    def score_parts(self, action: Tensor):
        """What ``dist.log_prob(action)`` computes before it reads the distribution's
        parameters: the pre-image of ``action`` and minus its log-Jacobian (``None`` when the
        distribution is not TorchRL's TanhNormal)."""
        if self.transform is None:
            return None
        t = self.transform
        x = t.inv(action)
        return x, 0.0 - t.log_abs_det_jacobian(x, action).sum(-1)

    def log_prob(self, obs: Tensor, preimage: Tensor, neg_log_jacobian: Tensor) -> Tensor:
        loc, scale = self.params(obs)
        return neg_log_jacobian + normal_log_prob(preimage, loc, scale).sum(-1)


@reads_config
def n_steps_of(cfg) -> int:
    """``optim.n_steps`` (1: TD(0) targets), checked."""
    n = cfg.optim.n_steps
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise ValueError(f"config: optim.n_steps must be an integer >= 1 (1 = one-step targets), got {n!r}")
    return n


def _td0(reward: Tensor, terminated: Tensor, next_value: Tensor, gamma: Tensor) -> Tensor:
    """``torchrl.objectives.value.functional.td0_return_estimate``, term for term."""
    return reward + gamma * (~terminated).int() * next_value


def _loss_mask_keys(loss) -> tuple:
    """The entries TorchRL's loss reduction masks with: ``loss.loss_mask_key`` (``"auto"``:
    the validity masks TorchRL writes, ``AUTO_LOSS_MASK_KEYS``; None: none)."""
    key = loss.loss_mask_key
    if key is None:
        return ()
    if isinstance(key, str) and key == "auto":
        return AUTO_LOSS_MASK_KEYS
    return (key,)


def _no_masks(loss, td) -> None:
    for key in _loss_mask_keys(loss):
        if td.get(key, None) is not None:
            raise UnsupportedLoss(f"the batch holds a loss mask {key!r}")


# ---- off-policy -------------------------------------------------------------------------------

class OffPolicyLearner:
    """DDPG, TD3 and SAC gradient updates on an agent from :func:`quad_mj.rl.agents.make_agent`.

    ``update(batch)`` is one update on a replay batch (a TensorDict with ``observation``,
    ``action``, ``("next", "observation" | "reward" | "terminated" | "done")``), the same as the
    former ``off_policy_update(agent, batch, cfg, self.num_updates)``.
    ``sample_and_update(buffer, n)`` does ``n`` of them on batches of ``optim.batch_size``
    sampled from ``buffer``. ``stats()`` gives the losses of the last update as floats (computed
    when called). ``num_updates`` counts updates (TD3's policy delay follows it); start it at
    the trainer's counter (``start_update``).
    """

    @reads_config
    def __init__(self, agent, cfg, *, start_update: int = 0, **options):
        if agent.algo not in ("ddpg", "td3", "sac"):
            raise ValueError(f"OffPolicyLearner is for ddpg, td3 and sac, not {agent.algo!r}")
        self.agent, self.algo, self.loss_module = agent, agent.algo, agent.loss
        self.opts = learner_options(cfg, **options)
        self.batch_size = int(cfg.optim.batch_size)
        self.max_grad_norm = cfg.optim.max_grad_norm
        self.policy_delay = int(cfg.algo.policy_delay) if self.algo == "td3" else 1
        self.l2 = float(cfg.optim.actor_preactivation_l2 or 0.0) if self.algo != "sac" else 0.0
        self.num_updates = int(start_update)
        self._last: dict[str, Tensor] = {}
        self.n_steps = n_steps_of(cfg)
        critic = agent.loss.value_network if self.algo == "ddpg" else agent.loss.qvalue_network
        self.critic_key = critic.in_keys[0]           # "observation", or "state" (asymmetric critic)
        if list(critic.in_keys) != [self.critic_key, "action"] or self.critic_key not in ("observation", "state"):
            raise ValueError(f"OffPolicyLearner: critic inputs {list(critic.in_keys)}: expected [observation|state, action]")
        self.keys = list(OFF_POLICY_KEYS)
        if self.critic_key != "observation":
            self.keys += [self.critic_key, ("next", self.critic_key)]
        if self.n_steps > 1:
            self.keys.append("steps_to_next_obs")

        opt = agent.optimizers
        self._optimizers = list(opt.values())
        self._param_lists = {k: [p for p in _params_of(o) if p.requires_grad] for k, o in opt.items()}
        if self.opts.fused_adam:
            _use_fused_adam(self._optimizers)
        self._target = _TargetLerp(agent.target_updater) if self.opts.foreach_targets else agent.target_updater
        # the gradients by torch.autograd.grad straight into DirectAdam (no zero_grad, no .grad),
        # where it covers the optimizers and no gradient clipping reads .grad
        self._direct = DirectAdam(self._optimizers) if self.opts.direct_adam and not self.max_grad_norm \
            and all(DirectAdam.covers(o) for o in self._optimizers) else None

        self.native = False
        if self.opts.learner in ("native", "auto"):
            try:
                self._build_native()
                self.native = True
            except UnsupportedLoss as err:
                if self.opts.learner == "native":
                    raise
                _fallback_warning(err)
        _require_native_for_autocast(self.native, self.opts)
        if self.native:
            _set_autocast([getattr(self, n) for n in ("actor", "actor_target", "q", "q_detached", "q1_detached",
                                                      "q_target") if hasattr(self, n)], self.opts.autocast)
        self.noise_scale = 1.0
        if self.algo == "td3" and cfg.algo.policy_noise_relative:
            if not self.native:
                raise ValueError("algo.policy_noise_relative=true needs the native learner (optim.learner=auto or "
                                 "native): TorchRL's TD3Loss takes one noise scale for every action entry")
            self.noise_scale = (self.max_action - self.min_action) / 2      # the actor's half-range per entry
        if not self.native and self.algo == "td3" and self.critic_key != "observation":
            raise ValueError("network.asymmetric_critic with algo=td3 needs the native learner (optim.learner=auto "
                             "or native): TorchRL's TD3Loss feeds its critics only the keys its actor reads, so "
                             "the critics would never see the privileged state")
        self._losses = _compiled(self._native_losses if self.native else self._torchrl_losses, self.opts.compile)

    # -- native losses --
    def _build_native(self) -> None:
        L = self.loss_module
        if list(L.actor_network.in_keys) != ["observation"]:
            raise UnsupportedLoss(f"actor inputs {list(L.actor_network.in_keys)}")
        if value_estimator_if_made(L) is None or type(L.value_estimator).__name__ != "TD0Estimator":
            raise UnsupportedLoss("value estimator other than TD(0)")
        if L.value_estimator.average_rewards or L.loss_function != "l2" or L.reduction != "mean":
            raise UnsupportedLoss("reward averaging, a loss other than l2 or a reduction other than mean")
        self.gamma = L.value_estimator.gamma
        if self.algo == "sac":
            # SAC v2 (no state-value network: SACLoss(value_network=None) sets value_network_params to None)
            if L.value_network_params is not None or L.num_qvalue_nets != 2 or L.skip_done_states or L.delay_actor \
                    or L.min_log_alpha is not None or L.max_log_alpha is not None:
                raise UnsupportedLoss("SAC variant other than v2 with twin critics")
            self.actor = _StochasticActor(L.actor_network, L.actor_network_params)
            self.q = _MLP(L.qvalue_network, L.qvalue_network_params)
            self.q_detached = _MLP(L.qvalue_network, L.qvalue_network_params, detach=True)
            self.q_target = _MLP(L.qvalue_network, L.target_qvalue_network_params)
            self.log_alpha = L.log_alpha
            self.target_entropy = L.target_entropy
        else:
            self.actor = _DeterministicActor(L.actor_network, L.actor_network_params)
            self.actor_target = _DeterministicActor(L.actor_network, L.target_actor_network_params)
            if self.algo == "td3":
                if L.num_qvalue_nets != 2:
                    raise UnsupportedLoss("TD3 with other than two critics")
                self.q = _MLP(L.qvalue_network, L.qvalue_network_params)
                self.q1_detached = self.q.member(0, detach=True)
                self.q_target = _MLP(L.qvalue_network, L.target_qvalue_network_params)
                self.policy_noise, self.noise_clip = float(L.policy_noise), float(L.noise_clip)
                self.min_action, self.max_action = L.min_action, L.max_action
            else:
                self.q = _MLP(L.value_network, L.value_network_params)
                self.q_detached = _MLP(L.value_network, L.value_network_params, detach=True)
                self.q_target = _MLP(L.value_network, L.target_value_network_params)
        for net in [self.q, self.q_target]:
            if net.stacked != (self.algo != "ddpg"):
                raise UnsupportedLoss("critic parameters not stacked as expected")

    def _native_losses(self, obs, act, rew, nobs, term, done, cobs, ncobs, steps,
                       update_actor: bool) -> dict[str, Tensor]:
        """``cobs``/``ncobs``: what the critics see now and next (the observation, or the
        privileged state); ``steps``: the n of each n-step transition (None: one step)."""
        gamma = self.gamma if steps is None else self.gamma ** steps
        if self.algo == "sac":
            return self._sac_losses(obs, act, rew, nobs, term, cobs, ncobs, gamma)
        out = {}
        with torch.no_grad():
            if self.algo == "td3":      # TD3Loss.value_loss: the smoothing noise, then the target
                noise = (torch.randn_like(act) * self.policy_noise).clamp(-self.noise_clip, self.noise_clip)
                noise = noise * self.noise_scale      # algo.policy_noise_relative: in units of the actor's range
                next_action = (self.actor_target(nobs)[1] + noise).clamp(self.min_action, self.max_action)
                next_value = self.q_target(torch.cat([ncobs, next_action], -1)).squeeze(-1).min(0)[0].unsqueeze(-1)
            else:
                next_value = self.q_target(torch.cat([ncobs, self.actor_target(nobs)[1]], -1))
            target = _td0(rew, term, next_value, gamma).squeeze(-1)
        pred = self.q(torch.cat([cobs, act], -1)).squeeze(-1)
        if self.algo == "td3":
            out["loss_qvalue"] = F.mse_loss(pred, target.expand_as(pred), reduction="none").sum(0).mean()
        else:
            out["loss_value"] = F.mse_loss(pred, target, reduction="none").mean()
        if update_actor:
            param, action = self.actor(obs)
            critic = self.q1_detached if self.algo == "td3" else self.q_detached
            loss_actor = (-critic(torch.cat([cobs, action], -1)).squeeze(-1)).mean()
            if self.l2:
                loss_actor = loss_actor + self.l2 * param.pow(2).mean()
            out["loss_actor"] = loss_actor
        return out

    def _sac_losses(self, obs, act, rew, nobs, term, cobs, ncobs, gamma) -> dict[str, Tensor]:
        with torch.no_grad():
            alpha = self.log_alpha.exp()
            # SACLoss._compute_target_v2 (first random draw)
            next_action, next_log_prob = self.actor.rsample_and_log_prob(nobs)
            next_q = self.q_target(torch.cat([ncobs, next_action], -1))
            next_value = (next_q - alpha * next_log_prob.unsqueeze(-1)).min(0)[0]
            target = _td0(rew, term, next_value, gamma).squeeze(-1)
        pred = self.q(torch.cat([cobs, act], -1)).squeeze(-1)
        loss_qvalue = F.mse_loss(pred, target.expand_as(pred), reduction="none").sum(0).mean()
        # SACLoss.actor_loss (second random draw)
        action, log_prob = self.actor.rsample_and_log_prob(obs)
        min_q = self.q_detached(torch.cat([cobs, action], -1)).min(0)[0].squeeze(-1)
        loss_actor = (alpha * log_prob - min_q).mean()
        loss_alpha = (-self.log_alpha * (log_prob.detach() + self.target_entropy)).mean()
        return {"loss_actor": loss_actor, "loss_qvalue": loss_qvalue, "loss_alpha": loss_alpha}

    # -- TorchRL losses --
    def _torchrl_losses(self, obs, act, rew, nobs, term, done, cobs, ncobs, steps,
                        update_actor: bool) -> dict[str, Tensor]:
        nxt = {"observation": nobs, "reward": rew, "terminated": term, "done": done}
        root = {"observation": obs, "action": act}
        if self.critic_key != "observation":
            root[self.critic_key], nxt[self.critic_key] = cobs, ncobs
        if steps is not None:
            root["steps_to_next_obs"] = steps
        td = TensorDict({**root, "next": TensorDict(nxt, batch_size=obs.shape[:1])}, batch_size=obs.shape[:1])
        losses = self.loss_module(td)
        out = {k: losses[k] for k in losses.keys() if isinstance(k, str) and k.startswith("loss")}
        if self.algo != "sac" and update_actor and self.l2:
            param = self.agent.actor(td.select("observation").clone())["param"]
            out["loss_actor"] = out["loss_actor"] + self.l2 * param.pow(2).mean()
        return out

    # -- one update --
    def _step(self, obs, act, nobs, rew, term, done, *extra) -> None:
        """One update; ``extra``: the critic's input now and next (asymmetric critic), then the
        n-step counts (``optim.n_steps`` > 1), as :attr:`keys` lists them."""
        extra = list(extra)
        cobs, ncobs = (extra.pop(0), extra.pop(0)) if self.critic_key != "observation" else (obs, nobs)
        steps = extra.pop(0) if self.n_steps > 1 else None
        update_actor = self.algo != "td3" or self.num_updates % self.policy_delay == 0
        losses = self._losses(obs, act, rew, nobs, term, done, cobs, ncobs, steps, update_actor)
        # the losses summed and the optimizers due: SAC all three at every update; DDPG and TD3 the
        # critic, and the actor (with the targets) when it updates
        if self.algo == "sac":
            total, due = losses["loss_actor"] + losses["loss_qvalue"] + losses["loss_alpha"], list(self.agent.optimizers)
        else:
            critic_loss = losses["loss_qvalue" if self.algo == "td3" else "loss_value"]
            total = critic_loss + losses["loss_actor"] if update_actor else critic_loss
            due = ["critic", "actor"] if update_actor else ["critic"]
        if self._direct is not None:
            params = [p for k in due for p in self._param_lists[k]]
            grads = iter(torch.autograd.grad(total, params, allow_unused=True))
            self._direct.step([(self.agent.optimizers[k], self._param_lists[k],
                                [next(grads) for _ in self._param_lists[k]]) for k in due])
        else:
            for o in self._optimizers:
                o.zero_grad(set_to_none=True)
            total.backward()
            if self.max_grad_norm:
                for k in due:
                    torch.nn.utils.clip_grad_norm_(self._param_lists[k], self.max_grad_norm)
            for k in due:
                self.agent.optimizers[k].step()
        if self.algo == "sac" or update_actor:
            self._target.step()
        self._last.update({k: v.detach() for k, v in losses.items()})
        self.num_updates += 1

    def update(self, batch) -> None:
        """One gradient update on ``batch`` (a TensorDict of ``optim.batch_size`` transitions)."""
        self._step(*(batch.get(k) for k in self.keys))

    def sample_and_update(self, buffer, n_updates: int) -> None:
        """``n_updates`` updates, each on ``optim.batch_size`` transitions drawn uniformly with
        replacement from ``buffer`` (all batches are drawn before the first update)."""
        if n_updates <= 0:
            return
        if not self.opts.batched_sampling:
            for _ in range(n_updates):
                self.update(buffer.sample())
            return
        tensors = _sample_tensors(buffer, n_updates * self.batch_size, self.keys)
        chunks = [t.split(self.batch_size) for t in tensors]
        for i in range(n_updates):
            self._step(*(c[i] for c in chunks))

    def stats(self) -> dict[str, float]:
        """The losses of the last update (TD3: its last actor loss is the last one computed)."""
        return {k: float(v.detach().mean()) for k, v in self._last.items()}


def _sample_tensors(buffer, n: int, keys) -> list[Tensor]:
    """``n`` transitions drawn uniformly with replacement from ``buffer``, as one tensor per key.

    A plain ``ReplayBuffer(LazyTensorStorage)`` with its default sampler is read straight from
    its storage (one ``randint``, one gather per key, as ``RandomSampler`` + ``storage.get``
    would, for the keys asked for only); any other buffer through ``buffer.sample(n)``."""
    storage = buffer.storage
    data = tensor_storage_data(storage) if type(storage) is LazyTensorStorage else None
    plain = (type(buffer) is ReplayBuffer and data is not None
             and type(buffer.sampler) is RandomSampler and (buffer.transform is None or len(buffer.transform) == 0)
             and storage.ndim == 1)
    if plain:
        size = len(storage)
        index = torch.randint(0, size, (n,), generator=sampler_generator(buffer.sampler))
        return [data.get(k)[index] for k in keys]
    batch = buffer.sample(n)
    return [batch.get(k) for k in keys]


# ---- PPO --------------------------------------------------------------------------------------

class PPOLearner:
    """One PPO iteration (the former ``ppo_update``): GAE (TorchRL's estimator, unchanged) on the
    collected batch ``[drones, time]``, then ``algo.epochs`` passes over it in minibatches of
    ``algo.minibatch_size`` (one ``randperm`` per epoch, as today), one Adam step each.
    ``update(data)`` returns the losses of the last minibatch as floats (today's keys);
    ``stats()`` returns them again (empty before the first update)."""

    @reads_config
    def __init__(self, agent, cfg, **options):
        if agent.algo != "ppo":
            raise ValueError(f"PPOLearner is for ppo, not {agent.algo!r}")
        self.agent, self.loss_module = agent, agent.loss
        self.opts = learner_options(cfg, **options)
        self.epochs, self.minibatch = int(cfg.algo.epochs), int(cfg.algo.minibatch_size)
        self.max_grad_norm = cfg.optim.max_grad_norm
        self.optimizer = agent.optimizers["all"]
        self.params = list(agent.loss.parameters())
        if self.opts.fused_adam:
            _use_fused_adam([self.optimizer])
        keys = self.loss_module.tensor_keys
        self.keys = {"action": keys.action, "log_prob": keys.sample_log_prob, "advantage": keys.advantage,
                     "value_target": keys.value_target}
        self.native = False
        if self.opts.learner in ("native", "auto"):
            try:
                self._build_native()
                self.native = True
            except UnsupportedLoss as err:
                if self.opts.learner == "native":
                    raise
                _fallback_warning(err)
        _require_native_for_autocast(self.native, self.opts)
        if self.native:
            _set_autocast([self.actor, self.critic], self.opts.autocast)
        self._losses = _compiled(self._native_losses, self.opts.compile) if self.native else \
            _compiled(self._torchrl_losses, self.opts.compile)
        self._stats: dict[str, float] = {}

    def _build_native(self) -> None:
        L = self.loss_module
        # a symmetric clip_epsilon is the buffer ``clip_epsilon`` (a tuple makes clip_epsilon_low/_high);
        # the critic loss is computed where critic_coeff is a positive number, as ClipPPOLoss does
        if type(L).__name__ != "ClipPPOLoss" or not isinstance(getattr(L, "clip_epsilon", None), Tensor) \
                or L.clip_value or L.delay_actor \
                or L.max_importance_ratio is not None or L.advantage_norm is not None or L.separate_losses \
                or L.normalize_advantage_exclude_dims or ppo_entropy_coeff_map(L) is not None or not L.functional \
                or L.loss_critic_type != "l2" or L.reduction != "mean" \
                or not (L.critic_coeff is not None and L.critic_coeff > 0):
            raise UnsupportedLoss("PPO loss variant")
        if not isinstance(self.keys["action"], str) or not isinstance(self.keys["log_prob"], str):
            raise UnsupportedLoss("composite actions")
        self.actor = _StochasticActor(L.actor_network, L.actor_network_params)
        self.critic = _MLP(L.critic_network, L.critic_network_params)
        in_keys, critic_keys = list(L.actor_network.in_keys), list(L.critic_network.in_keys)
        if len(in_keys) != 1 or len(critic_keys) != 1:
            raise UnsupportedLoss("actor or critic reads more than one input")
        self.obs_key = in_keys[0]
        self.critic_key = None if critic_keys == in_keys else critic_keys[0]   # an asymmetric critic

    def _native_losses(self, obs, action, old_log_prob, advantage, value_target, critic_obs,
                       preimage=None, neg_log_jacobian=None) -> dict[str, Tensor]:
        L = self.loss_module
        if L.normalize_advantage and advantage.numel() > 1:      # torchrl._utils._standardize
            eps = torch.finfo(torch.float).resolution
            advantage = (advantage - advantage.mean()) / advantage.std().clamp_min(eps)
        dist = None
        if preimage is not None and not L.entropy_bonus:
            log_prob = self.actor.log_prob(obs, preimage, neg_log_jacobian)
        else:
            dist = self.actor.dist(obs)
            log_prob = dist.log_prob(action)
        log_weight = (log_prob - old_log_prob).unsqueeze(-1)
        gain1 = log_weight.exp() * advantage
        clip = L.clip_epsilon                                    # ClipPPOLoss: log(1 - eps), log(1 + eps)
        gain2 = log_weight.clamp((-clip).log1p(), clip.log1p()).exp() * advantage
        gain = torch.stack([gain1, gain2], -1).min(dim=-1).values
        out = {"loss_objective": (-gain).mean()}
        if L.entropy_bonus:
            entropy = ppo_entropy(L, dist, advantage.shape[:-1])
            out["loss_entropy"] = (-L.entropy_coeff * entropy).mean()   # one scalar coefficient (checked)
        value = self.critic(obs if critic_obs is None else critic_obs)
        out["loss_critic"] = (L.critic_coeff * F.mse_loss(value_target, value, reduction="none")).mean()
        return out

    def _torchrl_losses(self, td) -> dict[str, Tensor]:
        losses = self.loss_module(td)
        return {k: losses[k] for k in losses.keys() if isinstance(k, str) and k.startswith("loss")}

    def _minibatch_step(self, losses) -> None:
        total = losses["loss_objective"] + losses["loss_critic"]
        if "loss_entropy" in losses:
            total = total + losses["loss_entropy"]
        self.optimizer.zero_grad(set_to_none=True)
        total.backward()
        if self.max_grad_norm:
            torch.nn.utils.clip_grad_norm_(self.params, self.max_grad_norm)
        self.optimizer.step()

    def update(self, data) -> dict[str, float]:
        with torch.no_grad():
            data = self.agent.advantage(data)
        flat = data.reshape(-1)
        n, mb = flat.shape[0], self.minibatch
        last = {}
        native = self.native
        if native:
            try:
                _no_masks(self.loss_module, flat)
            except UnsupportedLoss:
                native = False
        if native:
            k = self.keys
            action = flat.get(k["action"])
            parts = [flat.get(self.obs_key), action, flat.get(k["log_prob"]).reshape(n),
                     flat.get(k["advantage"]), flat.get(k["value_target"])]
            if self.critic_key is not None:
                parts.append(flat.get(self.critic_key))
            with torch.no_grad():      # the stored actions' pre-images and Jacobians: once per batch
                score = self.actor.score_parts(action)
            for _ in range(self.epochs):
                perm = torch.randperm(n)
                shuffled = [p[perm].split(mb) for p in parts]     # contiguous minibatch views
                extra = [x[perm].split(mb) for x in score] if score is not None else []
                for i, tensors in enumerate(zip(*shuffled)):
                    critic_obs = tensors[5] if self.critic_key is not None else None
                    last = self._losses(*tensors[:5], critic_obs, *(e[i] for e in extra))
                    self._minibatch_step(last)
        else:
            keys = {*self.loss_module.in_keys, *self.keys.values()}   # in_keys lacks the GAE outputs
            flat = flat.select(*keys, strict=False)
            for _ in range(self.epochs):
                for td in flat[torch.randperm(n)].split(mb):
                    last = self._losses(td)
                    self._minibatch_step(last)
        self._stats = {k: float(v.detach().mean()) for k, v in last.items()}
        return dict(self._stats)

    def stats(self) -> dict[str, float]:
        """The losses of the last minibatch of the last update."""
        return dict(self._stats)
