"""quad_mj.rl.torchrl_private: every private TorchRL / torch member the learners read, each behind
one function, called here on the objects the trainer builds (quad_mj.rl.agents.make_agent); the
public replacements used elsewhere agree with the private members they replace; a missing or
changed member fails with an error naming it and the pinned version; and no other quad_mj
module reads a private member."""

from __future__ import annotations

import ast
import copy
import re
import tomllib
import types
import warnings
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.modules import TanhNormal
from torchrl.objectives import ClipPPOLoss, DDPGLoss
from torchrl.objectives.value import TD0Estimator

from quad_mj.envs.core import PRIVILEGED_DIM
from quad_mj.rl import torchrl_private as tp
from quad_mj.rl.agents import make_agent
from quad_mj.rl.config import load_config
from quad_mj.rl.updates import _loss_mask_keys, _sample_tensors, _StochasticActor

ROOT = Path(__file__).resolve().parents[1]
PITCH = (16, 2, ["task=pitch", "profile=fast_pitch"])
GOAL3D = (20, 4, ["task=goal3d", "profile=fast3d"])


def agent_of(algo, setting=PITCH, extra=()):
    obs, act, overrides = setting
    cfg = load_config([f"algo={algo}", *overrides, *extra])
    torch.manual_seed(0)
    return cfg, make_agent(algo, obs, act, cfg)


def replay(n, obs=16, act=2, seed=0):
    g = torch.Generator().manual_seed(seed)
    return TensorDict({"observation": torch.randn(n, obs, generator=g), "action": torch.rand(n, act, generator=g),
                       "extra": torch.randn(n, 3, generator=g),
                       "next": {"observation": torch.randn(n, obs, generator=g),
                                "reward": torch.randn(n, 1, generator=g),
                                "done": torch.rand(n, 1, generator=g) < 0.05,
                                "terminated": torch.rand(n, 1, generator=g) < 0.03}}, [n])


def test_pinned_versions_are_pyprojects_and_installed():
    pins = {}
    for dep in tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]:
        m = re.fullmatch(r"\s*([A-Za-z0-9_.-]+)\s*==\s*([^\s;]+).*", dep)
        if m:
            pins[m.group(1).lower()] = m.group(2)
    for package, version in tp.PINNED.items():
        assert pins[package] == version, (package, pins.get(package), version)
        assert tp._installed(package).split("+")[0] == version      # the tests below ran on the pinned one


# ---- target networks ---------------------------------------------------------------------------

@pytest.mark.parametrize("algo", ["ddpg", "td3", "sac"])
def test_soft_update_pairs_are_the_trainable_sources_and_their_targets(algo):
    _, agent = agent_of(algo)
    src, dst = tp.soft_update_pairs(agent.target_updater)
    L = agent.loss
    trainable = [p for name, _ in L.named_children() if name.startswith("target_") and name.endswith("_params")
                 for p in getattr(L, name[len("target_"):]).flatten_keys().values() if p.requires_grad]
    targets = [t for name, _ in L.named_children() if name.startswith("target_") and name.endswith("_params")
               for t in getattr(L, name).flatten_keys().values()]
    assert len(src) == len(dst) == len(trainable) > 0      # TanhModule's bounds (not trainable) are not moved
    assert {t.data_ptr() for t in src} == {p.data_ptr() for p in trainable}
    assert {t.data_ptr() for t in dst} <= {t.data_ptr() for t in targets}
    for s, t in zip(src, dst):
        assert s.shape == t.shape and s.data_ptr() != t.data_ptr() and not t.requires_grad
    assert not any(s.requires_grad for s in src)                        # .data: the lerp is not recorded


@pytest.mark.parametrize("algo", ["ddpg", "sac"])
def test_foreach_lerp_over_the_pairs_is_soft_update_step(algo):
    (_, a), (_, b) = agent_of(algo), agent_of(algo)      # the same seed: the same agent twice
    for agent in (a, b):           # move the sources away from the targets, the same way in both
        g = torch.Generator().manual_seed(1)
        with torch.no_grad():
            for p in agent.loss.parameters():
                p.add_(torch.randn(p.shape, generator=g))
    a.target_updater.step()
    src, dst = tp.soft_update_pairs(b.target_updater)
    before = [t.clone() for t in dst]
    assert tp.foreach_lerp_(dst, src, 1.0 - b.target_updater.eps) is None
    assert any(not torch.equal(x, y) for x, y in zip(before, dst))
    sa, sb = a.loss.state_dict(), b.loss.state_dict()
    assert sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


def test_foreach_lerp_matches_lerp_per_tensor():
    g = torch.Generator().manual_seed(0)
    dst = [torch.randn(5, 3, generator=g), torch.randn(7, generator=g)]
    src = [torch.randn(5, 3, generator=g), torch.randn(7, generator=g)]
    expected = [d.clone().lerp_(s, 0.005) for d, s in zip(dst, src)]
    tp.foreach_lerp_(dst, src, 0.005)
    assert all(torch.equal(d, e) for d, e in zip(dst, expected))


# ---- loss modules ------------------------------------------------------------------------------

def test_value_estimator_if_made_does_not_make_one():
    cfg, agent = agent_of("td3")
    est = tp.value_estimator_if_made(agent.loss)
    assert isinstance(est, TD0Estimator) and est is agent.loss.value_estimator
    assert float(est.gamma) == pytest.approx(cfg.optim.gamma)
    _, ppo = agent_of("ppo", GOAL3D)
    assert tp.value_estimator_if_made(ppo.loss) is None          # make_agent gives PPO a separate GAE
    bare = DDPGLoss(copy.deepcopy(agent.actor), copy.deepcopy(agent.loss.qvalue_network), delay_actor=True,
                    delay_value=True)
    assert tp.value_estimator_if_made(bare) is None
    assert tp.value_estimator_if_made(bare) is None              # asking did not build the default


def test_ppo_entropy_coeff_map():
    _, agent = agent_of("ppo", GOAL3D, ["algo.entropy_coeff=0.01"])
    assert tp.ppo_entropy_coeff_map(agent.loss) is None
    per_head = ClipPPOLoss(agent.loss.actor_network, agent.loss.critic_network, entropy_coeff={"action": 0.02})
    assert tp.ppo_entropy_coeff_map(per_head) == {"action": 0.02}
    assert float(per_head.entropy_coeff) == 0.0                  # why the public buffer cannot tell


def ppo_loss_input(agent, n=256, obs=20, seed=0):
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        td = agent.collector_policy(TensorDict({"observation": torch.randn(n, obs, generator=g)}, [n]))
    td["advantage"] = torch.randn(n, 1, generator=g)
    td["value_target"] = torch.randn(n, 1, generator=g)
    td["state"] = torch.randn(n, PRIVILEGED_DIM, generator=g)        # fast3d's critic reads the state
    return td


def test_ppo_entropy_is_the_losss_own_estimate():
    _, agent = agent_of("ppo", GOAL3D, ["algo.entropy_coeff=0.01"])
    L = agent.loss
    td = ppo_loss_input(agent)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # TorchRL says once that TanhNormal's entropy is sampled
        torch.manual_seed(4)
        out = L(td.clone())
        dist = L.actor_network.get_dist(td.clone())
        torch.manual_seed(4)
        entropy = tp.ppo_entropy(L, dist, td["advantage"].shape[:-1])
        torch.manual_seed(5)
        other = tp.ppo_entropy(L, dist, td["advantage"].shape[:-1])
    assert entropy.shape == (256, 1) and torch.isfinite(entropy).all() and entropy.requires_grad
    assert torch.allclose(entropy.mean(), out["entropy"], rtol=1e-6, atol=1e-7)
    assert not torch.equal(entropy, other)       # a Monte Carlo estimate: it draws random numbers


# ---- distributions -----------------------------------------------------------------------------

def test_transform_cache_size():
    _, agent = agent_of("sac")
    actor = _StochasticActor(agent.loss.actor_network, agent.loss.actor_network_params)
    assert actor.transform is not None and tp.transform_cache_size(actor.transform) == 0
    d = TanhNormal(torch.zeros(4), torch.ones(4), low=-torch.full((4,), 0.5), high=torch.full((4,), 0.5))
    assert tp.transform_cache_size(d.transforms[0]) == 0
    assert tp.transform_cache_size(torch.distributions.TanhTransform(cache_size=1)) == 1


# ---- replay buffers ----------------------------------------------------------------------------

def test_tensor_storage_data():
    buf = ReplayBuffer(storage=LazyTensorStorage(100), batch_size=8)
    assert tp.tensor_storage_data(buf.storage) is None           # not initialized yet
    data = replay(30)
    buf.extend(data)
    td = tp.tensor_storage_data(buf.storage)
    assert isinstance(td, TensorDictBase) and td.batch_size == torch.Size([100])
    assert torch.equal(td["observation"][:30], data["observation"])
    assert torch.equal(td["next", "terminated"][:30], data["next", "terminated"])
    tensors = ReplayBuffer(storage=LazyTensorStorage(10))
    tensors.extend(torch.randn(4, 3))
    assert tp.tensor_storage_data(tensors.storage) is None       # not a TensorDict: buffer.sample() is used


def test_sampler_generator_draws_what_buffer_sample_draws():
    assert tp.sampler_generator(ReplayBuffer(storage=LazyTensorStorage(10)).sampler) is None
    gen = torch.Generator().manual_seed(7)
    buf = ReplayBuffer(storage=LazyTensorStorage(1000), generator=gen)
    data = replay(500)
    buf.extend(data)
    assert tp.sampler_generator(buf.sampler) is gen
    state = gen.get_state()
    keys = ["observation", ("next", "reward"), ("next", "terminated")]
    fast = _sample_tensors(buf, 300, keys)                      # the learner's gather from the storage
    gen.set_state(state)
    batch = buf.sample(300)                                      # TorchRL's own draw, same generator state
    for k, t in zip(keys, fast):
        assert torch.equal(t, batch[k])


# ---- the public replacements agree with the private members they replace -----------------------

def test_public_replacements_agree_with_the_private_members():
    """In the pinned versions (tests may read private members; quad_mj may not)."""
    _, sac = agent_of("sac")
    assert (sac.loss.value_network_params is None) == (sac.loss._version == 2)
    _, ppo = agent_of("ppo", GOAL3D, ["algo.entropy_coeff=0.01"])
    L = ppo.loss
    for loss in (L, ClipPPOLoss(L.actor_network, L.critic_network, clip_epsilon=(0.2, 0.28)),
                 ClipPPOLoss(L.actor_network, L.critic_network, critic_coeff=None)):
        assert isinstance(getattr(loss, "clip_epsilon", None), torch.Tensor) == (not loss._asymmetric_clip)
        assert (loss.critic_coeff is not None and bool(loss.critic_coeff > 0)) == loss._has_critic
        for key in ("auto", None, ("my", "mask")):
            loss.loss_mask_key = key
            assert _loss_mask_keys(loss) == loss._loss_mask_keys()
    clip = L.clip_epsilon
    assert all(torch.equal(a, b) for a, b in zip(((-clip).log1p(), clip.log1p()), L._clip_bounds))
    entropy = torch.randn(32)
    assert torch.equal(-L.entropy_coeff * entropy, L._weighted_loss_entropy(entropy))
    for low in (torch.tensor(-1.0), -torch.ones(4), -torch.ones(2, 4) * 0.5):
        d = TanhNormal(torch.zeros_like(low), torch.ones_like(low), low=low, high=-low)
        assert (len(d.event_shape) == 1) == (d._event_dims == 1)
    buf = ReplayBuffer(storage=LazyTensorStorage(10))
    assert buf.transform is buf._transform
    loc, scale = torch.randn(64, 4), torch.rand(64, 4) + 0.1
    torch.manual_seed(0)
    expected = torch.distributions.Normal(loc, scale).rsample()
    torch.manual_seed(0)
    assert torch.equal(loc + torch.empty(loc.shape, dtype=loc.dtype).normal_() * scale, expected)


# ---- a missing or changed member is named --------------------------------------------------------

def _calls(fn_name):
    """A call of each fenced function on an object that has none of the members it reads."""
    bare = types.SimpleNamespace()
    return {"optimizer_step_hooks": lambda: tp.optimizer_step_hooks(bare),
            "soft_update_pairs": lambda: tp.soft_update_pairs(bare),
            "value_estimator_if_made": lambda: tp.value_estimator_if_made(bare),
            "ppo_entropy_coeff_map": lambda: tp.ppo_entropy_coeff_map(bare),
            "ppo_entropy": lambda: tp.ppo_entropy(bare, None, torch.Size([1])),
            "transform_cache_size": lambda: tp.transform_cache_size(bare),
            "tensor_storage_data": lambda: tp.tensor_storage_data(bare),
            "sampler_generator": lambda: tp.sampler_generator(bare)}[fn_name]


MISSING = [
    ("optimizer_step_hooks", "Optimizer._optimizer_step_pre_hooks", "torch"),
    ("soft_update_pairs", "SoftUpdate._sources", "torchrl"),
    ("value_estimator_if_made", "LossModule._value_estimator", "torchrl"),
    ("ppo_entropy_coeff_map", "PPOLoss._entropy_coeff_map", "torchrl"),
    ("ppo_entropy", "PPOLoss._get_entropy", "torchrl"),
    ("transform_cache_size", "distributions.Transform._cache_size", "torch"),
    ("tensor_storage_data", "TensorStorage._storage", "torchrl"),
    ("sampler_generator", "Sampler._rng", "torchrl"),
]


@pytest.mark.parametrize("fn_name,member,package", MISSING)
def test_a_missing_member_is_named_with_the_pinned_version(fn_name, member, package):
    with pytest.raises(tp.PrivateAPIChanged) as err:
        _calls(fn_name)()
    msg = str(err.value)
    assert msg.startswith(f"{package} {tp.PINNED[package]}'s {member} is gone (installed {package} ")
    assert msg.endswith(f"quad_mj.rl.torchrl_private.{fn_name} needs updating")


def test_every_fenced_function_is_tested_for_a_missing_member():
    assert {name for name, _, _ in MISSING} | {"foreach_lerp_", "fused_adam_"} == set(tp.FENCED)


def test_a_missing_adam_kernel_is_named(monkeypatch):
    """DirectAdam's kernel (torchrl_private.fused_adam_) names what went."""
    monkeypatch.delattr(torch, "_fused_adam_")
    with pytest.raises(tp.PrivateAPIChanged, match=r"^torch 2\.13\.0's torch\._fused_adam_ is gone "):
        tp.fused_adam_([torch.zeros(1)], [torch.ones(1)], [torch.zeros(1)], [torch.zeros(1)], [torch.ones(())],
                       lr=1e-3, beta1=0.9, beta2=0.999, weight_decay=0.0, eps=1e-8)


def test_fused_adam_is_torchs_adam_step():
    """torchrl_private.fused_adam_ after the step count's add_ moves a parameter and its
    moments exactly as torch.optim.Adam(fused=True).step() does, from a state of a few steps."""
    g = torch.Generator().manual_seed(0)
    p1 = torch.randn(5, 3, generator=g).requires_grad_()
    p2 = p1.detach().clone().requires_grad_()
    opt = torch.optim.Adam([p1], lr=3e-3, betas=(0.8, 0.99), eps=1e-7, weight_decay=0.01, fused=True)
    grads = [torch.randn(5, 3, generator=g) for _ in range(4)]
    state = {"exp_avg": torch.zeros(5, 3), "exp_avg_sq": torch.zeros(5, 3), "step": torch.zeros(())}
    for grad in grads:
        p1.grad = grad.clone()
        opt.step()
        state["step"].add_(1)
        with torch.no_grad():
            tp.fused_adam_([p2], [grad.clone()], [state["exp_avg"]], [state["exp_avg_sq"]], [state["step"]],
                           lr=3e-3, beta1=0.8, beta2=0.99, weight_decay=0.01, eps=1e-7)
    assert torch.equal(p1, p2)
    for key in state:
        assert torch.equal(opt.state[p1][key], state[key]), key


def test_missing_foreach_lerp_is_named(monkeypatch):
    monkeypatch.delattr(torch, "_foreach_lerp_")
    with pytest.raises(tp.PrivateAPIChanged, match=r"^torch 2\.13\.0's torch\._foreach_lerp_ is gone "
                                                   r"\(installed torch .*\): quad_mj\.rl\.torchrl_private"
                                                   r"\.foreach_lerp_ needs updating$"):
        tp.foreach_lerp_([torch.zeros(1)], [torch.ones(1)], 0.5)


def test_a_member_of_another_type_is_named(monkeypatch):
    _, agent = agent_of("td3")
    updater = agent.target_updater
    monkeypatch.setattr(type(updater), "_sources", property(lambda self: {"actor_network_params": None}))
    with pytest.raises(tp.PrivateAPIChanged, match=r"SoftUpdate\._sources is no longer a TensorDict"):
        tp.soft_update_pairs(updater)
    buf = ReplayBuffer(storage=LazyTensorStorage(10))
    monkeypatch.setattr(buf.sampler, "_rng", 7)
    with pytest.raises(tp.PrivateAPIChanged, match=r"Sampler\._rng is no longer a torch.Generator"):
        tp.sampler_generator(buf.sampler)


def test_the_learner_fails_loudly_when_a_member_goes(monkeypatch):
    """Not a silent fall-back to TorchRL's losses: building the learner raises the named error."""
    from quad_mj.rl.updates import OffPolicyLearner
    cfg, agent = agent_of("td3")
    owner = next(c for c in type(agent.target_updater).__mro__ if "_sources" in vars(c))   # TargetNetUpdater
    monkeypatch.delattr(owner, "_sources")
    with pytest.raises(tp.PrivateAPIChanged, match="SoftUpdate._sources is gone"):
        OffPolicyLearner(agent, cfg)


# ---- nobody else reads private members ---------------------------------------------------------

ALLOWED: set[tuple[str, str]] = set()
"""(module path, expression) pairs allowed to read a private member outside torchrl_private."""


def test_no_quad_mj_module_reads_private_members_outside_the_adapter():
    """``obj._name`` (other than ``self._name`` / ``cls._name``), ``getattr(obj, "_name")`` and
    ``from torch/torchrl/tensordict... import _name`` (or from a ``_module``) appear only in
    quad_mj/rl/torchrl_private.py: a new private TorchRL or torch member goes there, as a function."""
    found = []
    for path in sorted((ROOT / "quad_mj").rglob("*.py")):
        rel = str(path.relative_to(ROOT))
        if rel == "quad_mj/rl/torchrl_private.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            expr = None
            if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__") \
                    and not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")):
                expr = ast.unparse(node)
            elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
                    and node.func.id in ("getattr", "hasattr", "setattr", "delattr") and len(node.args) >= 2 \
                    and isinstance(node.args[1], ast.Constant) and isinstance(node.args[1].value, str) \
                    and node.args[1].value.startswith("_") and not node.args[1].value.startswith("__"):
                expr = ast.unparse(node)
            elif isinstance(node, ast.ImportFrom) and node.module \
                    and node.module.split(".")[0] in ("torch", "torchrl", "tensordict") \
                    and (any(p.startswith("_") for p in node.module.split("."))
                         or any(a.name.startswith("_") for a in node.names)):
                expr = ast.unparse(node)
            if expr is not None and (rel, expr) not in ALLOWED:
                found.append(f"{rel}:{node.lineno}: {expr}")
    assert not found, "private members read outside quad_mj/rl/torchrl_private.py:\n" + "\n".join(found)
