"""The matrix tools: a cell's held-out criterion (benchmarks/matrix_cell.py) and the report."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

from quad_mj.rl.config import load_config
from quad_mj.rl.train import train

ROOT = Path(__file__).resolve().parents[1]
TINY = ["env.num_envs=4", "env.horizon=0.25", "collector.frames_per_batch=64", "collector.init_random_frames=128",
        "optim.batch_size=32", "network.hidden_sizes=[16,16]", "replay.size=5000", "eval.every_episodes=8",
        "eval.rollouts=2", "eval.record=false", "logger.tensorboard=false", "train.progress=false",
        "train.max_minutes=null", "train.stop_on_success=false", "train.episodes=8", "train.quiet=true"]


def load(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def test_cells_are_checked_on_held_out_seeds_and_reported(tmp_path):
    cell, report = load("matrix_cell"), load("matrix_report")
    for task in ("hover", "pitch", "goal3d"):
        run = tmp_path / "matrix" / task / "td3_s0"
        train(load_config(TINY + ["algo=td3", f"task={task}", f"out={run}"]))
        out = cell.check(run)
        saved = json.loads((run / "criterion.json").read_text())
        assert saved == json.loads(json.dumps(out))
        assert saved["stage"] == {"hover": 1, "pitch": 2, "goal3d": 3}[task]
        assert saved["met"] is False and saved["time_to_criterion_s"] is None   # 8 episodes of training
        assert saved["load_average"] is not None
    cells = report.collect(tmp_path / "matrix")
    text = report.table(cells)
    assert text.count("0/1") == 3 and "not run" in text
    paths = report.heatmaps(cells, tmp_path / "img")
    assert all(p.stat().st_size > 10_000 for p in paths)
    # --json: the cells with runs under OUT replace theirs in the results file; a cell run elsewhere
    # keeps its entry, and the table and heatmaps read its seeds and time from it
    results = tmp_path / "matrix.json"
    kept_ppo = {"task": "hover", "algo": "ppo", "seeds": [0, 1, 2, 3, 4], "seeds_met": [0, 1, 2, 4],
                "time_median_s": None, "time_median_range_s": [120, 240], "decisions_median": 16000}
    stale_td3 = {"task": "hover", "algo": "td3", "seeds": [0, 1, 2, 3, 4], "seeds_met": [0, 1, 2, 3, 4],
                 "time_median_s": 23}
    results.write_text(json.dumps({"data": {"cells": [stale_td3, kept_ppo]}}))
    kept = report.kept_cells(results)
    assert {k: kept[("hover", "ppo")][k] for k in ("met", "seeds", "time_label")} == {
        "met": 4, "seeds": 5, "time_label": "2.0-4.0"}
    text = report.table(cells, kept)
    assert "| PPO | 4/5 (kept) |" in text                                  # kept as it was
    assert "| TD3 | 0/1 (-) |" in text and "| TD3 | 5/5" not in text   # the run under OUT wins
    assert "not run" in text                                            # DDPG: neither
    report.write_json(results, cells)
    written = {(c["task"], c["algo"]): c for c in json.loads(results.read_text())["data"]["cells"]}
    assert written[("hover", "ppo")] == kept_ppo and written[("hover", "td3")]["seeds_met"] == []
    assert written[("goal3d", "td3")]["seeds"] == [0] and ("hover", "ddpg") not in written
    assert all(p.stat().st_size > 10_000 for p in report.heatmaps(cells, tmp_path / "img2", kept))


def test_each_off_policy_ablation_variant_changes_exactly_its_option_of_the_stage3_recipe():
    from quad_mj.rl.ablation import VARIANTS, variants
    recipe = ["task=goal3d", "profile=fast3d"]
    names = [v.name for v in VARIANTS]
    assert len(set(names)) == len(names) and names[0] == "full"
    for algo in ("ddpg", "td3", "sac"):
        full = flat(load_config(recipe + [f"algo={algo}"]))
        assert variants(algo)[0].name == "full" and len(variants(algo)) == len(VARIANTS) - 1
        for variant in variants(algo)[1:]:
            cfg = flat(load_config(recipe + [f"algo={algo}"] + list(variant.overrides)))
            # what the variant sets, and nothing else: a variant that no longer changes the recipe fails here
            assert {key: cfg[key] for key in variant.changes} == variant.changes, (algo, variant.name)
            assert {key for key in full if full[key] != cfg[key]} == set(variant.changes), (algo, variant.name)


def flat(cfg) -> dict:
    return dict(_flatten(OmegaConf.to_container(cfg, resolve=True)))


def _flatten(tree, prefix=""):
    for key, value in tree.items():
        if isinstance(value, dict):
            yield from _flatten(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value


def test_ablation_report_lists_finished_variants_in_order_with_their_numbers(tmp_path):
    report = load("ablation_report")

    def finished(name, held, crash, solved, criterion=True):
        run = tmp_path / f"ddpg_s10_{name}"
        run.mkdir()
        (run / "summary.json").write_text(json.dumps({
            "env_steps": 250_000, "updates": 62_500, "load_average": [2.0, 2.1, 2.2],
            "solved_at": {"wall_time": 512.3, "env_steps": 230_000} if solved else None}))
        if criterion:
            (run / "criterion.json").write_text(json.dumps({
                "seed": 10, "met": held >= 0.9 and crash == 0,
                "held_out": {"success_rate": held, "crash_rate": crash, "final_error_median": 0.0456}}))

    finished("one_step_returns", 0.41, 0.07, solved=False)
    finished("full", 0.95, 0.0, solved=True)
    finished("no_observation_norm", 0.5, 0.0, solved=False, criterion=False)   # still training
    lines = report.table(report.rows(tmp_path)).splitlines()
    assert len(lines) == 4
    assert lines[2] == "| full | 10 | 95% / 0% / 4.6 cm (met) | 512 s, 230k | 250k, 62.5k | 2.1 |"
    assert lines[3].startswith("| one_step_returns | 10 | 41% / 7% / 4.6 cm | not met |")


def test_integral_use_reads_the_integral_gain_of_a_linear_actor_and_the_suite_offsets(tmp_path):
    """benchmarks/integral_use.py on an actor whose answer is known: a linear map whose integral
    columns are k_axis times its position-error columns on the channel of each axis."""
    from quad_mj.tasks.task import get_task
    use = load("integral_use")
    task = get_task("goal3d").with_options(error_integral=0.5)
    layout = task.observation_layout
    columns = use.spans(layout)
    weights = np.zeros((sum(size for _, size in layout), 4))
    gains = (0.3, 0.45, 0.8)
    for axis, channel in use.AXIS_CHANNEL.items():
        weights[columns["position_error"][axis], channel] = -2.0 - axis
        weights[columns["error_integral"][axis], channel] = gains[axis] * (-2.0 - axis)
        weights[columns["euler"][axis], channel] = 5.0          # other inputs do not enter the ratio
    assert np.allclose(use.integral_gains(lambda obs: np.tanh(obs @ weights + 0.1), layout), gains, rtol=2e-2)
    with pytest.raises(SystemExit, match="does not observe env.error_integral"):
        use.integral_gains(lambda obs: obs[:, :4], get_task("goal3d").observation_layout)
    suite = tmp_path / "robust_suite"
    suite.mkdir()
    flights = [{"final_position": [1.0 + dx, 2.0, 3.0 - dx], "goal": [1.0, 2.0, 3.0], "crashed": False}
               for dx in (0.01, -0.03, 0.05)] + [{"final_position": [9, 9, 9], "goal": [0, 0, 0], "crashed": True}]
    (suite / "metrics.json").write_text(json.dumps({"episodes": flights}))
    assert np.allclose(use.suite_offsets(tmp_path), [0.03, 0.0, 0.03])


def test_the_matrix_heatmaps_of_the_docs_are_drawn_from_its_results_file(tmp_path):
    """docs/img/matrix_seeds.png and matrix_time.png are what matrix_report.py draws from
    docs/results/matrix.json alone (the figures agree with the table the pages render from it)."""
    import matplotlib.image

    report = load("matrix_report")
    kept = report.kept_cells(ROOT / "docs" / "results" / "matrix.json")
    for path in report.heatmaps({}, tmp_path, kept):
        drawn, shipped = matplotlib.image.imread(path), matplotlib.image.imread(ROOT / "docs" / "img" / path.name)
        assert drawn.shape == shipped.shape and (abs(drawn - shipped) < 1e-6).mean() > 0.999, path.name
