"""Networks, loss modules and exploration for DDPG, TD3, SAC and PPO, built from TorchRL.

Factories in the style of TorchRL's ``sota-implementations/*/utils.py``. Every algorithm gets
the same MLP trunk (``network.hidden_sizes``, ``network.activation``). The loss modules
(``DDPGLoss``, ``TD3Loss``, ``SACLoss``, ``ClipPPOLoss``), the target updater (``SoftUpdate``),
GAE and the off-policy exploration modules are TorchRL's: they hold the parameters, the target
networks, the hyperparameters and what checkpoints save.

The losses that train them are not, by default, computed by those modules. The default learner
(``optim.learner: auto`` in experiments/config.yaml, :mod:`quad_mj.rl.updates`) is the native
one for all four loss modules built here: it evaluates each module's loss as plain tensor code
on the module's own parameters (the same functions, the same random draws in the same order;
tests/test_updates.py checks it against the modules), and applies ``SoftUpdate``'s Polyak step
as one foreach lerp over the same tensors. It is the default because on this CPU TorchRL's
eager loss forward alone (TensorDict dispatch, functional parameter swaps, vmap) costs more
than a whole hand-written update: the native learner runs 2.5x to 4.5x as many DDPG, TD3 and
SAC updates per second as the loss modules called as they are, and 1.4x to 2.8x as many PPO
iterations (``benchmarks/bench_learner.py sections=learner``, two cores).
``auto`` calls the loss module itself (``agent.loss(batch)``) only for a configuration the
native code does not cover, with a warning; ``optim.learner: torchrl`` always does. Likewise
the collectors' stochastic policy is :class:`TanhNormalSampler`, TorchRL's ``TanhNormal``
steps without a distribution object (the same numbers).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import torch
import torch.nn.functional as F
from tensordict import TensorDict
from tensordict.nn import InteractionType, TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.data import Bounded
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import (MLP, AdditiveGaussianModule, OrnsteinUhlenbeckProcessModule,
                             ProbabilisticActor, TanhModule, TanhNormal, ValueOperator)
from torchrl.modules.distributions import NormalParamExtractor
from torchrl.modules.distributions.continuous import SafeTanhTransform
from torchrl.objectives import ClipPPOLoss, DDPGLoss, SACLoss, SoftUpdate, TD3Loss
from torchrl.objectives.value import GAE

from quad_mj.envs.core import PRIVILEGED_DIM
from quad_mj.rl.config_keys import reads_config
from quad_mj.rl.normalization import NormalizedMLP, ObservationNorm

ALGOS = ("ddpg", "td3", "sac", "ppo")
ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU, "silu": nn.SiLU}


@dataclasses.dataclass
class Agent:
    """What the trainer needs of an algorithm."""

    algo: str
    actor: TensorDictModule            # deterministic under ExplorationType.DETERMINISTIC
    collector_policy: TensorDictModule  # actor + exploration noise (off-policy) or sampling (PPO)
    loss: nn.Module
    optimizers: dict[str, torch.optim.Optimizer]
    target_updater: SoftUpdate | None = None
    exploration: nn.Module | None = None
    advantage: GAE | None = None


def _mlp(in_features: int, out_features: int, cfg, hidden_sizes=None, layer_norm: bool = False) -> MLP:
    act = cfg.network.activation
    if act not in ACTIVATIONS:
        raise ValueError(f"network.activation must be one of {sorted(ACTIVATIONS)}, got {act!r}")
    cells = list(cfg.network.hidden_sizes if hidden_sizes is None else hidden_sizes)
    if not cells or not all(isinstance(c, int) and c > 0 for c in cells):
        raise ValueError(f"config: network.hidden_sizes / critic_hidden_sizes must be a list of positive "
                         f"integers, got {cells!r}")
    norm = {"norm_class": nn.LayerNorm, "norm_kwargs": [{"normalized_shape": c} for c in cells]} if layer_norm else {}
    return MLP(in_features=in_features, out_features=out_features, num_cells=cells,
               activation_class=ACTIVATIONS[act], **norm)


@reads_config
def _normalized(key: str, size: int, mlp: nn.Module, cfg) -> nn.Module:
    """``mlp`` behind an :class:`ObservationNorm` of input ``key`` when
    ``network.observation_norm`` is on (off by default), else ``mlp`` itself."""
    if not cfg.network.observation_norm:
        return mlp
    return NormalizedMLP(ObservationNorm(key, size, clip=float(cfg.network.observation_norm_clip)), mlp)


@reads_config
def _critic_mlp(in_features: int, cfg) -> MLP:
    """The critic's trunk: ``network.critic_hidden_sizes`` (null: the actor's sizes) and, with
    ``network.critic_layer_norm``, a LayerNorm after every hidden layer (BRO / SimBa style)."""
    return _mlp(in_features, 1, cfg, hidden_sizes=cfg.network.critic_hidden_sizes,
                layer_norm=bool(cfg.network.critic_layer_norm))


def _action_spec(action_dim: int) -> Bounded:
    return Bounded(-1.0, 1.0, (action_dim,), dtype=torch.float32)


@reads_config
def action_limit(action_dim: int, cfg) -> torch.Tensor:
    """The actor's output bound per action entry, ``network.action_limit`` (null = 1 for all).

    The actor's tanh squashes onto ``[-limit, limit]``, a part of the env's [-1, 1] range: the
    task is unchanged, the policy simply commands at most that fraction of a channel's full
    scale. Goal3d's torques are sized far beyond what flying needs (the baseline controller uses
    under 5 % of them 90 % of the time), so at full range the tanh's resolution and, worse, the
    exploration noise are spent on torques that only tumble the drone.
    """
    limit = cfg.network.action_limit
    if limit is None:
        return torch.ones(action_dim)
    values = list(limit) if not isinstance(limit, (int, float)) else [float(limit)] * action_dim
    if len(values) != action_dim or not all(0.0 < float(v) <= 1.0 for v in values):
        raise ValueError(f"config: network.action_limit must be null, one number or {action_dim} numbers "
                         f"(one per action entry of the task) in (0, 1], got {limit!r}")
    return torch.tensor([float(v) for v in values], dtype=torch.float32)


def _actor_spec(limit: torch.Tensor) -> Bounded:
    return Bounded(-limit, limit, limit.shape, dtype=torch.float32)


def make_deterministic_actor(obs_dim: int, action_dim: int, cfg) -> TensorDictSequential:
    net = TensorDictModule(_normalized("observation", obs_dim, _mlp(obs_dim, action_dim, cfg), cfg),
                           in_keys=["observation"], out_keys=["param"])
    return TensorDictSequential(net, TanhModule(in_keys=["param"], out_keys=["action"],
                                                spec=_actor_spec(action_limit(action_dim, cfg))))


def make_stochastic_actor(obs_dim: int, action_dim: int, cfg) -> ProbabilisticActor:
    net = nn.Sequential(_normalized("observation", obs_dim, _mlp(obs_dim, 2 * action_dim, cfg), cfg),
                        NormalParamExtractor())
    module = TensorDictModule(net, in_keys=["observation"], out_keys=["loc", "scale"])
    limit = action_limit(action_dim, cfg)
    return ProbabilisticActor(module, in_keys=["loc", "scale"], spec=_actor_spec(limit),
                              distribution_class=TanhNormal,
                              distribution_kwargs={"low": -limit, "high": limit},
                              default_interaction_type=InteractionType.RANDOM,
                              return_log_prob=True)


def normal_log_prob(value: torch.Tensor, loc: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """``torch.distributions.Normal.log_prob``, term for term (so the numbers are the same)."""
    return -((value - loc) ** 2) / (2 * scale ** 2) - scale.log() - math.log(math.sqrt(2 * math.pi))


class TanhNormalSampler(nn.Module):
    """The stochastic actor's draw in one module, for the collectors: the actor's own ``net``
    (MLP -> NormalParamExtractor; the same parameters) and then the steps of TorchRL's
    ``TanhNormal.rsample_and_log_prob``: ``Normal.rsample``, the safe tanh (clamped to
    ``1 - resolution``), the affine map onto ``[low, high]``, and the log-density less the
    log-Jacobians of both, as plain tensor operations, with no distribution or transform object
    and no TensorDict dispatch per call.

    From the same random stream it writes the very numbers (``loc``, ``scale``, ``action``,
    ``action_log_prob``) that the :class:`ProbabilisticActor` writes (tests/test_training.py)
    at a fraction of its cost per call. It always samples: it is a collector's policy;
    :meth:`deterministic` gives ``TanhNormal.deterministic_sample`` (the map of the mean).
    """

    def __init__(self, net: nn.Module, low: torch.Tensor, high: torch.Tensor):
        super().__init__()
        self.net = net
        low, high = low.to(torch.float32), high.to(torch.float32)
        self.register_buffer("center", (high + low) / 2, persistent=False)      # TanhNormal's affine part
        self.register_buffer("half_range", (high - low) / 2, persistent=False)
        self.register_buffer("log_half_range", ((high - low) / 2).abs().log(), persistent=False)

    def squash(self, x: torch.Tensor) -> torch.Tensor:
        """SafeTanhTransform, then the affine transform."""
        lim = 1.0 - torch.finfo(x.dtype).resolution
        return self.center + self.half_range * x.tanh().clamp(-lim, lim)

    def forward(self, observation: torch.Tensor):
        loc, scale = self.net(observation)
        preimage = loc + torch.empty(loc.shape, dtype=loc.dtype, device=loc.device).normal_() * scale  # Normal.rsample
        action = self.squash(preimage)
        log_normal = normal_log_prob(preimage, loc, scale)
        log_jacobian = 2.0 * (math.log(2.0) - preimage - F.softplus(-2.0 * preimage)) \
            + self.log_half_range.expand(preimage.shape)
        return loc, scale, action, log_normal.sum(-1) - log_jacobian.sum(-1)

    def deterministic(self, observation: torch.Tensor) -> torch.Tensor:
        """``TanhNormal.deterministic_sample``: the transform of the mean."""
        return self.squash(self.net(observation)[0])


def tanh_normal_sampler(actor: TensorDictModule) -> TanhNormalSampler | None:
    """The :class:`TanhNormalSampler` of a stochastic actor made by
    :func:`make_stochastic_actor` (sharing its parameters), or None for any other actor."""
    if not isinstance(actor, ProbabilisticActor):
        return None
    dist = actor.module[-1]
    kwargs = dict(getattr(dist, "distribution_kwargs", {}))
    if getattr(dist, "distribution_class", None) is not TanhNormal or set(kwargs) != {"low", "high"} \
            or list(dist.in_keys) != ["loc", "scale"]:
        return None
    low, high = torch.as_tensor(kwargs["low"]), torch.as_tensor(kwargs["high"])
    probe = TanhNormal(torch.zeros_like(low), torch.ones_like(low), low=low, high=high)
    parts = getattr(probe.transforms[0], "parts", probe.transforms)
    if probe.tanh_loc or len(probe.event_shape) != 1 or not isinstance(parts[0], SafeTanhTransform):
        return None                       # not the steps TanhNormalSampler repeats
    head = actor.module[0]
    if not isinstance(head, TensorDictModule) or list(head.in_keys) != ["observation"] \
            or list(head.out_keys) != ["loc", "scale"]:
        return None
    return TanhNormalSampler(head.module, low, high)


def fast_collector_policy(actor: ProbabilisticActor) -> TensorDictModule:
    """The collector's policy of a stochastic actor: its :class:`TanhNormalSampler` as a
    TensorDictModule with the actor's keys (the actor itself where there is none)."""
    sampler = tanh_normal_sampler(actor)
    if sampler is None:
        return actor
    return TensorDictModule(sampler, in_keys=["observation"], out_keys=["loc", "scale", "action", "action_log_prob"])


@reads_config
def critic_input(obs_dim: int, cfg, state_dim: int = PRIVILEGED_DIM) -> tuple[str, int]:
    """(key, size) of what the critics see: the observation, or with
    ``network.asymmetric_critic`` the env's privileged ``state`` of ``state_dim`` entries (true
    kinematics, rotor speeds, plant draw, wind, and with ``network.critic_memory`` the actor's
    memory: :func:`quad_mj.envs.core.privileged_dim`; the actor still sees only the observation)."""
    if cfg.network.asymmetric_critic:
        return "state", int(state_dim)
    return "observation", obs_dim


def make_qvalue(obs_dim: int, action_dim: int, cfg, state_dim: int = PRIVILEGED_DIM) -> ValueOperator:
    key, size = critic_input(obs_dim, cfg, state_dim)
    return ValueOperator(_normalized(key, size, _critic_mlp(size + action_dim, cfg), cfg), in_keys=[key, "action"])


def make_value(obs_dim: int, cfg, state_dim: int = PRIVILEGED_DIM) -> ValueOperator:
    key, size = critic_input(obs_dim, cfg, state_dim)
    return ValueOperator(_normalized(key, size, _critic_mlp(size, cfg), cfg), in_keys=[key])


def sac_target_entropy(action_dim: int, cfg) -> float:
    """SAC's entropy target: ``algo.target_entropy``, or ``auto``: -dim(A) (Haarnoja et al.)
    for actions on [-1, 1], moved by sum(log limit) where ``network.action_limit`` narrows the
    actor to [-limit, limit]. The entropy is measured in the actor's own action space, so
    without the shift a channel narrowed to 0.2 would be held as wide, relative to its range,
    as an unlimited one would be at 1/0.2 = 5 times its range: exploration across the whole
    narrowed channel (docs/training.md)."""
    if cfg.algo.target_entropy != "auto":
        return float(cfg.algo.target_entropy)
    return float(-action_dim + torch.log(action_limit(action_dim, cfg)).sum())


def exploration_anneals(exploration: nn.Module | None) -> bool:
    """Whether ``exploration.step(frames)`` changes anything: TorchRL's Gaussian and
    Ornstein-Uhlenbeck modules anneal their noise scale from ``*_init`` to ``*_end`` one frame at a
    time, in a Python loop over the frames. With equal ends (every module :func:`make_agent` builds:
    a constant ``algo.exploration_sigma``) each step leaves the scale where it is, so the trainer
    skips the call. A module this does not know is assumed to anneal."""
    if exploration is None or not hasattr(exploration, "step"):
        return False
    for start, end in (("sigma_init", "sigma_end"), ("eps_init", "eps_end")):
        a, b = getattr(exploration, start, None), getattr(exploration, end, None)
        if isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor):
            return not torch.equal(a, b)
    return True


@reads_config
def make_agent(algo: str, obs_dim: int, action_dim: int, cfg, state_dim: int = PRIVILEGED_DIM) -> Agent:
    """The algorithm's actor, loss, optimizers, target updater and exploration; ``state_dim``:
    the size of the privileged state an asymmetric critic sees."""
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {ALGOS}, got {algo!r}")
    spec = _action_spec(action_dim)
    o, a, gamma = cfg.optim, cfg.algo, cfg.optim.gamma

    def adam(params):
        return torch.optim.Adam(params, lr=o.lr, weight_decay=o.weight_decay)

    if algo == "ppo":
        actor = make_stochastic_actor(obs_dim, action_dim, cfg)
        critic = make_value(obs_dim, cfg, state_dim)
        loss = ClipPPOLoss(actor, critic, clip_epsilon=a.clip_epsilon, entropy_bonus=a.entropy_coeff > 0,
                           entropy_coeff=a.entropy_coeff, critic_coeff=a.critic_coeff,
                           loss_critic_type="l2", normalize_advantage=True)
        advantage = GAE(gamma=gamma, lmbda=a.gae_lambda, value_network=critic, average_gae=False)
        return Agent(algo, actor, fast_collector_policy(actor), loss, {"all": adam(loss.parameters())},
                     advantage=advantage)

    if algo == "sac":
        actor = make_stochastic_actor(obs_dim, action_dim, cfg)
        qnet = make_qvalue(obs_dim, action_dim, cfg, state_dim)
        target_entropy = sac_target_entropy(action_dim, cfg)
        loss = SACLoss(actor, qnet, num_qvalue_nets=2, loss_function="l2", alpha_init=a.alpha_init,
                       target_entropy=target_entropy, action_spec=spec, delay_qvalue=True)
        loss.make_value_estimator(gamma=gamma)
        optimizers = {"actor": adam(loss.actor_network_params.flatten_keys().values()),
                      "critic": adam(loss.qvalue_network_params.flatten_keys().values()),
                      "alpha": torch.optim.Adam([loss.log_alpha], lr=o.lr)}
        return Agent(algo, actor, fast_collector_policy(actor), loss, optimizers, SoftUpdate(loss, tau=o.polyak))

    actor = make_deterministic_actor(obs_dim, action_dim, cfg)
    actor_spec = _actor_spec(action_limit(action_dim, cfg))  # exploration stays within the actor's bound
    qnet = make_qvalue(obs_dim, action_dim, cfg, state_dim)
    if algo == "td3":
        # the target smoothing noise (6) is clamped to the actor's bounds, not the env's: with
        # network.action_limit the smoothed next actions must stay actions the actor can take
        loss = TD3Loss(actor, qnet, action_spec=actor_spec, num_qvalue_nets=2, policy_noise=a.policy_noise,
                       noise_clip=a.noise_clip, loss_function="l2")
        critic_params = loss.qvalue_network_params
    else:
        loss = DDPGLoss(actor, qnet, loss_function="l2", delay_actor=True, delay_value=True)
        critic_params = loss.value_network_params
    loss.make_value_estimator(gamma=gamma)
    if algo == "ddpg" and a.noise == "ou":
        exploration = OrnsteinUhlenbeckProcessModule(spec=actor_spec, sigma=a.exploration_sigma,
                                                     annealing_num_steps=1, eps_init=1.0, eps_end=1.0)
    elif algo == "ddpg" and a.noise != "gaussian":
        raise ValueError(f"algo.noise must be 'gaussian' or 'ou', got {a.noise!r}")
    else:
        exploration = AdditiveGaussianModule(spec=actor_spec, sigma_init=a.exploration_sigma,
                                             sigma_end=a.exploration_sigma, annealing_num_steps=1)
    optimizers = {"actor": adam(loss.actor_network_params.flatten_keys().values()),
                  "critic": adam(critic_params.flatten_keys().values())}
    policy = TensorDictSequential(actor, exploration)
    return Agent(algo, actor, policy, loss, optimizers, SoftUpdate(loss, tau=o.polyak), exploration)


def tanh_map(param: torch.Tensor, low, high, clamp: bool, non_trivial: bool = True) -> torch.Tensor:
    """``TanhModule.forward``'s map of a network output onto ``[low, high]``, step for step: the
    tanh, the clamp to ``1 - resolution`` when ``clamp``, the affine map when ``non_trivial``."""
    feature = param.tanh()
    if clamp:
        eps = torch.finfo(feature.dtype).resolution
        feature = feature.clamp(-1 + eps, 1 - eps)
    if non_trivial:
        feature = low + (high - low) * (feature + 1) / 2
    return feature


def tanh_head(actor: TensorDictModule):
    """The deterministic actor of :func:`make_deterministic_actor` as one function of the
    observation tensor: its network, then ``TanhModule.forward``'s steps (tanh, the clamp, the
    map onto the bounds) as plain tensor operations, with no TensorDict per call; None for any
    other actor. The same numbers as ``actor(td)["action"]`` (tests/test_training.py)."""
    if not isinstance(actor, TensorDictSequential) or len(actor.module) != 2:
        return None
    head, squash = actor.module
    if not isinstance(head, TensorDictModule) or not isinstance(squash, TanhModule) \
            or list(head.in_keys) != ["observation"] or list(head.out_keys) != ["param"] \
            or list(squash.in_keys) != ["param"] or list(squash.out_keys) != ["action"]:
        return None
    net = head.module

    def action(observation: torch.Tensor) -> torch.Tensor:     # the bounds as the module holds them now
        return tanh_map(net(observation), squash.action_low, squash.action_high, squash.clamp, squash.non_trivial)
    return action


def numpy_policy(actor: TensorDictModule):
    """``actor`` as a deterministic numpy policy, (N, obs_dim) float32 -> (N, k) float64.
    A stochastic actor's deterministic action (the transform of the tanh-normal's mean) is
    computed by its :class:`TanhNormalSampler`, a deterministic one's by :func:`tanh_head`: the
    same numbers, without the log-probability and the TensorDict dispatch that the actor
    computes alongside (a 10 s evaluation flight makes 200-2000 calls)."""
    sampler = tanh_normal_sampler(actor)
    if sampler is not None:
        def fast(obs: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                return sampler.deterministic(torch.as_tensor(obs, dtype=torch.float32)).numpy().astype(np.float64)
        return fast
    head = tanh_head(actor)
    if head is not None:
        def fast_deterministic(obs: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                return head(torch.as_tensor(obs, dtype=torch.float32)).numpy().astype(np.float64)
        return fast_deterministic

    def policy(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            td = TensorDict({"observation": torch.as_tensor(obs, dtype=torch.float32)},
                            batch_size=[obs.shape[0]])
            return actor(td)["action"].numpy().astype(np.float64)
    return policy
