"""Networks, losses and exploration for DDPG, TD3, SAC and PPO, all from TorchRL.

Factories in the style of TorchRL's ``sota-implementations/*/utils.py``. Every algorithm gets
the same MLP trunk (``network.hidden_sizes``, ``network.activation``); the losses, target
updates and exploration modules are TorchRL's own.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch
from tensordict import TensorDict
from tensordict.nn import InteractionType, TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.data import Bounded
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import (MLP, AdditiveGaussianModule, OrnsteinUhlenbeckProcessModule,
                             ProbabilisticActor, TanhModule, TanhNormal, ValueOperator)
from torchrl.modules.distributions import NormalParamExtractor
from torchrl.objectives import ClipPPOLoss, DDPGLoss, SACLoss, SoftUpdate, TD3Loss
from torchrl.objectives.value import GAE

from quad_mj.envs.core import PRIVILEGED_DIM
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


def _normalized(key: str, size: int, mlp: nn.Module, cfg) -> nn.Module:
    """``mlp`` behind an :class:`ObservationNorm` of input ``key`` when
    ``network.observation_norm`` is on (off by default), else ``mlp`` itself."""
    if not cfg.network.get("observation_norm", False):
        return mlp
    return NormalizedMLP(ObservationNorm(key, size, clip=float(cfg.network.get("observation_norm_clip", 10.0))), mlp)


def _critic_mlp(in_features: int, cfg) -> MLP:
    """The critic's trunk: ``network.critic_hidden_sizes`` (null: the actor's sizes) and, with
    ``network.critic_layer_norm``, a LayerNorm after every hidden layer (BRO / SimBa style)."""
    return _mlp(in_features, 1, cfg, hidden_sizes=cfg.network.get("critic_hidden_sizes"),
                layer_norm=bool(cfg.network.get("critic_layer_norm", False)))


def _action_spec(action_dim: int) -> Bounded:
    return Bounded(-1.0, 1.0, (action_dim,), dtype=torch.float32)


def action_limit(action_dim: int, cfg) -> torch.Tensor:
    """The actor's output bound per action entry, ``network.action_limit`` (null = 1 for all).

    The actor's tanh squashes onto ``[-limit, limit]``, a part of the env's [-1, 1] range: the
    task is unchanged, the policy simply commands at most that fraction of a channel's full
    scale. Goal3d's torques are sized far beyond what flying needs (the baseline controller uses
    under 5 % of them 90 % of the time), so at full range the tanh's resolution and, worse, the
    exploration noise are spent on torques that only tumble the drone.
    """
    limit = cfg.network.get("action_limit")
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


def critic_input(obs_dim: int, cfg) -> tuple[str, int]:
    """(key, size) of what the critics see: the observation, or with
    ``network.asymmetric_critic`` the env's privileged ``state`` (true kinematics, rotor speeds,
    plant draw, wind: the actor still sees only the observation)."""
    if cfg.network.get("asymmetric_critic", False):
        return "state", PRIVILEGED_DIM
    return "observation", obs_dim


def make_qvalue(obs_dim: int, action_dim: int, cfg) -> ValueOperator:
    key, size = critic_input(obs_dim, cfg)
    return ValueOperator(_normalized(key, size, _critic_mlp(size + action_dim, cfg), cfg), in_keys=[key, "action"])


def make_value(obs_dim: int, cfg) -> ValueOperator:
    key, size = critic_input(obs_dim, cfg)
    return ValueOperator(_normalized(key, size, _critic_mlp(size, cfg), cfg), in_keys=[key])


def make_agent(algo: str, obs_dim: int, action_dim: int, cfg) -> Agent:
    """The algorithm's actor, loss, optimizers, target updater and exploration."""
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {ALGOS}, got {algo!r}")
    spec = _action_spec(action_dim)
    o, a, gamma = cfg.optim, cfg.algo, cfg.optim.gamma

    def adam(params):
        return torch.optim.Adam(params, lr=o.lr, weight_decay=o.weight_decay)

    if algo == "ppo":
        actor = make_stochastic_actor(obs_dim, action_dim, cfg)
        critic = make_value(obs_dim, cfg)
        loss = ClipPPOLoss(actor, critic, clip_epsilon=a.clip_epsilon, entropy_bonus=a.entropy_coeff > 0,
                           entropy_coeff=a.entropy_coeff, critic_coeff=a.critic_coeff,
                           loss_critic_type="l2", normalize_advantage=True)
        advantage = GAE(gamma=gamma, lmbda=a.gae_lambda, value_network=critic, average_gae=False)
        return Agent(algo, actor, actor, loss, {"all": adam(loss.parameters())}, advantage=advantage)

    if algo == "sac":
        actor = make_stochastic_actor(obs_dim, action_dim, cfg)
        qnet = make_qvalue(obs_dim, action_dim, cfg)
        target_entropy = "auto" if a.target_entropy == "auto" else float(a.target_entropy)
        loss = SACLoss(actor, qnet, num_qvalue_nets=2, loss_function="l2", alpha_init=a.alpha_init,
                       target_entropy=target_entropy, action_spec=spec, delay_qvalue=True)
        loss.make_value_estimator(gamma=gamma)
        optimizers = {"actor": adam(loss.actor_network_params.flatten_keys().values()),
                      "critic": adam(loss.qvalue_network_params.flatten_keys().values()),
                      "alpha": torch.optim.Adam([loss.log_alpha], lr=o.lr)}
        return Agent(algo, actor, actor, loss, optimizers, SoftUpdate(loss, tau=o.polyak))

    actor = make_deterministic_actor(obs_dim, action_dim, cfg)
    actor_spec = _actor_spec(action_limit(action_dim, cfg))  # exploration stays within the actor's bound
    qnet = make_qvalue(obs_dim, action_dim, cfg)
    if algo == "td3":
        loss = TD3Loss(actor, qnet, action_spec=spec, num_qvalue_nets=2, policy_noise=a.policy_noise,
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


def numpy_policy(actor: TensorDictModule):
    """``actor`` as a deterministic numpy policy, (N, obs_dim) float32 -> (N, k) float64."""
    def policy(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            td = TensorDict({"observation": torch.as_tensor(obs, dtype=torch.float32)},
                            batch_size=[obs.shape[0]])
            return actor(td)["action"].numpy().astype(np.float64)
    return policy
