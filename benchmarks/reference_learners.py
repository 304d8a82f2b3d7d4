"""Yardsticks of the learner (:mod:`quad_mj.rl.updates`), for benchmarks and tests.

* The update the trainer ran with TorchRL's objectives called as they are
  (:func:`torchrl_off_policy_update`, :func:`torchrl_ppo_update`): the native losses of
  ``updates.py`` are held to it (tests/test_updates.py).
* Hand-written PyTorch updates of the same networks and batch, CleanRL style (:class:`HandTD3`
  (DDPG too), :class:`HandSAC`, :class:`HandPPO`): what an update costs without a framework; every
  learner speed is reported as a ratio to them (``quad-mj bench``, benchmarks/bench_updates.py).
* Batches shaped as the collector writes them (:func:`collector_like`, :func:`ppo_data`).
"""

from __future__ import annotations

import copy
import statistics
import time

import torch
import torch.nn.functional as F
from tensordict import TensorDict
from torch import nn
from torch.utils.flop_counter import FlopCounterMode
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.envs.utils import ExplorationType, set_exploration_type

from quad_mj.envs.core import PRIVILEGED_DIM
from quad_mj.rl.agents import make_agent, numpy_policy
from quad_mj.rl.config import load_config, train_task
from quad_mj.rl.updates import OffPolicyLearner, PPOLearner

# ---- data -------------------------------------------------------------------------------------

def collector_like(n: int, obs: int, act: int, gen: torch.Generator):
    """``n`` transitions with every entry (and dtype) the quad_mj collector writes."""

    def b(*s):
        return torch.zeros(n, *s, dtype=torch.bool)

    def i(*s):
        return torch.zeros(n, *s, dtype=torch.long)

    def f(*s):
        return torch.randn(n, *s, generator=gen)

    terminated = torch.rand(n, 1, generator=gen) < 0.01
    nxt = TensorDict(done=terminated.clone(), end_reason=i(1), episode_reward=f(1), is_init=b(1),
                     observation=f(obs), reward=f(1) * 0.01, success=b(1), terminated=terminated,
                     truncated=b(1), batch_size=[n])
    return TensorDict(action=(torch.rand(n, act, generator=gen) * 2 - 1),
                      collector=TensorDict(traj_ids=i(), batch_size=[n]),
                      done=b(1), end_reason=i(1), episode_reward=f(1), is_init=b(1), next=nxt,
                      observation=f(obs), param=f(act), success=b(1), terminated=b(1), truncated=b(1),
                      batch_size=[n])


def ppo_data(agent, drones: int, steps: int, obs: int, gen: torch.Generator):
    """A collected PPO batch ``[drones, steps]``: the policy's actions and log-probs on random
    observations, with the collector's other entries (and the privileged ``state`` when the
    agent's critic reads it: ``network.asymmetric_critic``)."""
    flat = collector_like(drones * steps, obs, 1, gen).exclude("action", "param")
    if "state" in agent.loss.critic_network.in_keys:
        flat["state"] = torch.randn(drones * steps, PRIVILEGED_DIM, generator=gen)
        flat["next", "state"] = torch.randn(drones * steps, PRIVILEGED_DIM, generator=gen)
    with torch.no_grad():
        out = agent.collector_policy(TensorDict(observation=flat["observation"], batch_size=flat.batch_size))
    flat.update(out.select("action", "action_log_prob", "loc", "scale"))
    done = torch.rand(drones * steps, 1, generator=gen) < 0.02
    flat["next", "done"], flat["next", "terminated"] = done, done & (torch.rand(drones * steps, 1, generator=gen) < 0.5)
    return flat.reshape(drones, steps)


# ---- TorchRL's objectives as they are: the trainer's update before quad_mj.rl.updates ---------

def _step(optimizer, loss, params, max_grad_norm):
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    if max_grad_norm:
        torch.nn.utils.clip_grad_norm_(params, max_grad_norm)
    optimizer.step()


def torchrl_off_policy_update(agent, batch, cfg, update_index: int) -> dict:
    """One gradient update of DDPG, TD3 or SAC on a replay batch through ``agent.loss(batch)``;
    returns the losses."""
    losses = agent.loss(batch)
    opt, clip = agent.optimizers, cfg.optim.max_grad_norm
    critic_key = "loss_value" if agent.algo == "ddpg" else "loss_qvalue"
    if agent.algo == "sac":
        total = losses["loss_actor"] + losses["loss_qvalue"] + losses["loss_alpha"]
        for o in opt.values():
            o.zero_grad(set_to_none=True)
        total.backward()
        if clip:
            for o in opt.values():
                torch.nn.utils.clip_grad_norm_([p for g in o.param_groups for p in g["params"]], clip)
        for o in opt.values():
            o.step()
        agent.target_updater.step()
    else:
        update_actor = agent.algo == "ddpg" or update_index % cfg.algo.policy_delay == 0
        l2 = cfg.optim.actor_preactivation_l2
        if update_actor and l2:
            param = agent.actor(batch.select("observation").clone())["param"]
            losses["loss_actor"] = losses["loss_actor"] + l2 * param.pow(2).mean()
        critic_params = [p for g in opt["critic"].param_groups for p in g["params"]]
        actor_params = [p for g in opt["actor"].param_groups for p in g["params"]]
        opt["critic"].zero_grad(set_to_none=True)
        opt["actor"].zero_grad(set_to_none=True)
        if update_actor:
            (losses[critic_key] + losses["loss_actor"]).backward()
        else:
            losses[critic_key].backward()
        if clip:
            torch.nn.utils.clip_grad_norm_(critic_params, clip)
            torch.nn.utils.clip_grad_norm_(actor_params, clip)
        opt["critic"].step()
        if update_actor:
            opt["actor"].step()
            agent.target_updater.step()
    return {k: float(v.detach().mean()) for k, v in losses.items() if k.startswith("loss")}


def torchrl_ppo_update(agent, data, cfg) -> dict:
    """One PPO iteration (GAE, epochs x minibatches) through ``agent.loss(minibatch)``."""
    with torch.no_grad():
        data = agent.advantage(data)
    flat = data.reshape(-1)
    n, mb = flat.shape[0], cfg.algo.minibatch_size
    stats = {}
    for _ in range(cfg.algo.epochs):
        for idx in torch.randperm(n).split(mb):
            losses = agent.loss(flat[idx])
            total = losses["loss_objective"] + losses["loss_critic"]
            if "loss_entropy" in losses.keys():
                total = total + losses["loss_entropy"]
            _step(agent.optimizers["all"], total, agent.loss.parameters(), cfg.optim.max_grad_norm)
            stats = {k: float(v.detach().mean()) for k, v in losses.items() if k.startswith("loss")}
    return stats


# ---- hand-written baselines (CleanRL style): the yardstick --------------------------------------

def mlp(i: int, o: int, hidden) -> nn.Sequential:
    layers, d = [], i
    for h in hidden:
        layers += [nn.Linear(d, h), nn.ReLU()]
        d = h
    return nn.Sequential(*layers, nn.Linear(d, o))


class HandBuffer:
    """Contiguous tensors; a batch is ``randint`` + one gather per tensor."""

    def __init__(self, td, batch_size):
        self.o, self.a = td["observation"], td["action"]
        self.r, self.o2 = td["next", "reward"], td["next", "observation"]
        self.d = td["next", "terminated"].float()
        self.n, self.bs = self.o.shape[0], batch_size

    def sample(self):
        i = torch.randint(0, self.n, (self.bs,))
        return self.o[i], self.a[i], self.r[i], self.o2[i], self.d[i]


def polyak(net, target, tau):
    with torch.no_grad():
        for p, tp in zip(net.parameters(), target.parameters()):
            tp.lerp_(p, tau)


class HandTD3:
    """CleanRL td3_continuous_action.py (DDPG: one critic, no target noise, actor every step)."""

    def __init__(self, obs, act, cfg, ddpg=False):
        h, lr = list(cfg.network.hidden_sizes), cfg.optim.lr
        self.ddpg, self.gamma, self.tau = ddpg, cfg.optim.gamma, cfg.optim.polyak
        self.delay = 1 if ddpg else cfg.algo.policy_delay
        self.noise, self.clip = (0.0, 0.0) if ddpg else (cfg.algo.policy_noise, cfg.algo.noise_clip)
        self.actor, self.q1, self.q2 = mlp(obs, act, h), mlp(obs + act, 1, h), mlp(obs + act, 1, h)
        self.actor_t, self.q1_t, self.q2_t = (copy.deepcopy(m) for m in (self.actor, self.q1, self.q2))
        critics = list(self.q1.parameters()) + ([] if ddpg else list(self.q2.parameters()))
        self.q_opt = torch.optim.Adam(critics, lr=lr)
        self.a_opt = torch.optim.Adam(self.actor.parameters(), lr=lr)
        self.step = 0

    def critic_step(self, o, a, r, o2, d):
        with torch.no_grad():
            a2 = torch.tanh(self.actor_t(o2))
            if not self.ddpg:
                a2 = (a2 + (torch.randn_like(a) * self.noise).clamp(-self.clip, self.clip)).clamp(-1, 1)
            x2 = torch.cat([o2, a2], 1)
            q2 = self.q1_t(x2) if self.ddpg else torch.min(self.q1_t(x2), self.q2_t(x2))
            y = r + self.gamma * (1 - d) * q2
        x = torch.cat([o, a], 1)
        q_loss = F.mse_loss(self.q1(x), y) + (0 if self.ddpg else F.mse_loss(self.q2(x), y))
        self.q_opt.zero_grad()
        q_loss.backward()
        self.q_opt.step()

    def actor_step(self, o):
        actor_loss = -self.q1(torch.cat([o, torch.tanh(self.actor(o))], 1)).mean()
        self.a_opt.zero_grad()
        actor_loss.backward()
        self.a_opt.step()
        polyak(self.actor, self.actor_t, self.tau)
        polyak(self.q1, self.q1_t, self.tau)
        if not self.ddpg:
            polyak(self.q2, self.q2_t, self.tau)

    def update(self, o, a, r, o2, d):
        self.critic_step(o, a, r, o2, d)
        if self.step % self.delay == 0:
            self.actor_step(o)
        self.step += 1

    def compile(self):
        self.critic_step, self.actor_step = torch.compile(self.critic_step), torch.compile(self.actor_step)
        return self


class HandSAC:
    """CleanRL sac_continuous_action.py (softplus scale, alpha auto-tuned, actor every step)."""

    def __init__(self, obs, act, cfg):
        h, lr = list(cfg.network.hidden_sizes), cfg.optim.lr
        self.gamma, self.tau, self.target_entropy = cfg.optim.gamma, cfg.optim.polyak, -float(act)
        self.actor, self.q1, self.q2 = mlp(obs, 2 * act, h), mlp(obs + act, 1, h), mlp(obs + act, 1, h)
        self.q1_t, self.q2_t = copy.deepcopy(self.q1), copy.deepcopy(self.q2)
        self.log_alpha = torch.zeros(1, requires_grad=True)
        self.q_opt = torch.optim.Adam(list(self.q1.parameters()) + list(self.q2.parameters()), lr=lr)
        self.a_opt = torch.optim.Adam(self.actor.parameters(), lr=lr)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=lr)

    def sample(self, o):
        loc, s = self.actor(o).chunk(2, -1)
        scale = F.softplus(s) + 1e-4
        u = loc + scale * torch.randn_like(loc)
        a = torch.tanh(u)
        log_prob = torch.distributions.Normal(loc, scale).log_prob(u) - torch.log(1 - a.pow(2) + 1e-6)
        return a, log_prob.sum(-1, keepdim=True)

    def update(self, o, a, r, o2, d):
        alpha = self.log_alpha.exp().detach()
        with torch.no_grad():
            a2, lp2 = self.sample(o2)
            x2 = torch.cat([o2, a2], 1)
            y = r + self.gamma * (1 - d) * (torch.min(self.q1_t(x2), self.q2_t(x2)) - alpha * lp2)
        x = torch.cat([o, a], 1)
        q_loss = F.mse_loss(self.q1(x), y) + F.mse_loss(self.q2(x), y)
        self.q_opt.zero_grad()
        q_loss.backward()
        self.q_opt.step()
        pi, lp = self.sample(o)
        xp = torch.cat([o, pi], 1)
        actor_loss = (alpha * lp - torch.min(self.q1(xp), self.q2(xp))).mean()
        self.a_opt.zero_grad()
        actor_loss.backward()
        self.a_opt.step()
        alpha_loss = (-self.log_alpha.exp() * (lp.detach() + self.target_entropy)).mean()
        self.alpha_opt.zero_grad()
        alpha_loss.backward()
        self.alpha_opt.step()
        polyak(self.q1, self.q1_t, self.tau)
        polyak(self.q2, self.q2_t, self.tau)

    def compile(self):
        self.update = torch.compile(self.update)
        return self


class HandPPO:
    """CleanRL ppo_continuous_action.py: GAE loop over time, epochs x shuffled minibatches.
    ``critic_obs``: the critic's input size where it differs from the actor's (an asymmetric
    critic); :func:`hand_ppo_inputs` then passes the critic's inputs last."""

    def __init__(self, obs, act, cfg, critic_obs: int | None = None):
        h = list(cfg.network.hidden_sizes)
        self.actor, self.critic = mlp(obs, 2 * act, h), mlp(critic_obs or obs, 1, h)
        self.opt = torch.optim.Adam(list(self.actor.parameters()) + list(self.critic.parameters()), lr=cfg.optim.lr)
        a = cfg.algo
        self.gamma, self.lam, self.clip, self.vf = cfg.optim.gamma, a.gae_lambda, a.clip_epsilon, a.critic_coeff
        self.epochs, self.mb = a.epochs, a.minibatch_size

    def minibatch(self, o, u, old_lp, adv, ret, c=None):
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        loc, s = self.actor(o).chunk(2, -1)
        lp = torch.distributions.Normal(loc, F.softplus(s) + 1e-4).log_prob(u).sum(-1)
        ratio = (lp - old_lp).exp()
        pg_loss = torch.max(-adv * ratio, -adv * ratio.clamp(1 - self.clip, 1 + self.clip)).mean()
        v_loss = self.vf * (self.critic(o if c is None else c).squeeze(-1) - ret).pow(2).mean()
        self.opt.zero_grad()
        (pg_loss + v_loss).backward()
        self.opt.step()

    def update(self, o, u, old_lp, r, o2, term, done, c=None, c2=None, step=None):
        step = step or self.minibatch
        with torch.no_grad():
            v, v2 = self.critic(o if c is None else c).squeeze(-1), self.critic(o2 if c2 is None else c2).squeeze(-1)
            adv, last = torch.zeros_like(r), torch.zeros_like(r[:, 0])
            for t in reversed(range(r.shape[1])):
                delta = r[:, t] + self.gamma * v2[:, t] * (1 - term[:, t]) - v[:, t]
                last = delta + self.gamma * self.lam * (1 - done[:, t]) * last
                adv[:, t] = last
            ret = adv + v
        n = r.numel()
        flat = [x.reshape(n, *x.shape[2:]) for x in (o, u, old_lp, adv, ret) + (() if c is None else (c,))]
        for _ in range(self.epochs):
            for idx in torch.randperm(n).split(self.mb):
                step(*(x[idx] for x in flat))


def hand_ppo_inputs(data, action_limit):
    """The hand-written PPO's view of a batch: pre-tanh actions, float flags."""
    u = torch.atanh((data["action"] / action_limit).clamp(-0.999999, 0.999999))
    n = data["next"]
    critic = (data["state"], n["state"]) if "state" in data.keys() else ()
    return (data["observation"], u, data["action_log_prob"], n["reward"].squeeze(-1), n["observation"],
            n["terminated"].squeeze(-1).float(), n["done"].squeeze(-1).float(), *critic)



# ---- the learner against the hand-written update (quad-mj bench) ------------------------------

LEARNER_SETTINGS = {"ddpg": (["task=pitch", "profile=fast_pitch"], 16, 2),
                    "td3": (["task=pitch", "profile=fast_pitch"], 16, 2),
                    "sac": (["task=pitch", "profile=fast_pitch"], 16, 2),
                    "ppo": (["task=goal3d", "profile=fast3d"], 20, 4)}
"""algo -> (config overrides, observation size, action size): the recipes the bench measures."""


def timed_rate(fn, per_call: int, min_s: float) -> float:
    """Calls of ``fn`` for at least ``min_s`` seconds: ``per_call`` units per call, per second."""
    calls, t0 = 0, time.perf_counter()
    while True:
        fn()
        calls += 1
        dt = time.perf_counter() - t0
        if dt >= min_s:
            return calls * per_call / dt


# ---- the physical limit: an update's matmul FLOPs at this machine's matmul rate ---------------

def update_flops(fn, units: int = 1) -> float:
    """Matmul FLOPs per unit of ``fn()``: what :class:`torch.utils.flop_counter.FlopCounterMode`
    counts (2 per multiply-add of every mm, addmm, bmm and baddbmm, in the forward and the
    backward pass). Elementwise work (activations, LayerNorm, Adam) is not counted: it is a
    fraction of a percent of the arithmetic of these networks."""
    with FlopCounterMode(display=False) as counter:
        fn()
    return counter.get_total_flops() / units


def matmul_rate(m: int, k: int, n: int, min_s: float = 0.5, repeats: int = 3) -> float:
    """FLOP/s of one ``[m, k] @ [k, n]`` float32 matmul on this machine, at the current torch
    thread count (the median of ``repeats`` timed blocks of at least ``min_s`` s)."""
    gen = torch.Generator().manual_seed(0)
    a, b = torch.randn(m, k, generator=gen), torch.randn(k, n, generator=gen)
    out = torch.empty(m, n)
    torch.mm(a, b, out=out)
    return 2.0 * m * k * n * statistics.median(timed_rate(lambda: torch.mm(a, b, out=out), 1, min_s)
                                               for _ in range(repeats))


def flop_limit(fn, units: int, batch: int, width: int, min_s: float = 0.5) -> dict:
    """The update's FLOPs per unit and the time they take at the measured rate of a
    ``[batch, width] @ [width, width]`` matmul (the shape of the update's hidden layers):
    ``{"mflop": ..., "matmul_gflops": ..., "limit_us": ...}``."""
    flops, rate = update_flops(fn, units), matmul_rate(batch, width, width, min_s)
    return {"mflop": flops / 1e6, "matmul_gflops": rate / 1e9, "limit_us": flops / rate * 1e6}


STAGE3_OFF_POLICY = ("ddpg", "td3", "sac")
"""The Stage 3 off-policy learners of ``profile=fast3d`` (its ``per_algo`` block: [128, 128] actor,
wider LayerNorm critics on the privileged state, observation normalization, 3-step returns)."""


def stage3_replay(obs: int, act: int, n: int = 100_000, n_steps: int = 3) -> ReplayBuffer:
    """``n`` random transitions as the Stage 3 off-policy collector writes them: the entries of
    :func:`collector_like`, the privileged state an asymmetric critic reads, and the n-step
    spacing of ``optim.n_steps``."""
    gen = torch.Generator().manual_seed(0)
    data = collector_like(n, obs, act, gen)
    data["state"] = torch.randn(n, PRIVILEGED_DIM, generator=gen)
    data["next", "state"] = torch.randn(n, PRIVILEGED_DIM, generator=gen)
    data["steps_to_next_obs"] = torch.full((n, 1), n_steps, dtype=torch.long)
    buffer = ReplayBuffer(storage=LazyTensorStorage(n), batch_size=256)
    buffer.extend(data)
    return buffer


def widest_layer(cfg) -> int:
    """The widest hidden layer of the actor and critics of ``cfg`` (the FLOP limit's matmul width)."""
    return max(list(cfg.network.hidden_sizes) + list(cfg.network.critic_hidden_sizes or []))


def stage3_learner_rows(min_s: float = 0.5, repeats: int = 5, algos=STAGE3_OFF_POLICY) -> list[dict]:
    """Updates/s of the trainer's Stage 3 off-policy learners against their FLOP limit: the
    update's matmul FLOPs (:func:`update_flops`) at the matmul rate of this machine
    (:func:`matmul_rate` at the update's batch and widest layer, the same threads), measured in
    this process. There is no hand-written update of these networks (LayerNorm twin critics,
    normalized inputs, n-step targets), so the limit is the baseline."""
    rows = []
    for algo in algos:
        cfg = load_config([f"algo={algo}", "task=goal3d", "profile=fast3d"])
        task = train_task(cfg)
        agent = make_agent(algo, task.observation_dim, task.action_dim, cfg)
        learner = OffPolicyLearner(agent, cfg)
        buffer = stage3_replay(task.observation_dim, task.action_dim, n_steps=int(cfg.optim.n_steps))
        learner.sample_and_update(buffer, 8)
        width = widest_layer(cfg)
        limit = flop_limit(lambda: learner.sample_and_update(buffer, 4), 4, int(cfg.optim.batch_size), width, min_s)
        rate = statistics.median(timed_rate(lambda: learner.sample_and_update(buffer, 16), 16, min_s)
                                 for _ in range(repeats))
        us = 1e6 / rate
        rows.append({"what": f"{algo} goal3d profile=fast3d learner", "N": int(cfg.optim.batch_size),
                     "threads": torch.get_num_threads(), "rate": rate, "unit": "updates/s",
                     "baseline": "FLOP limit (matmul FLOPs at the measured matmul rate)",
                     "baseline_rate": 1e6 / limit["limit_us"], "ratio": rate * limit["limit_us"] / 1e6,
                     "us_per_update": us, "limit_us": limit["limit_us"], "x_limit": us / limit["limit_us"],
                     "note": f"{limit['mflop']:.1f} MFLOP per update at {limit['matmul_gflops']:.1f} GFLOP/s "
                             f"([{int(cfg.optim.batch_size)}, {width}] @ [{width}, {width}])"})
    return rows


def learner_rows(min_s: float = 0.5, repeats: int = 5, algos=("ddpg", "td3", "sac", "ppo")) -> list[dict]:
    """Updates/s of the trainer's learner (and of TorchRL's objectives called as they are) over
    the hand-written update of the same networks and batch, measured round-robin in this process."""
    rows = []
    gen = torch.Generator().manual_seed(0)
    for algo in algos:
        overrides, obs, act = LEARNER_SETTINGS[algo]
        cfg = load_config([f"algo={algo}", *overrides])
        if algo == "ppo":
            agent, plain = (make_agent(algo, obs, act, cfg) for _ in range(2))
            data = ppo_data(agent, int(cfg.env.num_envs), int(cfg.algo.steps_per_env), obs, gen)
            critic_obs = PRIVILEGED_DIM if "state" in data.keys() else None
            learner, hand = PPOLearner(agent, cfg), HandPPO(obs, act, cfg, critic_obs)
            hand_in = hand_ppo_inputs(data, float(cfg.network.action_limit[-1]) if cfg.network.action_limit else 1.0)
            fns = {"hand": lambda: hand.update(*hand_in), "learner": lambda: learner.update(data.clone()),
                   "torchrl": lambda: torchrl_ppo_update(plain, data.clone(), cfg)}
            per_call, unit = 1, "iterations/s"
        else:
            agent, plain = (make_agent(algo, obs, act, cfg) for _ in range(2))
            buffer = ReplayBuffer(storage=LazyTensorStorage(100_000), batch_size=int(cfg.optim.batch_size))
            buffer.extend(collector_like(100_000, obs, act, gen))
            learner = OffPolicyLearner(agent, cfg)
            hand = HandSAC(obs, act, cfg) if algo == "sac" else HandTD3(obs, act, cfg, ddpg=algo == "ddpg")
            hand_buffer = HandBuffer(buffer.storage[:len(buffer)], int(cfg.optim.batch_size))
            per_call, unit = 64, "updates/s"
            counter = [0]

            def torchrl_updates():
                for _ in range(per_call):
                    torchrl_off_policy_update(plain, buffer.sample(), cfg, counter[0])
                    counter[0] += 1

            def hand_updates():
                for _ in range(per_call):
                    hand.update(*hand_buffer.sample())
            fns = {"hand": hand_updates, "learner": lambda: learner.sample_and_update(buffer, per_call),
                   "torchrl": torchrl_updates}
        for fn in fns.values():
            fn()
        rates = {name: [] for name in fns}
        for _ in range(repeats):
            for name, fn in fns.items():
                rates[name].append(timed_rate(fn, per_call, min_s))
        r = {name: statistics.median(v) for name, v in rates.items()}
        batch = int(cfg.optim.batch_size if algo != "ppo" else cfg.algo.minibatch_size)
        # time per gradient step: a PPO iteration is epochs x minibatches of them
        steps = 1 if algo != "ppo" else int(cfg.algo.epochs) * -(-int(cfg.env.num_envs) * int(cfg.algo.steps_per_env)
                                                                 // batch)
        limit = flop_limit(fns["learner"], per_call * steps, batch, widest_layer(cfg), min_s)
        for name, what in (("learner", "trainer's learner (quad_mj.rl.updates)"),
                           ("torchrl", "TorchRL objectives as they are")):
            us = 1e6 / (r[name] * steps)
            rows.append({"what": f"{algo} {what}", "N": batch,
                         "threads": torch.get_num_threads(), "rate": r[name], "unit": unit,
                         "baseline": "hand-written PyTorch update", "baseline_rate": r["hand"],
                         "ratio": r[name] / r["hand"], "us_per_update": us, "limit_us": limit["limit_us"],
                         "x_limit": us / limit["limit_us"],
                         "note": f"{limit['mflop']:.1f} MFLOP per gradient step at {limit['matmul_gflops']:.1f} "
                                 f"GFLOP/s; the hand-written update {1e6 / (r['hand'] * steps):,.0f} us"
                                 + (f"; an iteration is {steps} minibatch steps" if steps > 1 else "")})
    return rows


def collector_policy_rows(min_s: float = 0.5, repeats: int = 5, drones: int = 128) -> list[dict]:
    """Policy calls/s of the collectors' stochastic policy (PPO ``fast3d``: the fused
    :class:`~quad_mj.rl.agents.TanhNormalSampler`) and of the evaluation's deterministic numpy
    policy, each against TorchRL's ``ProbabilisticActor`` doing the same, round-robin here."""
    cfg = load_config(["algo=ppo", "task=goal3d", "profile=fast3d"])
    agent = make_agent("ppo", 20, 4, cfg)
    obs = torch.randn(drones, 20, generator=torch.Generator().manual_seed(0))
    obs_np = obs.numpy()
    fast_eval = numpy_policy(agent.actor)

    def actor_eval():
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            agent.actor(TensorDict(observation=obs, batch_size=[drones]))["action"].numpy()

    fns = {"sample": lambda: agent.collector_policy(TensorDict(observation=obs, batch_size=[drones])),
           "sample_actor": lambda: agent.actor(TensorDict(observation=obs, batch_size=[drones])),
           "eval": lambda: fast_eval(obs_np), "eval_actor": actor_eval}
    with torch.no_grad():
        for fn in fns.values():
            fn()
        rates = {name: [] for name in fns}
        for _ in range(repeats):
            for name, fn in fns.items():
                rates[name].append(timed_rate(fn, 1, min_s))
    r = {name: statistics.median(v) for name, v in rates.items()}
    return [{"what": "ppo collector policy (TanhNormalSampler)", "N": drones, "threads": torch.get_num_threads(),
             "rate": r["sample"], "unit": "calls/s", "baseline": "TorchRL ProbabilisticActor, sampling",
             "baseline_rate": r["sample_actor"], "ratio": r["sample"] / r["sample_actor"]},
            {"what": "ppo evaluation policy (numpy_policy)", "N": drones, "threads": torch.get_num_threads(),
             "rate": r["eval"], "unit": "calls/s", "baseline": "TorchRL ProbabilisticActor, deterministic",
             "baseline_rate": r["eval_actor"], "ratio": r["eval"] / r["eval_actor"]}]
