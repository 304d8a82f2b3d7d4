"""benchmarks/robust_report.py: a robust schedule's results file from its run directories (the
phases' wall times and decisions, the suite against its target, the nominal suite), and its
refusals of a schedule that has not finished or a seed without its suite."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def report():
    spec = importlib.util.spec_from_file_location("robust_report", ROOT / "benchmarks" / "robust_report.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["robust_report"] = module
    spec.loader.exec_module(module)
    return module


def write_run(run: Path, phases: list[tuple[str, str, float, int]], errors: list[float], crashed: int,
              nominal_errors: list[float] | None = None, finished: bool = True) -> None:
    """A seed's run directory: phases as (name, stop reason, wall time [s], decisions); a suite of
    len(errors) flights, the first ``crashed`` of them crashed, a flight held where its error <= 0.1 m."""
    state = {"phases": [], "current": None if finished else phases[-1][0],
             "stop_reason": phases[-1][1] if finished else None}
    for name, reason, wall, steps in phases:
        (run / name).mkdir(parents=True)
        (run / name / "summary.json").write_text(json.dumps(
            {"stop_reason": reason, "wall_time": wall, "env_steps": steps}))
        state["phases"].append({"name": name, "dir": str(run / name), "status": "done", "stop_reason": reason})
    (run / "phases.json").write_text(json.dumps(state))

    def metrics(errs, n_crashed):
        held = [e <= 0.1 and i >= n_crashed for i, e in enumerate(errs)]
        return {"aggregate": {"success_rate": sum(held) / len(errs), "crash_rate": n_crashed / len(errs)},
                "episodes": [{"final_error": e} for e in errs]}
    (run / "robust_suite").mkdir()
    (run / "robust_suite" / "metrics.json").write_text(json.dumps(metrics(errors, crashed)))
    if nominal_errors is not None:
        (run / "nominal_suite").mkdir()
        (run / "nominal_suite" / "metrics.json").write_text(json.dumps(metrics(nominal_errors, 0)))


PHASES = [("nominal", "solved", 70.4, 704512), ("robust", "max_minutes", 540.0, 6_000_000),
          ("decide10ms", "max_minutes", 289.6, 2_700_000)]


def test_the_report_gives_each_seed_its_phases_suite_and_target(tmp_path, capsys):
    rr = report()
    runs = tmp_path / "runs"
    # seed 2: 10 flights, errors 1..10 cm, none crashed -> 100 % held, median 5.5 cm: misses the 3 cm median
    write_run(runs / "s2", PHASES, [k / 100 for k in range(1, 11)], 0, nominal_errors=[0.002, 0.001, 0.004])
    # seed 10: 10 flights at 2 cm, one crashed -> 90 % held, 10 % crashed: misses "no crash"
    write_run(runs / "s10", PHASES, [0.02] * 10, 1)
    # seed 3: 10 flights at 1-3 cm, none crashed: meets the target
    write_run(runs / "s3", PHASES, [0.01, 0.02, 0.03] * 3 + [0.02], 0)
    out = tmp_path / "robust3d_fast.json"
    assert rr.main([str(runs), "--recipe", "robust3d_fast", "--json", str(out), "--machine", "a test"]) == 0
    assert "target met on 1 of 3 seeds" in capsys.readouterr().out
    d = json.loads(out.read_text())
    assert d["seeds"] == [2, 3, 10]                                  # by number, not by name
    assert d["command"][0] == f"PROFILE=robust3d_fast bash experiments/recipes/robust3d_ramp.sh {runs}/sS S"
    rows = {r["seed"]: r for r in d["data"]["seeds"]}
    assert rows[2]["suite"] == {"held_pct": 100, "crashed_pct": 0, "final_error_median_m": 0.055}
    assert rows[2]["nominal_suite"]["final_error_median_m"] == 0.002
    assert rows[2]["nominal_suite"]["final_error_max_m"] == 0.004
    assert rows[10]["suite"]["held_pct"] == 90 and rows[10]["suite"]["crashed_pct"] == 10
    assert [r["meets_target"] for r in d["data"]["seeds"]] == [False, True, False]
    assert "nominal_suite" not in rows[3]
    assert rows[3]["training_s"] == 70 + 540 + 290 and rows[3]["decisions"] == 704512 + 6_000_000 + 2_700_000
    assert [p["name"] for p in rows[3]["phases"]] == ["nominal", "robust", "decide10ms"]
    assert d["wall_time"]["per_seed_s"] == [900, 900, 900] and d["machine"] == "a test"
    # the notes and machine stay when the file is written again without --machine
    d["notes"] = ["kept"]
    out.write_text(json.dumps(d))
    rr.main([str(runs), "--recipe", "robust3d_fast", "--json", str(out)])
    again = json.loads(out.read_text())
    assert again["notes"] == ["kept"] and again["machine"] == "a test"


def test_the_report_refuses_an_unfinished_schedule_and_a_seed_without_its_suite(tmp_path):
    rr = report()
    write_run(tmp_path / "a" / "s1", PHASES, [0.02] * 4, 0, finished=False)
    with pytest.raises(SystemExit, match="has not finished"):
        rr.main([str(tmp_path / "a"), "--recipe", "robust3d_fast", "--json", str(tmp_path / "x.json"), "--machine", "m"])
    write_run(tmp_path / "b" / "s1", PHASES, [0.02] * 4, 0)
    (tmp_path / "b" / "s1" / "robust_suite" / "metrics.json").unlink()
    with pytest.raises(SystemExit, match="quad-mj eval checkpoint=.* suite=robust"):
        rr.main([str(tmp_path / "b"), "--recipe", "robust3d_fast", "--json", str(tmp_path / "x.json"), "--machine", "m"])
    with pytest.raises(SystemExit):                                  # argparse: an unknown recipe
        rr.main([str(tmp_path / "b"), "--recipe", "nope", "--json", str(tmp_path / "x.json")])
    assert not (tmp_path / "x.json").exists()
