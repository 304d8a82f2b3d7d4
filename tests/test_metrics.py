"""Table II metrics against hand-made trajectories with known answers."""

import json
import math

import numpy as np
import pytest

from quad_mj.eval.metrics import (METRIC_KEYS, PAPER_SAC_STAGE2, aggregate, format_table,
                             settle_time, table2_metrics)

DT = 0.01


def _line(speed=0.3, seconds=5.0, direction=(1.0, 2.0, 2.0)):
    """p(t) = goal + speed * t * u, u a unit vector: the error grows linearly from 0."""
    u = np.asarray(direction) / np.linalg.norm(direction)
    n = int(round(seconds / DT))
    t = np.arange(n + 1) * DT
    goal = np.array([0.5, -1.0, 2.0])
    return t, goal + speed * t[:, None] * u, goal, u, n


def _with_distance(d, axis=0):
    """A trajectory whose error is d(t) along one axis, goal at the origin."""
    d = np.asarray(d, float)
    t = np.arange(d.size) * DT
    p = np.zeros((d.size, 3))
    p[:, axis] = d
    return t, p, np.zeros(3)


def test_keys_exact_and_json_serializable():
    t, p, g, _, _ = _line()
    m = table2_metrics(t, p, g)
    assert tuple(m) == METRIC_KEYS
    json.dumps(m)  # floats, lists and None only


def test_straight_line_constant_speed_closed_form():
    speed, seconds = 0.3, 5.0
    t, p, g, u, n = _line(speed, seconds)
    m = table2_metrics(t, p, g, dt=DT)
    # e_k = speed * k * DT * u, k = 0..n:  mean(k^2) = n (2n + 1) / 6,  mean(k) = n / 2
    rmse = speed * DT * math.sqrt(n * (2 * n + 1) / 6)
    mae = speed * DT * n / 2
    assert m["rmse_3d"] == pytest.approx(rmse, rel=1e-12)
    assert m["mae_3d"] == pytest.approx(mae, rel=1e-12)
    for i, axis in enumerate("xyz"):
        assert m[f"rmse_{axis}"] == pytest.approx(rmse * u[i], rel=1e-12)
        assert m[f"mae_{axis}"] == pytest.approx(mae * u[i], rel=1e-12)
    assert m["rmse_3d"] ** 2 == pytest.approx(m["rmse_x"] ** 2 + m["rmse_y"] ** 2 + m["rmse_z"] ** 2)
    assert m["path_length"] == pytest.approx(speed * seconds, rel=1e-12)
    assert m["mean_speed"] == pytest.approx(speed, rel=1e-12)
    assert m["peak_speed"] == pytest.approx(speed, rel=1e-9)
    assert m["final_position"] == pytest.approx(list(g + speed * seconds * u))
    assert m["final_error"] == pytest.approx(speed * seconds)
    # last second: t = 4.00 .. 5.00, 101 samples; the error is speed * t
    window = np.arange(400, n + 1) * DT
    assert m["ss_mean"] == pytest.approx(speed * 4.5, rel=1e-12)
    assert m["ss_rms"] == pytest.approx(speed * math.sqrt(np.mean(window ** 2)), rel=1e-12)
    # it starts at the goal and leaves: every band is entered at t = 0 but never settled in
    assert m["t_enter_0_5"] == 0.0 and m["t_reach_0_10"] == 0.0
    assert m["t_settle_0_05"] is None
    # without dt the time stamps give the same speeds
    m2 = table2_metrics(t, p, g)
    assert m2["peak_speed"] == pytest.approx(m["peak_speed"], rel=1e-9)


def test_step_error_one_to_zero_at_two_seconds():
    t = np.arange(501) * DT           # 0 .. 5 s
    d = np.where(t < 2.0 - 1e-9, 1.0, 0.0)
    t, p, g = _with_distance(d, axis=2)
    m = table2_metrics(t, p, g)
    assert m["t_enter_0_5"] == pytest.approx(2.0)
    assert m["t_settle_0_05"] == pytest.approx(2.0)
    assert m["t_reach_0_10"] == pytest.approx(2.0)
    assert m["final_error"] == 0.0 and m["ss_rms"] == 0.0 and m["ss_mean"] == 0.0
    assert m["path_length"] == pytest.approx(1.0)
    assert m["peak_speed"] == pytest.approx(1.0 / DT)
    assert m["mean_speed"] == pytest.approx(1.0 / 5.0)
    assert m["rmse_z"] == pytest.approx(math.sqrt(200 / 501))   # 200 of 501 samples at 1 m
    assert m["mae_z"] == pytest.approx(200 / 501)
    assert m["rmse_x"] == 0.0 and m["mae_y"] == 0.0


def test_never_enters_a_band_gives_none():
    t, p, g = _with_distance(np.full(300, 0.6))
    m = table2_metrics(t, p, g)
    assert m["t_enter_0_5"] is None
    assert m["t_settle_0_05"] is None
    assert m["t_reach_0_10"] is None
    assert m["ss_mean"] == pytest.approx(0.6) and m["final_error"] == pytest.approx(0.6)
    assert m["path_length"] == 0.0 and m["peak_speed"] == 0.0
    assert json.loads(json.dumps(m))["t_reach_0_10"] is None


def test_settle_differs_from_first_entry():
    # 1 m until 1 s, 0.03 m until 2 s (inside 0.05), 0.08 m until 3 s (out of 0.05, in 0.10),
    # then 0.02 m to the end at 6 s.
    t = np.arange(601) * DT
    d = np.select([t < 1 - 1e-9, t < 2 - 1e-9, t < 3 - 1e-9], [1.0, 0.03, 0.08], 0.02)
    t, p, g = _with_distance(d)
    m = table2_metrics(t, p, g)
    assert m["t_enter_0_5"] == pytest.approx(1.0)
    assert m["t_reach_0_10"] == pytest.approx(1.0)
    assert m["t_settle_0_05"] == pytest.approx(3.0)
    # leaving the band at the very last sample means it never settled
    d[-1] = 0.06
    assert table2_metrics(*_with_distance(d))["t_settle_0_05"] is None
    assert settle_time(t, np.zeros_like(t), 0.05) == 0.0


def test_steady_state_over_last_second():
    t = np.arange(501) * DT            # 0 .. 5 s; the window is t >= 4 s: samples 400..500
    d = np.full(501, 3.0)              # large before the window: must not count
    k = np.arange(400, 501)
    d[400:] = np.where(k % 2 == 0, 0.1, 0.3)   # 51 samples at 0.1, 50 at 0.3
    t, p, g = _with_distance(d, axis=1)
    m = table2_metrics(t, p, g)
    assert m["ss_mean"] == pytest.approx((51 * 0.1 + 50 * 0.3) / 101)
    assert m["ss_rms"] == pytest.approx(math.sqrt((51 * 0.01 + 50 * 0.09) / 101))
    assert m["ss_rms"] > m["ss_mean"]


def test_crashed_flight_never_settles():
    t, p, g = _with_distance(np.zeros(50))
    assert table2_metrics(t, p, g)["t_settle_0_05"] == 0.0
    assert table2_metrics(t, p, g, crashed=True)["t_settle_0_05"] is None


def test_bad_inputs_raise():
    t, p, g = _with_distance(np.zeros(10))
    with pytest.raises(ValueError, match="shape"):
        table2_metrics(t, p[:, :2], g)
    with pytest.raises(ValueError, match="samples"):
        table2_metrics(t[:-1], p, g)
    with pytest.raises(ValueError, match="increasing"):
        table2_metrics(t[::-1], p, g)
    p2 = p.copy()
    p2[3, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        table2_metrics(t, p2, g)
    with pytest.raises(ValueError, match="dt"):
        table2_metrics(t, p, g, dt=0.02)


def test_aggregate_means_counts_and_rates():
    t = np.arange(501) * DT
    reached = table2_metrics(*_with_distance(np.where(t < 2.0 - 1e-9, 1.0, 0.0)))
    never = table2_metrics(*_with_distance(np.full(501, 0.6)))
    reached.update(success=True, crashed=False)
    never.update(success=False, crashed=True)
    agg = aggregate([reached, never])
    assert agg["num_episodes"] == 2
    assert agg["t_reach_0_10"] == pytest.approx(2.0)   # the None is ignored, not averaged in
    assert agg["t_reach_0_10_count"] == 1
    assert agg["t_enter_0_5_count"] == 1
    assert agg["final_error"] == pytest.approx(0.3)
    assert agg["final_position"] == pytest.approx([0.3, 0.0, 0.0])
    assert agg["success_rate"] == 0.5 and agg["crash_rate"] == 0.5
    assert "success" not in agg and "crashed" not in agg
    only_never = aggregate([never])
    assert only_never["t_reach_0_10"] is None and only_never["t_reach_0_10_count"] == 0
    assert aggregate([table2_metrics(*_with_distance(np.zeros(5)))])["success_rate"] is None
    with pytest.raises(ValueError):
        aggregate([])


def test_format_table():
    t, p, g, _, _ = _line()
    m = table2_metrics(t, p, g)
    text = format_table(m, PAPER_SAC_STAGE2, names=("ours", "paper SAC"))
    assert "RMSE 3D (m)" in text and "paper SAC" in text and "0.562" in text
    assert "never" in text  # the settle time of a flight that drifts away
    assert len(text.splitlines()) == 2 + len(METRIC_KEYS)
    never = table2_metrics(*_with_distance(np.full(100, 0.6)))
    agg = aggregate([m, never])
    assert "(1/2)" in format_table(agg)


def test_paper_row_is_consistent_with_the_rmse_definition():
    p = PAPER_SAC_STAGE2
    assert math.hypot(p["rmse_x"], p["rmse_z"]) == pytest.approx(p["rmse_3d"], abs=1e-3)
    assert tuple(p) == METRIC_KEYS


def test_format_table_several_columns():
    t, p, g, _, _ = _line()
    m = table2_metrics(t, p, g)
    text = format_table(m, [m, PAPER_SAC_STAGE2], names=("a", "b", "c"))
    assert text.splitlines()[0].count("|") == 5
    with pytest.raises(ValueError, match="names"):
        format_table(m, [m, m], names=("a", "b"))
