"""The off-policy options of issue 14, off by default: n-step returns, observation
normalization, critic LayerNorm and width, asymmetric critics, against independent
computations (a Python loop over the time steps, numpy moments) and end to end in training.
Also how options are read: every default in experiments/ only, a missing key an error naming it,
configs of older versions migrated by checkpoint.IMPLIED_BY_OLDER_CONFIGS."""

from __future__ import annotations

import ast
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict

from quad_mj.envs.core import PRIVILEGED_DIM
from quad_mj.rl import checkpoint as ckpt
from quad_mj.rl.agents import make_agent, numpy_policy
from quad_mj.rl.config import airframe_of, load_config, train_task, validate
from quad_mj.rl.config_keys import MissingConfigKey, reference_files, required_keys
from quad_mj.rl.normalization import ObservationNorm, merge_moments, norms_of, update_observation_norms
from quad_mj.rl.nstep import n_step_indices, n_step_transitions
from quad_mj.rl.train import set_threads, train
from quad_mj.rl.updates import OffPolicyLearner, learner_options

from test_training import tiny


def _brute_force_n_step(reward, done, gamma, n):
    N, T = reward.shape
    returns, last, steps = np.zeros((N, T)), np.zeros((N, T), int), np.zeros((N, T), int)
    for i in range(N):
        for t in range(T):
            total, k = 0.0, 0
            while True:
                total += gamma ** k * reward[i, t + k]
                if done[i, t + k] or k + 1 == n or t + k + 1 == T:
                    break
                k += 1
            returns[i, t], last[i, t], steps[i, t] = total, t + k, k + 1
    return returns, last, steps


@pytest.mark.parametrize("n", [1, 2, 3, 7])
def test_n_step_returns_match_a_loop_over_time(n):
    g = torch.Generator().manual_seed(n)
    reward = torch.randn(6, 20, generator=g, dtype=torch.float64)
    done = torch.rand(6, 20, generator=g) < 0.15
    got = n_step_indices(reward, done, 0.97, n)
    want = _brute_force_n_step(reward.numpy(), done.numpy(), 0.97, n)
    np.testing.assert_allclose(got[0].numpy(), want[0], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(got[1].numpy(), want[1])
    np.testing.assert_array_equal(got[2].numpy(), want[2])
    assert n == 1 or (got[2] > 1).any()                  # some transitions do look ahead


def test_n_step_transitions_bootstrap_from_the_right_step():
    N, T, n = 3, 12, 4
    g = torch.Generator().manual_seed(0)
    done = torch.zeros(N, T, 1, dtype=torch.bool)
    done[0, 5] = True                       # an episode ends (terminated) at step 5 of drone 0
    data = TensorDict({
        "observation": torch.arange(N * T, dtype=torch.float32).view(N, T, 1).expand(N, T, 3).clone(),
        "state": torch.randn(N, T, PRIVILEGED_DIM, generator=g),
        "action": torch.randn(N, T, 2, generator=g),
        "next": {"observation": 1000 + torch.arange(N * T, dtype=torch.float32).view(N, T, 1).expand(N, T, 3),
                 "state": torch.randn(N, T, PRIVILEGED_DIM, generator=g),
                 "reward": torch.ones(N, T, 1), "done": done, "terminated": done.clone(),
                 "episode_reward": torch.zeros(N, T, 1)}}, [N, T])
    out = n_step_transitions(data, n, 0.5)
    assert n_step_transitions(data, 1, 0.5) is data
    steps = out["steps_to_next_obs"].squeeze(-1)
    assert steps[0, 2].item() == 4 and steps[0, 3].item() == 3 and steps[0, 5].item() == 1   # cut at the end
    assert steps[1, T - 1].item() == 1 and steps[1, T - 2].item() == 2                          # cut at the batch end
    assert out["next", "observation"][0, 3, 0].item() == 1000 + 5                              # o_{t+m} = next of step 5
    assert out["next", "terminated"][0, 3].item() and not out["next", "terminated"][0, 1].item()
    torch.testing.assert_close(out["next", "state"][1, 4], data["next", "state"][1, 7])
    torch.testing.assert_close(out["next", "reward"][1, 0, 0], torch.tensor(1 + 0.5 + 0.25 + 0.125))
    assert "episode_reward" not in out["next"].keys()


def test_running_moments_match_numpy_over_batches():
    rng = np.random.default_rng(0)
    batches = [rng.normal(3.0, 2.0, size=(k, 5)) * np.arange(1, 6) for k in (1, 17, 300, 2)]
    count, mean, m2 = torch.zeros((), dtype=torch.float64), torch.zeros(5, dtype=torch.float64), \
        torch.zeros(5, dtype=torch.float64)
    for b in batches:
        count, mean, m2 = merge_moments(count, mean, m2, torch.as_tensor(b))
    allx = np.concatenate(batches)
    assert count.item() == len(allx)
    np.testing.assert_allclose(mean.numpy(), allx.mean(0), rtol=1e-12)
    np.testing.assert_allclose((m2 / count).numpy(), allx.var(0), rtol=1e-10)


@pytest.mark.parametrize("algo", ["td3", "sac"])
def test_normalized_actor_sees_standardized_observations(algo):
    cfg = load_config([f"algo={algo}", "task=pitch", "network.observation_norm=true", "network.asymmetric_critic=true"])
    agent = make_agent(algo, 16, 2, cfg)
    plain = make_agent(algo, 16, 2, load_config([f"algo={algo}", "task=pitch"]))
    rng = np.random.default_rng(1)
    obs = rng.normal(5.0, 3.0, size=(4, 50, 16)).astype(np.float32)
    state = rng.normal(-2.0, 0.5, size=(4, 50, PRIVILEGED_DIM)).astype(np.float32)
    assert update_observation_norms(agent, TensorDict({"observation": torch.as_tensor(obs),
                                                       "state": torch.as_tensor(state)}, [4, 50]))
    assert not update_observation_norms(plain, TensorDict({"observation": torch.as_tensor(obs)}, [4, 50]))
    norm = norms_of(agent.actor)["observation"]
    flat = obs.reshape(-1, 16).astype(np.float64)
    np.testing.assert_allclose(norm.stat("loc").numpy(), flat.mean(0), rtol=1e-5)
    np.testing.assert_allclose(norm.stat("scale").numpy(), flat.std(0), rtol=1e-5)
    # the actor's own MLP behind it sees (x - mean) / std
    x = torch.as_tensor(obs[0, :5])
    mlp = norm_owner = next(m for m in agent.actor.modules() if hasattr(m, "norm") and isinstance(m.norm, ObservationNorm))
    expected = norm_owner.mlp(torch.as_tensor((obs[0, :5] - flat.mean(0)) / flat.std(0), dtype=torch.float32))
    torch.testing.assert_close(mlp(x), expected, rtol=1e-4, atol=1e-5)
    # the critics' copies (twin, target) carry the state's statistics
    for params in (agent.loss.qvalue_network_params, agent.loss.target_qvalue_network_params):
        loc = params.flatten_keys(".")["module.norm.state_loc"]
        assert loc.shape == (2, PRIVILEGED_DIM)
        np.testing.assert_allclose(loc[1].numpy(), state.reshape(-1, PRIVILEGED_DIM).mean(0), rtol=1e-5)


def test_critic_width_and_layer_norm_shape_the_critics_only():
    cfg = load_config(["algo=sac", "task=pitch", "network.critic_hidden_sizes=[512,512]", "network.critic_layer_norm=true"])
    agent = make_agent("sac", 16, 2, cfg)
    q = agent.loss.qvalue_network
    assert [m.normalized_shape for m in q.modules() if isinstance(m, torch.nn.LayerNorm)] == [(512,), (512,)]
    assert [m.out_features for m in q.modules() if isinstance(m, torch.nn.Linear)] == [512, 512, 1]
    actor_sizes = [m.out_features for m in agent.actor.modules() if isinstance(m, torch.nn.Linear)]
    assert actor_sizes == [*cfg.network.hidden_sizes, 4] and 512 not in actor_sizes
    assert not any(isinstance(m, torch.nn.LayerNorm) for m in agent.actor.modules())
    with pytest.raises(ValueError, match="critic_hidden_sizes"):
        make_agent("sac", 16, 2, load_config(["algo=sac", "network.critic_hidden_sizes=[0]"]))


def test_bad_option_values_name_the_field(tmp_path):
    with pytest.raises(ValueError, match="optim.n_steps"):
        train(tiny(tmp_path / "a", "algo=td3", "optim.n_steps=0"))
    with pytest.raises(ValueError, match="optim.n_steps is for ddpg"):
        train(tiny(tmp_path / "b", "algo=ppo", "optim.n_steps=3"))
    with pytest.raises(ValueError, match="observation_norm_clip"):
        train(tiny(tmp_path / "c", "algo=td3", "network.observation_norm_clip=-1"))


@pytest.mark.parametrize("algo,backend", [("td3", "inprocess"), ("sac", "async"), ("ppo", "inprocess")])
def test_options_train_end_to_end_and_resume(tmp_path, algo, backend):
    """A run with the options on: the buffer holds n-step transitions with the state, the
    statistics follow the collected observations, the best policy and the resumed run carry them."""
    from quad_mj.rl.checkpoint import load_actor
    extra = ["network.observation_norm=true", "network.asymmetric_critic=true", f"collector.backend={backend}"]
    if algo == "ppo":
        extra += ["algo.steps_per_env=50", "algo.epochs=1", "algo.minibatch_size=100"]
    else:
        extra += ["optim.n_steps=3", "network.critic_layer_norm=true", "network.critic_hidden_sizes=[24,24]"]
    cfg = tiny(tmp_path, f"algo={algo}", "task=goal3d", "train.episodes=16", *extra)
    summary = train(cfg)
    assert summary["episodes"] >= 16
    saved = torch.load(tmp_path / "checkpoint.pt", weights_only=False)
    counts = [v for k, v in saved["loss"].items() if k.endswith("norm.observation_count")]
    assert counts and all(c.item() == summary["env_steps"] for c in counts)   # every collected observation, once
    if algo != "ppo":
        data = saved["buffer"]["data"]
        assert "state" in data.keys() and data["steps_to_next_obs"].max().item() == 3
    actor, _ = load_actor(tmp_path)
    loc = norms_of(actor)["observation"].stat("loc")
    assert loc.abs().sum() > 0 and torch.isfinite(loc).all()
    resumed = train(tiny(tmp_path, f"algo={algo}", "task=goal3d", "train.episodes=24", "resume=true", *extra))
    saved = torch.load(tmp_path / "checkpoint.pt", weights_only=False)
    key = [k for k in saved["loss"] if k.endswith("norm.observation_count")][0]
    assert saved["loss"][key].item() == resumed["env_steps"]


# ---- config keys: defaults live in experiments/ only -----------------------------------------

PACKAGE = Path(__file__).resolve().parents[1] / "quad_mj"
EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"
CONFIG_NAME = re.compile(r"^(cfg|\w+_cfg|\w*config)$")
"""Variables that hold a training config by this code base's naming (cfg, src_cfg, src_config)."""


def _root(node):
    """The Name an attribute / subscript / method-call chain starts from, and whether a
    ``["config"]`` subscript is on the way (a checkpoint's saved config)."""
    saved = False
    while True:
        if isinstance(node, ast.Subscript):
            saved |= isinstance(node.slice, ast.Constant) and node.slice.value == "config"
            node = node.value
        elif isinstance(node, ast.Attribute):
            node = node.value
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            node = node.func.value
        else:
            return (node.id if isinstance(node, ast.Name) else None), saved


def _is_dictconfig(annotation) -> bool:
    return annotation is not None and "DictConfig" in ast.unparse(annotation)


def config_aliases(func) -> dict[str, str | None]:
    """{name: the config path it holds ('' for a whole config, None where unknown)} in a
    function: its config parameters, and the names bound to a part of one (``c = cfg.collector``,
    ``o, a = cfg.optim, cfg.algo``), to a fixed point."""
    args = func.args.posonlyargs + func.args.args + func.args.kwonlyargs
    names = {a.arg: ("" if CONFIG_NAME.match(a.arg) else a.arg) for a in args
             if CONFIG_NAME.match(a.arg) or _is_dictconfig(a.annotation)}
    pairs = []
    for node in ast.walk(func):
        if isinstance(node, ast.Assign):
            for target in node.targets:
                if isinstance(target, ast.Tuple) and isinstance(node.value, ast.Tuple):
                    pairs += zip(target.elts, node.value.elts)
                else:
                    pairs.append((target, node.value))
    while True:
        new = {}
        for target, value in pairs:
            if not isinstance(target, ast.Name) or target.id in names:
                continue
            root, saved = _root(value)
            if CONFIG_NAME.match(target.id) or saved:
                new[target.id] = ""
            elif root in names:
                path = _dotted(value, names)
                new[target.id] = path
        if not new:
            return names
        names.update(new)


def _dotted(node, names) -> str | None:
    """``cfg.collector`` -> 'collector' where ``cfg`` is a whole config; None for anything else."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if not isinstance(node, ast.Name) or names.get(node.id) is None:
        return None
    return ".".join(p for p in [names[node.id], *reversed(parts)] if p)


def _functions(tree):
    return [n for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))]


def defaulted_config_reads(source: str, filename: str = "<src>") -> list[str]:
    """Where ``source`` reads a config key with a default of its own: ``<config>.get("key"...)``
    (with or without a default: OmegaConf's ``get`` returns one for a missing key even in struct
    mode), ``getattr(<config>, "key", default)`` and ``OmegaConf.select(<config>, ..., default=)``."""
    found = []
    for func in _functions(ast.parse(source)):
        names = config_aliases(func)
        for node in ast.walk(func):
            if not isinstance(node, ast.Call):
                continue
            f = node.func
            literal = bool(node.args) and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)
            if isinstance(f, ast.Attribute) and f.attr == "get" and literal:
                root, saved = _root(f.value)
                if root in names or saved or (root and CONFIG_NAME.match(root)):
                    found.append(f"{filename}:{node.lineno}: {ast.unparse(node)}")
            elif isinstance(f, ast.Name) and f.id == "getattr" and len(node.args) == 3:
                if _root(node.args[0])[0] in names:
                    found.append(f"{filename}:{node.lineno}: {ast.unparse(node)}")
            elif ast.unparse(f) == "OmegaConf.select" and any(k.arg == "default" for k in node.keywords):
                found.append(f"{filename}:{node.lineno}: {ast.unparse(node)}")
    return found


def test_the_check_for_defaulted_config_reads_finds_them():
    """The source check below is not vacuous: it finds each way of restating a default."""
    bad = '''
def a(cfg):
    return cfg.network.get("asymmetric_critic", False)
def b(cfg):
    o = cfg.optim
    return o.get("fused_adam", True)
def c(env: DictConfig):
    return env.get("horizon")
def d(cfg):
    c, a = cfg.collector, cfg.algo
    return c.get("workers", 2) + a.get("policy_delay", 1)
def e(saved):
    src_cfg = saved["config"]
    return src_cfg["network"].get("critic_memory", False) or saved["config"]["env"].get("airframe")
def f(cfg):
    return getattr(cfg.train, "quiet", False)
'''
    assert len(defaulted_config_reads(bad)) == 8
    fine = '''
def g(cfg, pairs, meta, counters):
    blocks = cfg.per_algo
    return pairs.get("out", "x"), meta.get("task"), counters.get("eval_wall_time", 0.0), blocks.get(cfg.algo.name)
'''
    assert defaulted_config_reads(fine) == []


def test_no_config_key_is_read_with_a_default_of_its_own():
    """Defaults live in experiments/ only: quad_mj reads config keys by attribute, never with
    ``.get("key", default)`` (which would state the default a second time, and silently apply it
    to a config that lacks the key)."""
    # viz/plots.py labels plots from the config.yaml of saved run directories of any version, a
    # plain YAML dict that may be empty (a run without one still plots): not a config read
    found = [hit for path in sorted(PACKAGE.rglob("*.py")) if path != PACKAGE / "viz" / "plots.py"
             for hit in defaulted_config_reads(path.read_text(), str(path.relative_to(PACKAGE.parent)))]
    assert found == [], "config keys read with a default in code:\n" + "\n".join(found)


def config_reads(source: str) -> set[str]:
    """The dotted config keys ``source`` reads by attribute (``cfg.network.asymmetric_critic``,
    ``c.workers`` with ``c = cfg.collector``), two levels deep at most (deeper entries are maps)."""
    methods = {"get", "items", "keys", "values", "merge_with", "pop"}
    keys = set()
    for func in _functions(ast.parse(source)):
        names = config_aliases(func)
        for node in ast.walk(func):
            if isinstance(node, ast.Attribute) and not isinstance(node.ctx, ast.Store):
                path = _dotted(node, names)
                if path and path.split(".")[-1] not in methods:
                    keys.add(".".join(path.split(".")[:2]))
    return keys


def test_every_config_key_the_code_reads_is_set_in_experiments():
    algo_keys = {f"algo.{k}" for name, tree in reference_files(EXPERIMENTS).items() if name.startswith("algo/")
                 for k in tree["algo"]}
    known = set(required_keys(None, EXPERIMENTS)) | algo_keys
    read = set().union(*(config_reads(p.read_text()) for p in (PACKAGE / "rl").glob("*.py")))
    assert {"network.asymmetric_critic", "optim.fused_adam", "collector.workers", "algo.policy_delay",
            "train.checkpoint_minutes"} <= read                     # the scan sees reads through aliases
    read -= {"per_algo"}                                            # a profile's section, read where present
    assert sorted(read - known) == []


def test_every_key_of_experiments_is_required_by_name():
    """Each key of config.yaml (two levels) and of the algorithm's YAML, taken out of a composed
    config, is named by the error, with the file that sets it."""
    for algo in ("ddpg", "td3", "sac", "ppo"):
        cfg = load_config([f"algo={algo}"])
        for key in required_keys(algo):
            if key in ("algo", "algo.name"):
                continue
            broken = OmegaConf.create(OmegaConf.to_container(cfg))
            parent, _, leaf = key.rpartition(".")
            del (OmegaConf.select(broken, parent) if parent else broken)[leaf]
            where = "config.yaml" if not key.startswith("algo.") else f"algo/{algo}.yaml"
            with pytest.raises(MissingConfigKey, match=rf"config key {re.escape(key)} is missing: it is set in "
                                                         rf"experiments/{re.escape(where)}"):
                validate(broken)


def test_a_config_that_drops_a_key_says_which_and_where_it_is_set(tmp_path):
    with pytest.raises(ValueError, match=r"config key network.asymmetric_critic is missing: it is set in "
                                         r"experiments/config.yaml \(asymmetric_critic: false\)"):
        load_config(["algo=td3", "~network.asymmetric_critic"])
    exp = tmp_path / "experiments"                                  # a user's experiments/ that dropped keys
    shutil.copytree(EXPERIMENTS, exp)
    config = exp / "config.yaml"
    config.write_text("".join(l for l in config.read_text().splitlines(True) if "fused_adam:" not in l))
    with pytest.raises(ValueError, match=r"config key optim.fused_adam is missing: it is set in "
                                         r"experiments/config.yaml \(fused_adam: true\)"):
        load_config(["algo=td3"], exp)
    shutil.copy(EXPERIMENTS / "config.yaml", config)
    td3 = exp / "algo" / "td3.yaml"
    td3.write_text("".join(l for l in td3.read_text().splitlines(True) if not l.startswith("policy_delay:")))
    with pytest.raises(ValueError, match=r"config key algo.policy_delay is missing: it is set in "
                                         r"experiments/algo/td3.yaml \(policy_delay: 2\)"):
        load_config(["algo=td3"], exp)
    assert load_config(["algo=sac"], exp).algo.name == "sac"      # another algorithm does not read it


def _without(cfg: DictConfig, key: str) -> DictConfig:
    """``cfg`` built by hand (as OmegaConf.create of a dict) without ``key``."""
    data = OmegaConf.to_container(cfg)
    section, leaf = key.split(".")
    del data[section][leaf]
    return OmegaConf.create(data)


@pytest.mark.parametrize("key,read", [
    ("network.asymmetric_critic", lambda cfg: make_agent("td3", 16, 2, cfg)),
    ("network.critic_layer_norm", lambda cfg: make_agent("sac", 16, 2, cfg)),
    ("network.observation_norm", lambda cfg: make_agent("ppo", 16, 2, cfg)),
    ("optim.fused_adam", learner_options),
    ("optim.n_steps", lambda cfg: OffPolicyLearner(make_agent("td3", 16, 2, load_config(["algo=td3"])), cfg)),
    ("algo.policy_delay", lambda cfg: OffPolicyLearner(make_agent("td3", 16, 2, load_config(["algo=td3"])), cfg)),
    ("env.dwell_time", train_task),
    ("env.wind", train_task),
    ("collector.workers", lambda cfg: set_threads(OmegaConf.merge(cfg, {"collector": {"backend": "multisync"}}))),
])
def test_a_hand_built_config_without_a_key_names_it_not_an_omegaconf_error(key, read):
    cfg = _without(load_config(["algo=td3", "task=pitch"]), key)
    with pytest.raises(MissingConfigKey, match=rf"^config key {re.escape(key)} is missing: it is set in experiments/"):
        read(cfg)


def test_configs_saved_by_older_versions_still_load_resume_and_warm_start(tmp_path):
    """A checkpoint whose config predates the keys of ckpt.IMPLIED_BY_OLDER_CONFIGS: the table
    migrates it (the policy loads and acts as saved, the run's task and airframe are the same, a
    resume's comparison passes, a warm start copies), and the table is no default of the current
    run's config, whose missing keys are errors."""
    cfg = load_config(["algo=td3", "task=pitch", "profile=paper", "network.hidden_sizes=[16,16]"])
    current = OmegaConf.to_container(cfg, resolve=True)
    implied = dict(ckpt.IMPLIED_BY_OLDER_CONFIGS)
    maps = [implied.pop(k) for k in ("env.randomization", "env.sensors", "env.wind")]   # None: no entries
    # older runs flew the conditions absolute; the default scales them, which no Table I run can tell apart
    assert implied.pop("env.proportional_conditions") is False and cfg.env.proportional_conditions is True
    assert maps == [None] * 3 and {k: OmegaConf.select(cfg, k) for k in implied} == implied   # the paper's
    assert all(v is None for k in ("randomization", "sensors", "wind") for v in cfg.env[k].values())
    task = train_task(cfg)
    torch.manual_seed(0)
    agent = make_agent("td3", task.observation_dim, task.action_dim, cfg)
    run = tmp_path / "old_run"
    run.mkdir()
    counters = {"env_steps": 0, "episodes": 0, "updates": 0}
    ckpt.save_checkpoint(run, agent, None, counters, cfg, task)
    ckpt.save_best_policy(run, agent, cfg, task, {}, counters)

    def old(config: dict) -> dict:                  # as an older version wrote it: none of the newer keys
        for dotted in ckpt.IMPLIED_BY_OLDER_CONFIGS:
            section, _, leaf = dotted.rpartition(".")
            (config[section] if section else config).pop(leaf)
        return config
    for name in (ckpt.CHECKPOINT, ckpt.BEST_POLICY):
        saved = torch.load(run / name, weights_only=False)
        saved["config"] = old(saved["config"])
        torch.save(saved, run / name)
    (run / "config.yaml").write_text(yaml.safe_dump(old(OmegaConf.to_container(cfg, resolve=True))))
    old_cfg = torch.load(run / ckpt.CHECKPOINT, weights_only=False)["config"]
    assert "asymmetric_critic" not in old_cfg["network"] and "airframe" not in old_cfg["env"]

    actor, _ = ckpt.load_actor(run, task)
    obs = torch.randn(5, task.observation_dim).numpy()
    np.testing.assert_array_equal(numpy_policy(actor)(obs), numpy_policy(agent.actor)(obs))
    assert ckpt.run_task(run) == task
    assert ckpt.run_airframe(run) == airframe_of(cfg)
    ckpt.check_compatible(old_cfg, current, run / ckpt.CHECKPOINT)           # resume: the same run
    ckpt.restore(run, make_agent("td3", task.observation_dim, task.action_dim, cfg), None, cfg)
    assert ckpt.warm_start(make_agent("td3", task.observation_dim, task.action_dim, cfg), run, task, cfg)
    with pytest.raises(ValueError, match="network.observation_norm: checkpoint has False, this run has True"):
        ckpt.check_compatible(old_cfg, OmegaConf.to_container(load_config(
            ["algo=td3", "task=pitch", "profile=paper", "network.hidden_sizes=[16,16]",
             "network.observation_norm=true"]), resolve=True), run / ckpt.CHECKPOINT)
    del current["network"]["critic_memory"]                # the current run's config gets no implied value
    with pytest.raises(MissingConfigKey, match="config key network.critic_memory is missing"):
        ckpt.check_compatible(old_cfg, current, run / ckpt.CHECKPOINT)


def test_a_crazyflie_run_of_0_2_flies_the_airframe_it_trained_on():
    """0.2's ``crazyflie`` is cf2x; a config saved before env.proportional_conditions existed says so."""
    old = {"env": {"airframe": "crazyflie"}}
    assert ckpt.saved_config(old).env.airframe == "crazyflie_foerster"
    assert ckpt.saved_config(old).env.proportional_conditions is False
    new = {"env": {"airframe": "crazyflie", "proportional_conditions": True}}
    assert ckpt.saved_config(new).env.airframe == "crazyflie"
