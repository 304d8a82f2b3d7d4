"""quad_mj.viz: Rerun recording and read-back, the headless report, training curves, video."""

from __future__ import annotations

import json
import os
import warnings

import numpy as np
import pytest

pytest.importorskip("rerun")
pytest.importorskip("matplotlib")

import matplotlib.image as mpimg  # noqa: E402

from quad_mj.cli import main as cli_main  # noqa: E402
from quad_mj.cli import replay as replay_command  # noqa: E402
from quad_mj.eval.metrics import table2_metrics  # noqa: E402
from quad_mj.sim.model import CONTROL_PERIOD  # noqa: E402
from quad_mj.sim.physics import quat_from_euler_zyx  # noqa: E402
from quad_mj.eval import recording  # noqa: E402
from quad_mj.viz import plots, replay, video  # noqa: E402

TS = CONTROL_PERIOD


def synthetic_flight(seconds: float = 4.0) -> dict:
    """A straight line in x, a step in z at 1 s (first-order approach), a pitch wobble."""
    n = int(round(seconds / TS)) + 1
    t = np.arange(n) * TS
    x = -0.5 + 0.35 * t
    y = 0.02 * np.sin(t)
    z = 0.2 + 0.8 * (t >= 1.0) * (1 - np.exp(-(t - 1.0) / 0.3))
    position = np.stack([x, y, z], 1)
    euler = np.stack([0.01 * np.sin(3 * t), 0.1 * np.sin(2 * t), 0.05 * t], 1)
    rpm = 4100 + 300 * np.stack([np.sin(t + k) for k in range(4)], 1)
    cmd = np.vstack([np.full((1, 4), np.nan), rpm[1:] + 20.0])
    action = np.vstack([np.full((1, 2), np.nan), np.stack([np.tanh(z[1:] - 1), np.cos(t[1:])], 1)])
    terms = {"distance": np.concatenate([[np.nan], -np.abs(x[1:] - 1.0)]),
             "attitude": np.concatenate([[np.nan], -0.1 * euler[1:, 1] ** 2]),
             "velocity": np.concatenate([[np.nan], np.full(n - 1, -0.01)]),
             "rate": np.concatenate([[np.nan], np.full(n - 1, -0.003)]),
             "living": np.concatenate([[np.nan], np.ones(n - 1)])}
    reward = sum(terms.values())
    return {"time": t, "position": position, "goal": np.array([1.0, 0.0, 1.0]),
            "quaternion": quat_from_euler_zyx(euler), "euler": euler,
            "body_rates": np.gradient(euler, TS, axis=0), "rpm_command": cmd, "rotor_rpm": rpm,
            "action": action, "reward_terms": terms, "reward": reward,
            "velocity": np.gradient(position, TS, axis=0), "success": False, "crashed": False}


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    flight = synthetic_flight()
    path = recording.record_flight(tmp_path_factory.mktemp("rec") / "flight.rrd", flight,
                                   task_name="pitch", title="synthetic")
    return flight, path


def assert_metrics_equal(a: dict, b: dict, tol: float = 1e-12) -> None:
    assert a.keys() == b.keys()
    for key in a:
        if a[key] is None or b[key] is None:
            assert a[key] is None and b[key] is None, key
        else:
            np.testing.assert_allclose(a[key], b[key], rtol=tol, atol=tol, err_msg=key)


def nonblank(png) -> None:
    img = mpimg.imread(png)[..., :3]
    assert img.shape[0] > 100 and img.shape[1] > 100
    assert float(img.std()) > 0.05
    non_white = np.mean(np.any(img < 0.9, axis=-1))
    assert 0.02 < non_white < 0.98


# ---- recording and read-back --------------------------------------------------------------------

def test_round_trip_matches_the_original(recorded):
    flight, path = recorded
    back = replay.read_flight(path)
    np.testing.assert_allclose(back["time"], flight["time"], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(back["position"], flight["position"])
    np.testing.assert_array_equal(back["goal"], flight["goal"])
    np.testing.assert_allclose(back["quaternion"], flight["quaternion"], atol=1e-6)  # float32 pose
    for key in ("euler", "body_rates", "rpm_command", "rotor_rpm", "action", "reward", "velocity"):
        np.testing.assert_array_equal(back[key], flight[key], err_msg=key)
    assert list(back["reward_terms"]) == list(flight["reward_terms"])
    for name, values in flight["reward_terms"].items():
        np.testing.assert_array_equal(back["reward_terms"][name], values)
    np.testing.assert_allclose(back["return"], np.nancumsum(flight["reward"]))
    assert back["task"] == "pitch" and back["title"] == "synthetic"
    assert back["success"] is False and back["crashed"] is False
    assert back["meta"]["action_names"] == ["a_T", "a_tau_y"]
    assert_metrics_equal(replay.flight_metrics(back),
                         table2_metrics(flight["time"], flight["position"], flight["goal"]))


def test_recording_has_the_blueprint_and_the_3d_scene(recorded):
    from rerun.chunk import RrdReader

    _, path = recorded
    reader = RrdReader(path)
    assert len(reader.blueprints()) == 1
    summary = reader.store().summary()
    for entity in ("/world/quad ", "/world/quad/rotors ", "/world/quad/thrust ", "/world/trajectory ",
                   "/world/goal/ball ", "/series/rpm/rotor4 ", "/series/reward/return "):
        assert entity in summary, entity
    quad = reader.store().stream().filter(content="/world/quad", is_static=False).to_chunks()
    batch = quad[0].to_record_batch()
    assert {"sim_time", "step", "Transform3D:translation", "Transform3D:quaternion"} <= set(batch.schema.names)
    rotors = reader.store().stream().filter(content="/world/quad/rotors", is_static=False).to_chunks()
    colors = rotors[0].to_record_batch().column("Ellipsoids3D:colors").to_pylist()
    assert len(colors) == len(recorded[0]["time"]) and len(colors[0]) == 4


def blueprint_y_ranges(path) -> dict[str, tuple[float, float] | None]:
    """View name -> the y range stored in the recording's blueprint (None where it has none)."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    (entry,) = reader.blueprints()
    names, ranges = {}, {}
    for chunk in reader.store(store=entry).stream().to_chunks():
        batch = chunk.to_record_batch()
        path_ = chunk.entity_path
        if "ViewBlueprint:display_name" in batch.schema.names:
            names[path_] = batch.column("ViewBlueprint:display_name").to_pylist()[-1][0]
        if "ScalarAxis:range" in batch.schema.names:
            ranges[path_.rsplit("/", 1)[0]] = tuple(batch.column("ScalarAxis:range").to_pylist()[-1][0])
    return {name: ranges.get(view) for view, name in names.items()}


def test_panel_range_has_a_minimum_span_and_covers_wider_data():
    noise = 1.4436909 + 1e-10 * np.sin(np.arange(200))
    assert recording.panel_range(noise, 1.4436909, 0.05) == pytest.approx((1.3936909, 1.4936909))
    assert recording.panel_range([np.nan, np.nan], 2.0, 0.5) == (1.5, 2.5)
    lo, hi = recording.panel_range([0.0, 1.0, np.nan], 0.9, 0.05)     # overflows the window
    assert lo == pytest.approx(-0.05) and hi == pytest.approx(1.05)     # data + 5 % of its span
    lo, hi = recording.panel_range([3.0, 4.0], None, 0.01)             # no reference: the data
    assert lo < 3.0 and hi > 4.0 and hi - lo == pytest.approx(1.1)
    assert recording.panel_range([0.01, 0.02], 0.0, 0.1, floor=0.0) == (0.0, 0.1)
    assert recording.panel_range([-1.0, 1.0], 0.0, 1.0) == (-1.0, 1.0)  # saturating actions
    lo, hi = recording.panel_range([5.0, 5.0], None, 0.0)
    assert lo < 5.0 < hi


def test_a_hover_recording_opens_its_plots_on_sane_ranges(tmp_path):
    flight = recording.collect_flight("hover", seed=0, seconds=2.0)
    goal, p = flight["goal"], flight["position"]
    assert np.ptp(p[:, 0]) < 1e-9 and np.ptp(p[:, 1]) < 1e-9   # X and Y held to numerical noise
    path = recording.record_flight(tmp_path / "hover.rrd", flight, task_name="hover")
    ranges = blueprint_y_ranges(path)
    panels = [n for n in ranges if n not in ("3D flight", "flight")]
    assert len(panels) == 14 and all(ranges[n] is not None for n in panels), ranges
    for i, axis in enumerate("XYZ"):
        lo, hi = ranges[f"{axis} (m)"]
        assert lo <= goal[i] - 0.05 + 1e-12 and hi >= goal[i] + 0.05 - 1e-12, (axis, lo, hi)
        assert lo <= p[:, i].min() and hi >= p[:, i].max(), axis
    lo, hi = ranges["X (m)"]
    assert hi - lo == pytest.approx(0.1)          # flat X: exactly the minimum window
    lo, hi = ranges["Z (m)"]
    assert lo < p[0, 2] < 0.8                     # the climb from 0.74 m is not cut off
    lo, hi = ranges["Euler angles (rad)"]
    assert lo <= -0.01 and hi >= 0.01 and hi - lo < 0.1
    lo, hi = ranges["body rates (rad/s)"]
    assert lo <= -0.05 and hi >= 0.05
    airframe = recording.Airframe()
    for i in range(4):
        assert ranges[f"rotor {i + 1} (RPM)"] == (airframe.rpm_min, airframe.rpm_max)
    assert ranges["actions"] == (-1.0, 1.0)
    lo, hi = ranges["distance to goal (m)"]
    assert lo == 0.0 and hi >= max(0.1, np.linalg.norm(p - goal, axis=1).max())
    for name in ("reward terms", "reward and return"):
        lo, hi = ranges[name]
        assert hi - lo >= 0.1, name
    assert ranges["3D flight"] is None


def test_the_rotor_panels_follow_the_airframe_given_to_record_flight(tmp_path):
    import dataclasses

    airframe = dataclasses.replace(recording.Airframe(), rpm_min=1000.0, rpm_max=12000.0)
    flight = synthetic_flight(0.5)
    path = recording.record_flight(tmp_path / "af.rrd", flight, airframe=airframe)
    ranges = blueprint_y_ranges(path)
    assert ranges["rotor 1 (RPM)"] == (1000.0, 12000.0)
    lo, hi = ranges["Euler angles (rad)"]            # the pitch wobble (0.08 rad) is covered
    assert lo <= -0.01 and hi > flight["euler"].max() > 0.08


def test_per_step_arrays_may_omit_t0_and_the_attitude_may_be_euler_only(tmp_path):
    f = synthetic_flight(1.0)
    short = {k: v for k, v in f.items() if k not in ("quaternion",)}
    for key in ("action", "rpm_command", "reward"):
        short[key] = f[key][1:]
    short["reward_terms"] = {k: v[1:] for k, v in f["reward_terms"].items()}
    back = replay.read_flight(recording.record_flight(tmp_path / "short.rrd", short))
    np.testing.assert_array_equal(back["action"], f["action"])       # NaN at t = 0 restored
    np.testing.assert_allclose(back["quaternion"], f["quaternion"], atol=1e-6)
    assert back["meta"]["action_names"] == ["a0", "a1"]


def test_a_diverged_flight_is_cut_and_marked_crashed(tmp_path):
    f = synthetic_flight(1.0)
    f["position"] = f["position"].copy()
    f["position"][150:] = np.nan
    with pytest.warns(RuntimeWarning, match="diverged"):
        path = recording.record_flight(tmp_path / "crash.rrd", f)
    back = replay.read_flight(path)
    assert len(back["time"]) == 150 and back["crashed"] is True


def test_safe_record_flight_warns_instead_of_raising(tmp_path):
    with pytest.warns(RuntimeWarning, match="could not record"):
        assert recording.safe_record_flight(tmp_path / "bad.rrd", {"time": [0.0, 0.005]}) is None
    with pytest.warns(RuntimeWarning, match="could not record"):
        f = synthetic_flight(0.5)
        f["position"] = f["position"][:, :2]
        assert recording.safe_record_flight(tmp_path / "bad.rrd", f) is None
    assert not (tmp_path / "bad.rrd").exists()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert recording.safe_record_flight(tmp_path / "ok.rrd", synthetic_flight(0.5)) is not None


def test_a_real_flight_records_and_reads_back(tmp_path):
    flight = recording.collect_flight("pitch", seed=3, seconds=1.0)
    assert flight["position"].shape == (201, 3) and set(recording.REWARD_TERM_ORDER) <= set(flight["reward_terms"])
    back = replay.read_flight(recording.record_flight(tmp_path / "real.rrd", flight, task_name="pitch"))
    np.testing.assert_array_equal(back["position"], flight["position"])
    np.testing.assert_array_equal(back["rotor_rpm"], flight["rotor_rpm"])
    assert back["end_reason"] == flight["end_reason"]


# ---- broken files -------------------------------------------------------------------------------

@pytest.mark.parametrize("damage, match", [
    ("half", "truncated"),
    ("random", "not a Rerun .rrd file"),
    ("empty", "truncated"),
])
def test_a_broken_recording_fails_with_a_clear_value_error(recorded, tmp_path, damage, match):
    data = recorded[1].read_bytes()
    bad = tmp_path / f"{damage}.rrd"
    blob = {"half": data[: len(data) // 2], "random": np.random.default_rng(0).bytes(4096),
            "empty": b""}[damage]
    bad.write_bytes(blob)
    with pytest.raises(ValueError, match=match) as info:
        replay.read_flight(bad)
    assert str(bad) in str(info.value)
    assert cli_main(["replay", str(bad), "--report", str(tmp_path / "r")]) == 2


def test_a_rerun_file_that_is_not_a_flight_is_rejected(tmp_path):
    import rerun as rr

    rec = rr.RecordingStream("someone_else")
    rec.save(str(tmp_path / "other.rrd"))
    rec.log("/points", rr.Points3D([[0, 0, 0]]))
    rec.flush()
    rec.disconnect()
    with pytest.raises(ValueError, match="not a quad_mj flight recording"):
        replay.read_flight(tmp_path / "other.rrd")
    with pytest.raises(FileNotFoundError):
        replay.read_flight(tmp_path / "missing.rrd")


# ---- the report ---------------------------------------------------------------------------------

def test_headless_replay_writes_metrics_and_figures(recorded, tmp_path, monkeypatch, capsys):
    flight, path = recorded
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    out = tmp_path / "report"
    assert cli_main(["replay", str(path), "--report", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "RMSE 3D" in printed and "metrics.json" in printed
    report = json.loads((out / "metrics.json").read_text())
    assert_metrics_equal(report["metrics"],
                         table2_metrics(flight["time"], flight["position"], flight["goal"]), tol=1e-9)
    assert report["task"] == "pitch" and report["num_samples"] == len(flight["time"])
    for name in ("position.png", "trajectory.png", "states.png"):
        nonblank(out / name)


def test_replay_without_a_display_defaults_to_a_report_beside_the_file(recorded, monkeypatch):
    _, path = recorded
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    ok, why = replay.viewer_available()
    assert not ok and "display" in why
    assert replay_command.main([str(path)]) == 0
    assert (path.parent / "flight_report" / "metrics.json").is_file()


# ---- training curves ----------------------------------------------------------------------------

def make_run(directory, algo, seed, task="pitch", episodes=240, scale=1.0, per_batch=False):
    directory.mkdir(parents=True)
    (directory / "config.yaml").write_text(f"algo:\n  name: {algo}\ntask: {task}\nseed: {seed}\n")
    rng = np.random.default_rng(seed)
    ep = np.arange(4, episodes + 1, 4) if per_batch else np.arange(1, episodes + 1)
    ret = scale * 900 * (1 - np.exp(-ep / 60)) + rng.normal(0, 50, ep.size)
    rows = ["episodes,env_steps,wall_time,train_return"]
    rows += [f"{e},{e * 2000},{e * 0.05:.3f},{r:.4f}" for e, r in zip(ep, ret)]
    (directory / "train.csv").write_text("\n".join(rows) + "\n12,3")  # a row cut by a kill
    rows = ["episodes,env_steps,wall_time,eval_return_mean,eval_return_std,eval_final_error_mean,"
            "eval_success_rate,eval_crash_rate"]
    rows += [f"{e},{e * 2000},{e * 0.05},{scale * 900 * (1 - np.exp(-e / 60)):.3f},10,0.2,0.4,0"
             for e in range(0, episodes + 1, 40)]
    (directory / "eval.csv").write_text("\n".join(rows) + "\n")


def test_plot_of_a_two_seed_sweep_writes_a_nonblank_png(tmp_path):
    sweep = tmp_path / "sweep"
    make_run(sweep / "sac_pitch_s0", "sac", 0)
    make_run(sweep / "sac_pitch_s1", "sac", 1, per_batch=True)
    make_run(sweep / "nested" / "td3_pitch_s0", "td3", 0, scale=0.7)
    runs = plots.find_runs([sweep])
    assert len(runs) == 3
    groups = plots.group_runs([plots.load_run(r) for r in runs])
    assert sorted(groups) == ["sac", "td3"] and len(groups["sac"]) == 2
    out = plots.plot_training([sweep], tmp_path / "curves.png")
    nonblank(out)
    assert cli_main(["plot", str(sweep / "sac_pitch_s0"), str(sweep / "nested"),
                     f"out={tmp_path / 'cli.png'}", "labels=A,B", "x=env_steps"]) == 0
    nonblank(tmp_path / "cli.png")



def test_final_error_plot_averages_the_eval_column_over_seeds(tmp_path):
    for seed, error in ((0, 0.4), (1, 0.1)):
        run = tmp_path / f"ppo_s{seed}"
        make_run(run, "ppo", seed, task="goal3d")
        (run / "config.yaml").write_text(f"algo: ppo\ntask: goal3d\nseed: {seed}\n"
                                         "train:\n  success_final_error: 0.1\n")
        rows = (run / "eval.csv").read_text().splitlines()
        (run / "eval.csv").write_text("\n".join([rows[0]] + [",".join(r.split(",")[:5] + [str(error)]
                                                  + r.split(",")[6:]) for r in rows[1:]]) + "\n")
    runs = [plots.load_run(tmp_path / f"ppo_s{s}") for s in (0, 1)]
    xs, mean, std = plots._eval_points(runs, "env_steps", "eval_final_error_mean")
    np.testing.assert_allclose(mean, 0.25)
    np.testing.assert_allclose(std, 0.15)
    assert xs.size == 7
    out = plots.plot_training([tmp_path], tmp_path / "fe.png", y="final_error", x="env_steps")
    nonblank(out)
    with pytest.raises(ValueError, match="y must be one of"):
        plots.plot_training([tmp_path], tmp_path / "bad.png", y="success")

def test_plot_errors_are_clear(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no train.csv"):
        plots.plot_training([tmp_path / "empty"])
    make_run(tmp_path / "run", "sac", 0)
    with pytest.raises(ValueError, match="one label per"):
        plots.plot_training([tmp_path / "run"], labels=["a", "b"])
    assert cli_main(["plot", str(tmp_path / "nowhere")]) == 2


def test_smoothing_is_a_trailing_mean():
    np.testing.assert_allclose(plots.smooth_curve(np.array([1.0, 3, 5, 7]), 2), [1, 2, 4, 6])


# ---- video --------------------------------------------------------------------------------------

def test_video_renders_where_gl_works_and_skips_cleanly_otherwise(tmp_path, capsys):
    flight = synthetic_flight(0.4)
    backend, note = video.gl_backend()
    out = video.render_video(flight, tmp_path / "video.rrd", fps=10, width=96, height=72, timeout=120)
    if backend is None:
        assert out is None and "no OpenGL backend" in note
        assert "skipped" in capsys.readouterr().err
        return
    assert out is not None
    from rerun.chunk import RrdReader

    chunks = RrdReader(out).store().stream().filter(content="/camera").to_chunks()
    assert sum(c.num_rows for c in chunks) == 5
    np.testing.assert_array_equal(replay.read_flight(out)["position"], flight["position"])


def test_video_without_gl_returns_none_with_a_note(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(video, "gl_backend", lambda: (None, "no OpenGL backend works (test)"))
    assert video.render_video(synthetic_flight(0.1), tmp_path / "video.rrd") is None
    assert video.render_frames(synthetic_flight(0.1)) is None
    assert "skipped: no OpenGL backend works" in capsys.readouterr().err
    assert not (tmp_path / "video.rrd").exists()


def test_video_refuses_an_unknown_suffix(tmp_path):
    with pytest.raises(ValueError, match=".mp4 or .rrd"):
        video.render_video(synthetic_flight(0.1), tmp_path / "video.gif")


def test_frame_indices_follow_the_frame_rate():
    t = np.arange(201) * TS
    np.testing.assert_array_equal(video.frame_indices(t, 10), np.arange(0, 201, 20))


@pytest.mark.skipif(os.environ.get("DISPLAY") is not None, reason="checks the headless path")
def test_the_viewer_is_not_started_headless(recorded, monkeypatch):
    monkeypatch.setattr(replay, "open_in_viewer", lambda p: pytest.fail("viewer started headless"))
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert replay_command.main([str(recorded[1]), "--report", str(recorded[1].parent / "r2")]) == 0
