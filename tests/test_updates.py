"""One update of the trainer's learners (quad_mj.rl.updates) changes the parameters as TorchRL's
objectives called as they are do (benchmarks.reference_learners; same start, same batch, same seed), for
each algorithm and option."""

from __future__ import annotations

import copy

import pytest
import torch
from tensordict import TensorDict

from quad_mj.envs.core import PRIVILEGED_DIM
from quad_mj.rl.agents import make_agent
from quad_mj.rl.config import load_config
from quad_mj.rl.updates import OffPolicyLearner, PPOLearner, _use_fused_adam

from reference_learners import torchrl_off_policy_update as off_policy_update
from reference_learners import torchrl_ppo_update as ppo_update

PITCH = {"obs": 16, "act": 2, "overrides": ["task=pitch", "profile=fast_pitch"]}
GOAL3D = {"obs": 20, "act": 4, "overrides": ["task=goal3d", "profile=fast3d"]}
ATOL = 1e-6


def replay_batch(n, obs, act, seed=0):
    g = torch.Generator().manual_seed(seed)
    return TensorDict({
        "observation": torch.randn(n, obs, generator=g),
        "action": torch.rand(n, act, generator=g) * 2 - 1,
        "next": {"observation": torch.randn(n, obs, generator=g),
                 "reward": torch.randn(n, 1, generator=g),
                 "done": torch.rand(n, 1, generator=g) < 0.05,
                 "terminated": torch.rand(n, 1, generator=g) < 0.03}}, [n])


def twins(algo, setting, extra=()):
    cfg = load_config([f"algo={algo}", *setting["overrides"], *extra])
    torch.manual_seed(0)
    a = make_agent(algo, setting["obs"], setting["act"], cfg)
    b = make_agent(algo, setting["obs"], setting["act"], cfg)
    b.loss.load_state_dict(copy.deepcopy(a.loss.state_dict()))
    return cfg, a, b


def sync(src, dst):
    """dst <- src: parameters, targets and optimizer states (the learner's fused Adam kept)."""
    dst.loss.load_state_dict(copy.deepcopy(src.loss.state_dict()))
    for k, o in dst.optimizers.items():
        fused = [g.get("fused") for g in o.param_groups]
        o.load_state_dict(copy.deepcopy(src.optimizers[k].state_dict()))
        if any(fused):
            _use_fused_adam([o])


def max_diff(a, b):
    sa, sb = a.loss.state_dict(), b.loss.state_dict()
    assert sa.keys() == sb.keys()
    return max(float((sa[k].float() - sb[k].float()).abs().max()) for k in sa)


def changed(before, agent):
    after = agent.loss.state_dict()
    return max(float((before[k].float() - after[k].float()).abs().max()) for k in before)


OFF_POLICY_CASES = [
    ("td3", []), ("ddpg", []), ("sac", []),
    ("td3", ["optim.actor_preactivation_l2=0.01", "optim.max_grad_norm=0.5"]),
    ("ddpg", ["optim.actor_preactivation_l2=0.01", "optim.max_grad_norm=0.5", "algo.noise=ou"]),
    ("sac", ["optim.max_grad_norm=0.5"]),
]


@pytest.mark.parametrize("learner", ["native", "torchrl"])
@pytest.mark.parametrize("algo,extra", OFF_POLICY_CASES)
def test_off_policy_update_matches_today(algo, extra, learner):
    cfg, today, fast = twins(algo, PITCH, extra)
    lrn = OffPolicyLearner(fast, cfg, learner=learner)
    assert lrn.native == (learner == "native")
    start = copy.deepcopy(today.loss.state_dict())
    for i in range(4):                       # TD3: critic-only and actor updates (policy delay 2)
        # each update from the same state: over several Adam steps, float rounding in a
        # near-zero gradient entry can flip its normalised step (m / sqrt(v)) by up to lr
        sync(today, fast)
        batch = replay_batch(256, PITCH["obs"], PITCH["act"], seed=i)
        torch.manual_seed(100 + i)
        expected = off_policy_update(today, batch.clone(), cfg, i)
        torch.manual_seed(100 + i)
        lrn.update(batch.clone())
        got = lrn.stats()
        diff = max_diff(today, fast)
        assert diff < ATOL, (algo, i, diff)
        for k, v in got.items():            # TD3's critic-only steps do not recompute the actor loss
            if not (algo == "td3" and k == "loss_actor" and i % 2):
                assert abs(v - expected[k]) <= 1e-5 * max(1.0, abs(expected[k])), (k, v, expected[k])
    assert changed(start, fast) > 1e-4      # the update did something
    assert lrn.num_updates == 4


def options_batch(n, obs, act, seed=0, n_steps=1):
    """A replay batch with the privileged state (asymmetric critics) and, for n-step
    targets, the steps to the bootstrap observation."""
    batch = replay_batch(n, obs, act, seed)
    g = torch.Generator().manual_seed(seed + 1000)
    batch["state"] = torch.randn(n, PRIVILEGED_DIM, generator=g) * 2 + 0.5
    batch["next", "state"] = torch.randn(n, PRIVILEGED_DIM, generator=g) * 2 + 0.5
    if n_steps > 1:
        batch["steps_to_next_obs"] = torch.randint(1, n_steps + 1, (n, 1), generator=g)
    return batch


OPTION_CASES = [   # the named off-policy options of issue 14, alone and together
    ["network.observation_norm=true"],
    ["network.critic_layer_norm=true", "network.critic_hidden_sizes=[96,96,96]"],
    ["network.asymmetric_critic=true"],
    ["optim.n_steps=3"],
    ["optim.polyak=1.0", "network.critic_layer_norm=true"],       # no target networks
    ["network.observation_norm=true", "network.asymmetric_critic=true", "optim.n_steps=5",
     "network.critic_layer_norm=true"],
]


@pytest.mark.parametrize("learner", ["native", "torchrl"])
@pytest.mark.parametrize("algo", ["ddpg", "td3", "sac"])
@pytest.mark.parametrize("extra", OPTION_CASES, ids=lambda e: "+".join(x.split("=")[0].split(".")[-1] for x in e))
def test_off_policy_options_match_torchrl(algo, extra, learner):
    """Each option, on the native path, updates as TorchRL's loss module does on the same batch
    (TD3 with an asymmetric critic: test_td3_asymmetric_critic_reads_the_state)."""
    from quad_mj.rl.normalization import update_observation_norms
    if algo == "td3" and "network.asymmetric_critic=true" in extra:
        pytest.skip("TorchRL's TD3Loss cannot feed its critics the state")
    cfg, today, fast = twins(algo, PITCH, extra)
    n_steps = int(cfg.optim.n_steps)
    lrn = OffPolicyLearner(fast, cfg, learner=learner)
    assert lrn.native == (learner == "native")
    if cfg.network.observation_norm:          # statistics far from (0, 1), as after collection
        stats = options_batch(4096, PITCH["obs"], PITCH["act"], seed=99)
        stats["observation"] = stats["observation"] * 5 - 3
        assert update_observation_norms(today, stats)
        sync(today, fast)
    start = copy.deepcopy(today.loss.state_dict())
    for i in range(4):
        sync(today, fast)
        batch = options_batch(256, PITCH["obs"], PITCH["act"], seed=i, n_steps=n_steps)
        torch.manual_seed(100 + i)
        expected = off_policy_update(today, batch.clone(), cfg, i)
        torch.manual_seed(100 + i)
        lrn.update(batch.clone())
        assert max_diff(today, fast) < 1e-5, (algo, extra, i, max_diff(today, fast))
        for k, v in lrn.stats().items():
            if not (algo == "td3" and k == "loss_actor" and i % 2):
                assert abs(v - expected[k]) <= 1e-5 * max(1.0, abs(expected[k])), (k, v, expected[k])
    assert changed(start, fast) > 1e-4


def test_td3_asymmetric_critic_reads_the_state():
    """TD3 with the privileged state in its critics: the native losses equal the TD3 losses
    written out on TorchRL's own modules (TorchRL's TD3Loss cannot be the reference: it passes
    its critics only the actor's input keys, and the torchrl learner refuses the combination)."""
    from torch.func import functional_call
    extra = ["network.asymmetric_critic=true", "optim.n_steps=3", "network.observation_norm=true",
             "algo.policy_noise=0.0"]
    cfg, agent, _ = twins("td3", PITCH, extra)
    with pytest.raises(ValueError, match="asymmetric_critic with algo=td3"):
        OffPolicyLearner(agent, cfg, learner="torchrl")
    lrn = OffPolicyLearner(agent, cfg)
    assert lrn.native and lrn.critic_key == "state"
    L = agent.loss
    batch = options_batch(256, PITCH["obs"], PITCH["act"], seed=4, n_steps=3)

    def actor(params, obs):
        return functional_call(L.actor_network, dict(params.flatten_keys(".").items()),
                               (TensorDict({"observation": obs}, obs.shape[:1]),))["action"]

    def q(params, member, state, action):
        p = {k: v[member] for k, v in params.flatten_keys(".").items()}
        td = TensorDict({"state": state, "action": action}, state.shape[:1])
        return functional_call(L.qvalue_network, p, (td,))["state_action_value"].squeeze(-1)

    with torch.no_grad():
        nobs, nstate = batch["next", "observation"], batch["next", "state"]
        next_action = actor(L.target_actor_network_params, nobs)
        next_q = torch.minimum(q(L.target_qvalue_network_params, 0, nstate, next_action),
                               q(L.target_qvalue_network_params, 1, nstate, next_action))
        gamma = cfg.optim.gamma ** batch["steps_to_next_obs"].squeeze(-1).float()
        target = batch["next", "reward"].squeeze(-1) + gamma * (~batch["next", "terminated"].squeeze(-1)) * next_q
        expected_critic = sum(((q(L.qvalue_network_params, m, batch["state"], batch["action"]) - target) ** 2).mean()
                              for m in (0, 1))
        expected_actor = -q(L.qvalue_network_params, 0, batch["state"],
                            actor(L.actor_network_params, batch["observation"])).mean()
    lrn.update(batch)
    got = lrn.stats()
    assert abs(got["loss_qvalue"] - float(expected_critic)) <= 1e-5 * abs(float(expected_critic))
    assert abs(got["loss_actor"] - float(expected_actor)) <= 1e-5 * max(1.0, abs(float(expected_actor)))


def test_options_change_what_the_update_computes():
    """The options are not no-ops: each gives another critic loss than the plain TD3 on the
    same batch and start."""
    def critic_loss(extra):
        cfg = load_config(["algo=td3", *PITCH["overrides"], *extra])
        torch.manual_seed(0)
        agent = make_agent("td3", PITCH["obs"], PITCH["act"], cfg)
        lrn = OffPolicyLearner(agent, cfg)
        torch.manual_seed(1)
        lrn.update(options_batch(256, PITCH["obs"], PITCH["act"], seed=3, n_steps=3))
        return lrn.stats()["loss_qvalue"]
    plain = critic_loss([])
    for extra in (["network.asymmetric_critic=true"], ["optim.n_steps=3"], ["network.critic_layer_norm=true"]):
        assert abs(critic_loss(extra) - plain) > 1e-6 * abs(plain), extra


def test_sample_and_update_draws_from_the_buffer():
    from torchrl.data import LazyTensorStorage, ReplayBuffer
    cfg, today, fast = twins("td3", PITCH)
    buf = ReplayBuffer(storage=LazyTensorStorage(10_000), batch_size=256)
    data = replay_batch(5000, PITCH["obs"], PITCH["act"], seed=7)
    data["extra"] = torch.zeros(5000, 3)    # entries the losses do not read are not gathered
    buf.extend(data)
    lrn = OffPolicyLearner(fast, cfg)
    torch.manual_seed(3)
    lrn.sample_and_update(buf, 8)
    assert lrn.num_updates == 8 and set(lrn.stats()) == {"loss_actor", "loss_qvalue"}
    # the same updates on explicitly drawn batches: same indices (one randint of 8 * 256)
    torch.manual_seed(3)
    idx = torch.randint(0, len(buf), (8 * 256,)).split(256)
    for i, j in enumerate(idx):
        off_policy_update(today, data[j].clone(), cfg, i)
    assert max_diff(today, fast) < 1e-5


def ppo_batch(agent, drones=16, steps=32, obs=20, seed=0):
    g = torch.Generator().manual_seed(seed)
    o = torch.randn(drones, steps, obs, generator=g)
    with torch.no_grad():
        td = agent.collector_policy(TensorDict({"observation": o}, [drones, steps]))
    done = torch.rand(drones, steps, 1, generator=g) < 0.05
    td["next"] = TensorDict({"observation": torch.randn(drones, steps, obs, generator=g),
                             "reward": torch.randn(drones, steps, 1, generator=g),
                             "done": done, "terminated": done & (torch.rand(drones, steps, 1, generator=g) < 0.5),
                             "truncated": torch.zeros(drones, steps, 1, dtype=torch.bool)}, [drones, steps])
    td["collector", "traj_ids"] = torch.zeros(drones, steps, dtype=torch.long)
    td["state"] = torch.randn(drones, steps, PRIVILEGED_DIM, generator=g)           # for an asymmetric critic
    td["next", "state"] = torch.randn(drones, steps, PRIVILEGED_DIM, generator=g)
    return td


@pytest.mark.parametrize("learner", ["native", "torchrl"])
@pytest.mark.parametrize("extra,tol", [
    (["algo.epochs=1", "algo.minibatch_size=512"], ATOL),            # one minibatch step
    (["algo.minibatch_size=128"], 1e-4),                             # 2 epochs x 4 minibatches
    (["algo.minibatch_size=128", "algo.entropy_coeff=0.01", "optim.max_grad_norm=0.5"], 1e-4),
    (["algo.minibatch_size=128", "network.asymmetric_critic=true"], 1e-4),   # the critic reads "state"
])
def test_ppo_update_matches_today(extra, tol, learner):
    extra = [*extra, "algo.epochs=2"] if "algo.epochs=1" not in extra else extra
    cfg, today, fast = twins("ppo", GOAL3D, extra)
    lrn = PPOLearner(fast, cfg, learner=learner)
    data = ppo_batch(today)
    torch.manual_seed(5)
    expected = ppo_update(today, data.clone(), cfg)
    torch.manual_seed(5)
    got = lrn.update(data.clone())
    assert max_diff(today, fast) < tol
    assert set(got) == set(expected)
    for k in got:
        assert abs(got[k] - expected[k]) <= 1e-4 * max(1.0, abs(expected[k])), (k, got[k], expected[k])


def test_checkpoints_keep_loading():
    """loss and optimizer state dicts written after fast updates load into a fresh agent."""
    cfg, _, fast = twins("sac", PITCH)
    lrn = OffPolicyLearner(fast, cfg)
    for i in range(3):
        lrn.update(replay_batch(256, PITCH["obs"], PITCH["act"], seed=i))
    fresh = make_agent("sac", PITCH["obs"], PITCH["act"], cfg)
    fresh.loss.load_state_dict(fast.loss.state_dict())
    for k, o in fresh.optimizers.items():
        o.load_state_dict(fast.optimizers[k].state_dict())
    assert max_diff(fresh, fast) == 0.0
    off_policy_update(fresh, replay_batch(256, PITCH["obs"], PITCH["act"], seed=9), cfg, 3)   # still steps


def test_compiled_native_update_runs():
    cfg, today, fast = twins("td3", PITCH)
    lrn = OffPolicyLearner(fast, cfg, compile="eager")     # dynamo only: quick to build
    for i in range(2):
        lrn.update(replay_batch(256, PITCH["obs"], PITCH["act"], seed=i))
    assert set(lrn.stats()) == {"loss_actor", "loss_qvalue"}


@pytest.mark.parametrize("setting,algo", [(PITCH, "sac"), (GOAL3D, "ppo")])
def test_tanh_normal_steps_match_torchrl(setting, algo):
    """The learner's TanhNormal steps (trivial bounds for SAC, action_limit for PPO) equal
    TorchRL's TanhNormal: same samples, same log-probabilities, same gradients."""
    from torchrl.objectives.sac import compute_rsample_log_prob

    from quad_mj.rl.updates import _StochasticActor
    cfg = load_config([f"algo={algo}", *setting["overrides"]])
    agent = make_agent(algo, setting["obs"], setting["act"], cfg)
    actor = _StochasticActor(agent.loss.actor_network, agent.loss.actor_network_params)
    assert actor.transform is not None
    obs = torch.randn(512, setting["obs"]) * 3
    torch.manual_seed(0)
    a1, lp1 = actor.rsample_and_log_prob(obs)
    torch.manual_seed(0)
    a2, lp2 = compute_rsample_log_prob(actor.dist(obs))
    assert torch.equal(a1, a2) and torch.equal(lp1, lp2)
    g1 = torch.autograd.grad(lp1.sum(), actor.mlp.layers[0][0])[0]
    g2 = torch.autograd.grad(lp2.sum(), actor.mlp.layers[0][0])[0]
    assert torch.allclose(g1, g2, rtol=1e-6, atol=1e-7)
    stored = a1.detach()
    with torch.no_grad():
        z, c = actor.score_parts(stored)
    assert torch.equal(actor.log_prob(obs, z, c), actor.dist(obs).log_prob(stored))


def test_default_is_native_and_unsupported_losses_fall_back():
    from torchrl.objectives import ValueEstimators
    cfg, today, fast = twins("td3", PITCH)
    assert OffPolicyLearner(fast, cfg).native             # optim.learner defaults to auto
    cfg, today, fast = twins("ddpg", PITCH)
    for agent in (today, fast):                           # a loss the native path does not cover
        agent.loss.make_value_estimator(ValueEstimators.TD1, gamma=cfg.optim.gamma)
    with pytest.warns(UserWarning, match="native loss does not cover"):
        lrn = OffPolicyLearner(fast, cfg)
    assert not lrn.native
    with pytest.raises(NotImplementedError):
        OffPolicyLearner(fast, cfg, learner="native")
    batch = replay_batch(256, PITCH["obs"], PITCH["act"])
    off_policy_update(today, batch.clone(), cfg, 0)
    lrn.update(batch.clone())
    assert max_diff(today, fast) < ATOL


@pytest.mark.slow
def test_compiled_updates_match_today():
    """torch.compile'd native losses (Inductor) give the same update (DDPG: no random draws)."""
    cfg, today, fast = twins("ddpg", PITCH)
    lrn = OffPolicyLearner(fast, cfg, compile=True)
    for i in range(2):
        sync(today, fast)
        batch = replay_batch(256, PITCH["obs"], PITCH["act"], seed=i)
        off_policy_update(today, batch.clone(), cfg, i)
        lrn.update(batch.clone())
        assert max_diff(today, fast) < ATOL
    cfg, today, fast = twins("ppo", GOAL3D, ["algo.epochs=1", "algo.minibatch_size=512"])
    lrn = PPOLearner(fast, cfg, compile=True)
    data = ppo_batch(today)
    torch.manual_seed(5)
    ppo_update(today, data.clone(), cfg)
    torch.manual_seed(5)
    lrn.update(data.clone())
    assert max_diff(today, fast) < ATOL


@pytest.mark.parametrize("algo", ["td3", "ddpg", "sac"])
def test_direct_adam_steps_as_torchs_adam_bit_for_bit(algo):
    """The learner's DirectAdam (torch.autograd.grad into one fused Adam kernel call) against the
    same learner through zero_grad, backward and each optimizer's step(): 12 updates from the
    same start on the same batches and random draws leave every parameter, target, Adam moment
    and step count bit-equal, across a learning-rate change and an optimizer state_dict round
    trip (a resume) half-way; the first step, which creates the state, included."""
    from quad_mj.rl.updates import DirectAdam
    cfg, plain, direct = twins(algo, PITCH, [])
    slow = OffPolicyLearner(plain, cfg, learner="native")
    slow._direct = None
    fast = OffPolicyLearner(direct, cfg, learner="native")
    assert isinstance(fast._direct, DirectAdam)
    for i in range(12):
        if i == 6:
            for agent in (plain, direct):
                for o in agent.optimizers.values():
                    o.load_state_dict(copy.deepcopy(o.state_dict()))
                    _use_fused_adam([o])
                    for g in o.param_groups:
                        g["lr"] = 3e-4
        batch = replay_batch(256, PITCH["obs"], PITCH["act"], seed=i)
        for lrn in (slow, fast):
            torch.manual_seed(100 + i)
            lrn.update(batch.clone())
    sa, sb = plain.loss.state_dict(), direct.loss.state_dict()
    for k in sa:
        assert torch.equal(sa[k], sb[k]), k
    for name, o in plain.optimizers.items():
        sa, sb = o.state_dict()["state"], direct.optimizers[name].state_dict()["state"]
        assert sa.keys() == sb.keys() and len(sa) > 0
        for idx in sa:
            for key in ("step", "exp_avg", "exp_avg_sq"):
                assert torch.equal(sa[idx][key], sb[idx][key]), (name, idx, key)
    assert float(next(iter(plain.optimizers["critic"].state.values()))["step"]) == 12
    assert all(p.grad is None for o in direct.optimizers.values() for g in o.param_groups for p in g["params"])


def test_direct_adam_is_not_used_where_it_does_not_apply():
    """Gradient clipping reads .grad, and an optimizer with amsgrad is not the fused kernel
    DirectAdam calls: both keep PyTorch's own step."""
    from quad_mj.rl.updates import DirectAdam
    cfg, _, agent = twins("td3", PITCH, ["optim.max_grad_norm=0.5"])
    assert OffPolicyLearner(agent, cfg)._direct is None
    opt = torch.optim.Adam([torch.zeros(3, requires_grad=True)], amsgrad=True, fused=True)
    assert not DirectAdam.covers(opt)
    with pytest.raises(ValueError, match="does not cover"):
        DirectAdam([opt])
