"""Training in phases (``phases``, quad_mj.rl.phases): a schedule trains phase after phase, each
warm-started from the last, survives a kill, leaves OUT flyable by eval and export, refuses a bad
key before anything trains; and ``profile=robust3d`` composes what the old recipe's commands did."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

os.environ.setdefault("MUJOCO_GL", "disable")

import quad_mj.rl.phases as phases_module
import quad_mj.rl.train as train_module
from quad_mj.cli import main
from quad_mj.rl.checkpoint import safe_torch_load
from quad_mj.rl.config import load_config
from quad_mj.rl.phases import phase_configs, train_phases

TINY = ["env.num_envs=4", "env.horizon=0.25", "collector.frames_per_batch=64",
        "collector.init_random_frames=128", "optim.batch_size=32", "optim.utd_ratio=0.25",
        "network.hidden_sizes=[16,16]", "replay.size=5000", "eval.every_episodes=8", "eval.rollouts=2",
        "eval.record=false", "logger.tensorboard=false", "train.progress=false", "train.max_minutes=null",
        "train.stop_on_success=false", "train.quiet=true"]
SCHEDULE = ("phases=[{name: first, overrides: ['train.episodes=16']}, "
            "{name: second, overrides: ['train.episodes=16', 'optim.lr=5e-4', 'env.crash_penalty=-1.0']}]")


def command(out: Path, *extra: str) -> list[str]:
    return ["algo=td3", "task=goal3d", "seed=0", f"out={out}", *TINY, SCHEDULE, *extra]


def test_a_schedule_trains_each_phase_from_the_last_and_out_flies_the_last(tmp_path, monkeypatch):
    starts = {}
    real_warm_start = train_module.warm_start

    def warm_start(agent, source, task, cfg):      # the actor as the phase starts, after its warm start
        copied = real_warm_start(agent, source, task, cfg)
        starts[Path(cfg.out).name] = (str(source), {k: v.clone() for k, v in agent.actor.state_dict().items()})
        return copied

    monkeypatch.setattr(train_module, "warm_start", warm_start)
    out = tmp_path / "run"
    assert main(["train", *command(out)]) == 0
    state = json.loads((out / "phases.json").read_text())
    assert [(p["name"], p["status"], p["stop_reason"]) for p in state["phases"]] == \
        [("first", "done", "budget"), ("second", "done", "budget")]
    assert state["policy"] == str(out / "second") and state["current"] is None
    first, second = (OmegaConf.load(out / n / "config.yaml") for n in ("first", "second"))
    assert first.init_from is None and second.init_from == str(out / "first")
    assert second.optim.lr == 5e-4 and first.optim.lr != 5e-4 and second.phases is None
    assert set(starts) == {"second"} and starts["second"][0] == str(out / "first")
    # a warm start copies the source's networks as its run ended (checkpoint.pt), not its best policy
    last_first = {k[len("actor_network_params."):]: v for k, v in
                  safe_torch_load(out / "first" / "checkpoint.pt")["loss"].items() if k.startswith("actor_network_params.")}
    assert starts["second"][1].keys() == last_first.keys()
    assert all(torch.equal(starts["second"][1][k], last_first[k]) for k in last_first)
    for name in ("config.yaml", "best_policy.pt"):    # OUT is the last phase's policy
        assert (out / name).read_bytes() == (out / "second" / name).read_bytes()

    assert main(["eval", f"checkpoint={out}", "suite=robust", "episodes=3", "record=false",
                 f"out={tmp_path / 'suite'}"]) == 0
    assert json.loads((tmp_path / "suite" / "metrics.json").read_text())
    assert main(["export", f"checkpoint={out}", "format=c", f"out={tmp_path / 'policy.c'}"]) == 0
    assert (tmp_path / "policy.c").stat().st_size > 0

    mtimes = {p: p.stat().st_mtime_ns for p in out.rglob("summary.json")}
    assert main(["train", *command(out)]) == 0               # all done: nothing trains again
    assert {p: p.stat().st_mtime_ns for p in out.rglob("summary.json")} == mtimes


def test_a_schedule_killed_in_phase_two_resumes_there_without_retraining_phase_one(tmp_path, monkeypatch):
    out = tmp_path / "run"
    overrides = command(out)
    real_train, calls = train_module.train, []

    def killed_in_second(cfg):
        calls.append((Path(cfg.out).name, bool(cfg.resume)))
        if Path(cfg.out).name == "second":                   # a SIGKILL after its first checkpoints
            cfg.train.episodes = 8
            real_train(cfg)
            (Path(cfg.out) / "summary.json").unlink()
            raise RuntimeError("killed")
        return real_train(cfg)

    monkeypatch.setattr(phases_module, "train", killed_in_second)
    with pytest.raises(RuntimeError, match="killed"):
        train_phases(load_config(overrides), overrides)
    state = json.loads((out / "phases.json").read_text())
    assert state["current"] == "second" and [p["status"] for p in state["phases"]] == ["done", "running"]
    assert not (out / "best_policy.pt").exists()
    episodes_before = safe_torch_load(out / "second" / "checkpoint.pt")["counters"]["episodes"]
    first_summary = (out / "first" / "summary.json").read_text()

    calls.clear()
    monkeypatch.setattr(phases_module, "train", lambda cfg: calls.append((Path(cfg.out).name, bool(cfg.resume)))
                        or real_train(cfg))
    state = train_phases(load_config(overrides), overrides)   # the same command again
    assert calls == [("second", True)]                        # phase one skipped, phase two resumed
    assert (out / "first" / "summary.json").read_text() == first_summary
    summary = json.loads((out / "second" / "summary.json").read_text())
    assert summary["stop_reason"] == "budget" and summary["episodes"] >= 16 > episodes_before >= 8
    assert [p["status"] for p in state["phases"]] == ["done", "done"]
    assert (out / "best_policy.pt").read_bytes() == (out / "second" / "best_policy.pt").read_bytes()


def test_a_stopped_phase_stops_the_schedule(tmp_path, monkeypatch):
    out = tmp_path / "run"
    overrides = command(out)
    monkeypatch.setattr(phases_module, "train", lambda cfg: {"stop_reason": "terminated"})
    state = train_phases(load_config(overrides), overrides)
    assert state["stop_reason"] == "terminated" and [p["status"] for p in state["phases"]] == ["stopped", "pending"]


def test_phases_max_minutes_gives_a_phase_what_the_ones_before_it_left(tmp_path, monkeypatch):
    out = tmp_path / "run"
    schedule = ("phases=[{name: first, overrides: ['train.max_minutes=4']}, "
                "{name: second, overrides: ['train.max_minutes=2']}, {name: third, overrides: ['train.max_minutes=20']}]")
    tiny = [o for o in TINY if not o.startswith("train.max_minutes=")]     # the phases' own caps are the test's
    overrides = ["algo=td3", "task=goal3d", "seed=0", f"out={out}", *tiny, schedule, "phases_max_minutes=10"]
    caps, took = [], {"first": 90.0, "second": 120.0}    # seconds: first stops early, second uses its 2 minutes

    def fake_train(cfg):
        name = Path(cfg.out).name
        caps.append((name, cfg.train.max_minutes))
        summary = {"stop_reason": "max_minutes", "wall_time": took.get(name, 60.0 * cfg.train.max_minutes)}
        if name == "third" and len(caps) == 3:             # the first try of the last phase is killed
            return {"stop_reason": "interrupted"}
        Path(cfg.out).mkdir(parents=True, exist_ok=True)
        for file in ("summary.json", "config.yaml", "best_policy.pt"):
            (Path(cfg.out) / file).write_text(json.dumps(summary))
        return summary

    monkeypatch.setattr(phases_module, "train", fake_train)
    state = train_phases(load_config(overrides), overrides)
    assert state["stop_reason"] == "interrupted"
    assert caps == [("first", 4.0), ("second", 2.0), ("third", 6.5)]     # 10 - 1.5 - 2 minutes
    state = train_phases(load_config(overrides), overrides)                # resumed: the same bound
    assert caps[3:] == [("third", 6.5)] and state["stop_reason"] == "max_minutes"
    assert [p.get("max_minutes") for p in state["phases"]] == [None, None, 6.5]   # the done ones were skipped

    for total, fix in ((6, "leaves nothing to the last phase"), (0, "a number > 0")):
        bad = [*overrides[:-1], f"phases_max_minutes={total}", f"out={tmp_path / str(total)}"]
        with pytest.raises(ValueError, match=fix):
            phase_configs(load_config(bad), bad)
    uncapped = [*overrides[:-2], schedule.replace("train.max_minutes=4", "train.max_minutes=null"),
                "phases_max_minutes=10"]
    with pytest.raises(ValueError, match="phase 'first' has no train.max_minutes"):
        phase_configs(load_config(uncapped), uncapped)


def test_a_phase_with_an_unknown_key_is_refused_before_anything_trains(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(phases_module, "train", lambda cfg: pytest.fail("a phase trained"))
    out = tmp_path / "run"
    bad = SCHEDULE.replace("'optim.lr=5e-4'", "'optim.lrr=5e-4'")
    args = ["algo=td3", "task=goal3d", f"out={out}", *TINY, bad]
    assert main(["train", *args]) == 2
    err = capsys.readouterr().err
    assert "phase 'second'" in err and "optim.lrr" in err and "optim.lr" in err
    with pytest.raises(ValueError, match=r"phase 'second'.*optim\.lrr"):   # the library call says the same
        train_phases(load_config(args), args)
    reserved = SCHEDULE.replace("'optim.lr=5e-4'", "'out=elsewhere'")
    with pytest.raises(ValueError, match=r"phase 'second' overrides out"):
        train_phases(load_config(["task=goal3d", *TINY, reserved]), ["task=goal3d", *TINY, reserved])
    with pytest.raises(ValueError, match="phases is a schedule"):
        train_module.train(load_config(args))
    assert not out.exists()


# The old shell recipe (robust3d_ramp.sh with the phases of robust_phases.sh, MINUTES=20,
# RAMP=3000000, FAST_MINUTES=15): each phase's command line, less out= and init_from=.
OLD_BASE = ["algo=ppo", "task=goal3d", "profile=fast3d", "seed=3", "train.stop_on_success=false",
            "train.quiet=true", "resume=false"]
CONDITIONS = ["env.sim2real=sim2real", "env.alpha_thrust=0.8", "network.action_limit=[1.0,0.8,0.8,0.3]",
              "train.curriculum=null", "env.error_integral=0.5", "env.error_integral_radius=0.3", "optim.lr=3e-4"]
WARM = ["train.init_rescale=true", "train.init_integral_gain=1.0",
        "train.conditions_curriculum={scale_from: 0.0, env_steps: 3000000}"]
OLD_PHASES = {"nominal": ["train.max_minutes=4"],
              "robust": ["train.max_minutes=20", *CONDITIONS, *WARM],
              "decide25ms": ["train.max_minutes=15", *CONDITIONS, "env.action_repeat=5", "optim.gamma=0.995"],
              "decide10ms": ["train.max_minutes=15", *CONDITIONS, "env.action_repeat=2", "optim.gamma=0.998"]}


def _leaves(tree, prefix=""):
    if isinstance(tree, dict):
        return {k: v for key, sub in tree.items() for k, v in _leaves(sub, f"{prefix}{key}.").items()}
    return {prefix[:-1]: tree}


def test_the_robust3d_profile_composes_what_the_old_recipe_ran(tmp_path):
    overrides = ["profile=robust3d", "seed=3", f"out={tmp_path}", "train.quiet=true"]
    configs = phase_configs(load_config(overrides), overrides)
    assert [name for name, _ in configs] == list(OLD_PHASES)
    previous = None
    for name, cfg in configs:
        old = load_config([*OLD_BASE, *OLD_PHASES[name]])
        new_keys, old_keys = (_leaves(OmegaConf.to_container(c, resolve=True)) for c in (cfg, old))
        for key in ("out", "init_from"):
            new_keys.pop(key), old_keys.pop(key)
        assert new_keys.keys() == old_keys.keys(), name
        assert {k: v for k, v in new_keys.items() if old_keys[k] != v} == {}, name
        assert cfg.out == str(tmp_path / name)
        assert cfg.init_from == (None if previous is None else str(tmp_path / previous))
        previous = name
    assert [c.train.max_minutes for _, c in configs] == [4, 20, 15, 15]


def test_the_robust3d_fast_profile_is_robust3d_in_15_minutes_deciding_every_50_then_10_ms(tmp_path, capsys):
    from quad_mj.rl.config import airframe_of, train_task
    from quad_mj.rl.train import warn_unholdable_plants
    overrides = ["profile=robust3d_fast", "seed=3", f"out={tmp_path}", "train.quiet=true"]
    assert load_config(overrides).phases_max_minutes == 15
    configs = dict(phase_configs(load_config(overrides), overrides))
    long_overrides = ["profile=robust3d", *overrides[1:]]
    long = dict(phase_configs(load_config(long_overrides), long_overrides))
    assert list(configs) == ["nominal", "robust", "decide10ms"]
    assert [c.train.max_minutes for c in configs.values()] == [3.5, 9, 15]   # the last: what is left of 15
    assert [c.env.action_repeat for c in configs.values()] == [10, 10, 2]
    assert [c.train.stop_on_success for c in configs.values()] == [True, False, False]
    assert configs["decide10ms"].init_from == str(tmp_path / "robust")
    for name in ("robust", "decide10ms"):    # robust3d's conditions, and a crash penalty of -100000
        new, old = (_leaves(OmegaConf.to_container(c[name], resolve=True)) for c in (configs, long))
        changed = {k for k in new if new[k] != old[k]}
        expected = {"out", "init_from", "train.max_minutes", "env.crash_penalty", "phases_max_minutes"}
        if name == "robust":
            expected |= {"train.conditions_curriculum.env_steps", "eval.every_episodes"}
        assert changed <= expected, (name, changed - expected)
        assert configs[name].env.crash_penalty == -100000.0 and configs[name].env.sim2real == "sim2real"
        assert airframe_of(configs[name]).mass == 1.023        # Table I
        warn_unholdable_plants(train_task(configs[name]), configs[name])
    assert capsys.readouterr().err == ""
    assert configs["decide10ms"].optim.gamma == long["decide10ms"].optim.gamma == 0.998


def test_the_crazyflie_robust_profile_is_one_command_of_at_most_15_minutes_on_its_airframe(tmp_path, capsys):
    from quad_mj.rl.config import airframe_of, train_task
    from quad_mj.rl.train import warn_unholdable_plants
    overrides = ["profile=crazyflie_robust", "seed=3", f"out={tmp_path}"]
    configs = phase_configs(load_config(overrides), overrides)
    assert [name for name, _ in configs] == ["nominal", "robust"]
    assert configs[0][1].train.max_minutes <= 15 and load_config(overrides).phases_max_minutes == 15
    assert all(c.phases_max_minutes is None for _, c in configs)     # the total is the schedule's, not a phase's
    assert [c.env.action_repeat for _, c in configs] == [10, 10]
    assert configs[0][1].train.stop_on_success and not configs[1][1].train.stop_on_success
    for name, cfg in configs:
        assert cfg.env.airframe == "crazyflie" and cfg.algo.name == "ppo" and cfg.task == "goal3d", name
        assert airframe_of(cfg).mass == 0.0306
        warn_unholdable_plants(train_task(cfg), cfg)     # silent: the bound holds every draw of the preset
    assert capsys.readouterr().err == ""
    assert configs[0][1].env.sim2real is None and configs[1][1].env.sim2real == "sim2real"
